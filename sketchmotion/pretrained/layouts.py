"""Model layouts: which folders and files make a complete model, and which weight files a folder has.

Layouts checked (the real repositories have the same):

* text-to-video (ModelScope / diffusers): ``model_index.json`` (optional), ``unet/``, ``vae/``,
  ``text_encoder/`` (``config.json`` + weights), ``tokenizer/`` (``tokenizer.json`` or
  ``vocab.json`` + ``merges.txt``) and ``scheduler/scheduler_config.json``.
* CLIP / X-CLIP (transformers): ``config.json``, weights, tokenizer files and
  ``preprocessor_config.json`` (or transformers 5's ``processor_config.json``) in one folder.

Weights are ``<stem>[.<variant>].safetensors`` / ``.bin`` or a sharded index of them;
``variant="fp16"`` weights are used when the dtype is float16 and they exist.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import torch

from ..bounded_io import read_json
from ..errors import ConfigError, InputError
from ..limits import MAX_MODEL_CONFIG_BYTES

DEFAULT_TEXT_TO_VIDEO = "ali-vilab/text-to-video-ms-1.7b"
"""Hub id of the ModelScope text-to-video model LiveSketch uses (1.7 B parameters)."""

DEFAULT_CLIP = "openai/clip-vit-base-patch32"
"""Hub id of the CLIP model the paper's sketch-to-video consistency uses."""

DEFAULT_XCLIP = "microsoft/xclip-base-patch32"
"""Hub id of the X-CLIP model the paper's text-to-video alignment uses."""

RENAMED_HUB_IDS: Mapping[str, str] = {
    "damo-vilab/text-to-video-ms-1.7b": "ali-vilab/text-to-video-ms-1.7b",
    "damo-vilab/text-to-video-ms-1.7b-legacy": "ali-vilab/text-to-video-ms-1.7b-legacy",
}
"""Old hub ids (lower case) and their current names; the cache is searched under both."""

KNOWN_HUB_IDS = frozenset({DEFAULT_TEXT_TO_VIDEO, DEFAULT_CLIP, DEFAULT_XCLIP, *RENAMED_HUB_IDS.values()})
"""The hub ids sketchmotion names itself (a ``/`` in any other name may have meant a folder)."""

_WEIGHT_FILE = re.compile(
    r"^(?P<stem>diffusion_pytorch_model|model|pytorch_model)"
    r"(?:\.(?P<variant1>[A-Za-z0-9_]+))??"
    r"(?:-\d{5}-of-\d{5})?"
    r"(?:\.(?P<variant2>[A-Za-z0-9_]+))??"
    r"\.(?P<ext>safetensors|bin)(?P<index>\.index\.json)?$"
)


@dataclass(frozen=True)
class Part:
    """One folder of a model layout and the files it needs.

    ``subfolder`` is relative to the model folder ("" for the folder itself). ``files`` lists
    alternatives: the part is complete when every file of at least one alternative exists.
    ``weights`` names the library whose weight file names the part uses ("diffusers" or
    "transformers"), or None for a part without weights.
    """

    name: str
    subfolder: str
    files: tuple[tuple[str, ...], ...]
    weights: str | None = None

    @property
    def label(self) -> str:
        return f"{self.subfolder}/" if self.subfolder else "the folder"


@dataclass(frozen=True)
class Layout:
    """The parts a model folder of one kind must have, and the words used in messages about it."""

    kind: str
    parts: tuple[Part, ...]
    default_id: str

    def part(self, name: str) -> Part:
        return next(part for part in self.parts if part.name == name)


_TOKENIZER_FILES = (("tokenizer.json",), ("vocab.json", "merges.txt"))
_WEIGHT_STEMS = {"diffusers": ("diffusion_pytorch_model",), "transformers": ("model", "pytorch_model")}

TEXT_TO_VIDEO_LAYOUT = Layout(
    kind="text-to-video model",
    parts=(
        Part("unet", "unet", (("config.json",),), weights="diffusers"),
        Part("vae", "vae", (("config.json",),), weights="diffusers"),
        Part("text_encoder", "text_encoder", (("config.json",),), weights="transformers"),
        Part("tokenizer", "tokenizer", _TOKENIZER_FILES),
        Part("scheduler", "scheduler", (("scheduler_config.json",),)),
    ),
    default_id=DEFAULT_TEXT_TO_VIDEO,
)
_PROCESSOR_FILES = (("preprocessor_config.json",), ("processor_config.json",))
CLIP_LAYOUT = Layout(
    kind="CLIP model",
    parts=(
        Part("model", "", (("config.json",),), weights="transformers"),
        Part("tokenizer", "", _TOKENIZER_FILES),
        Part("image_processor", "", _PROCESSOR_FILES),
    ),
    default_id=DEFAULT_CLIP,
)
XCLIP_LAYOUT = dataclasses.replace(CLIP_LAYOUT, kind="X-CLIP model", default_id=DEFAULT_XCLIP)

LAYOUTS: Mapping[str, Layout] = {"text-to-video": TEXT_TO_VIDEO_LAYOUT, "clip": CLIP_LAYOUT, "xclip": XCLIP_LAYOUT}
"""Layouts by the names :func:`~sketchmotion.pretrained.source.resolve_model_source` accepts."""


@dataclass(frozen=True)
class WeightFile:
    """Weights of one part: ``variant`` (None = full precision), ``format`` and the files."""

    variant: str | None
    format: str  # "safetensors" | "bin"
    files: tuple[str, ...]


def read_model_json(path: Path, what: str = "model file", error: type[InputError] = InputError) -> Any:
    """The JSON value of one file of a model folder: a regular file of at most
    :data:`~sketchmotion.limits.MAX_MODEL_CONFIG_BYTES` (a FIFO is refused, not waited on); ``error`` otherwise."""
    return read_json(path, what, MAX_MODEL_CONFIG_BYTES, error)


def is_weight_file(name: str) -> bool:
    """Whether the file name ``name`` is a weight file (or a sharded index) of either library."""
    return _WEIGHT_FILE.match(name) is not None


def classify_weight_files(names: Iterable[str], library: str) -> list[WeightFile]:
    """Group the weight files among ``names`` (file names inside one folder) by variant and format.

    ``library``: "diffusers" (``diffusion_pytorch_model*``) or "transformers" (``model*``,
    ``pytorch_model*``). A sharded checkpoint's index and shards form one entry (whether the
    shards are all present is checked by :func:`folder_weights`). Safetensors entries come first.
    """
    stems = _WEIGHT_STEMS[library]
    groups: dict[tuple[str | None, str], list[str]] = {}
    for name in sorted(names):
        match = _WEIGHT_FILE.match(name)
        if not match or match["stem"] not in stems:
            continue
        variant = match["variant1"] or match["variant2"]
        groups.setdefault((variant, match["ext"]), []).append(name)
    order = {"safetensors": 0, "bin": 1}
    return [
        WeightFile(variant, fmt, tuple(files))
        for (variant, fmt), files in sorted(groups.items(), key=lambda item: (order[item[0][1]], str(item[0][0])))
    ]


def folder_weights(folder: Path, library: str) -> list[WeightFile]:
    """Complete weight sets in ``folder``: single files, or indexes whose shards all exist."""
    if not folder.is_dir():
        return []
    names = {entry.name for entry in folder.iterdir() if entry.is_file()}
    complete = []
    for weights in classify_weight_files(names, library):
        indexes = [name for name in weights.files if name.endswith(".index.json")]
        if indexes:
            try:
                shard_names = set(read_model_json(folder / indexes[0], "weights index")["weight_map"].values())
            except (InputError, KeyError, TypeError, AttributeError):  # unreadable: not a complete set
                continue
            if not shard_names <= names:
                continue
        complete.append(weights)
    return complete


def choose_variant(available: Sequence[str | None], dtype: torch.dtype, variant: str | None) -> str | None:
    """Pick the weight variant to load from ``available`` variants (None = full precision).

    ``variant="auto"``: ``"fp16"`` when ``dtype`` is float16 and fp16 weights exist, else full
    precision, else whatever exists (fp16 weights are upcast to a float32 ``dtype``).
    A named variant (or None) must be available.
    """
    if variant == "auto":
        if dtype == torch.float16 and "fp16" in available:
            return "fp16"
        if None in available:
            return None
        return "fp16" if "fp16" in available else (available[0] if available else None)
    if variant not in available:
        raise ConfigError(
            f"weight variant {variant!r} is not available (found: "
            f"{', '.join(v or 'full precision' for v in available) or 'none'})"
        )
    return variant


def check_folder(path: Path, layout: Layout) -> list[str]:
    """What ``path`` lacks to be a complete ``layout``: a list of human-readable problems ([] = complete)."""
    problems = []
    for part in layout.parts:
        folder = path / part.subfolder if part.subfolder else path
        if part.subfolder and not folder.is_dir():
            problems.append(f"{part.label} is missing")
            continue
        if not any(all((folder / name).is_file() for name in group) for group in part.files):
            wanted = " or ".join(" + ".join(group) for group in part.files)
            problems.append(f"{part.label} has no {wanted}")
        if part.weights and not folder_weights(folder, part.weights):
            stem = _WEIGHT_STEMS[part.weights][0]
            problems.append(f"{part.label} has no weights ({stem}[.fp16].safetensors or .bin)")
    return problems

