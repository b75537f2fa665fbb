"""Loading CLIP and X-CLIP, the models the evaluation scores with (frozen, float32 by default).

:func:`load_eval_model` returns the network, its processor and the :class:`ModelSource` it came
from (``source.describe()`` identifies it in reports); :func:`load_clip` / :func:`load_xclip` give
the ``(model, processor)`` pair alone.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import torch

from ..device import resolve_device, resolve_dtype
from ..errors import ConfigError
from .layouts import CLIP_LAYOUT, DEFAULT_CLIP, DEFAULT_XCLIP, XCLIP_LAYOUT, Layout, choose_variant
from .loading import freeze, load_part, require
from .source import ModelSource, resolve_model_source


class EvalModel(NamedTuple):
    """A loaded evaluation model: the network, its processor and where its weights came from."""

    model: Any
    processor: Any
    source: ModelSource


@dataclass(frozen=True)
class _EvalKind:
    layout: Layout
    option: str  # the CLI option named in messages
    model_class: str
    processor_class: str
    image_processor: tuple[str, str]  # the PIL-based class, and the class of transformers versions without it


EVAL_MODEL_KINDS: Mapping[str, _EvalKind] = {
    "clip": _EvalKind(
        CLIP_LAYOUT, "--clip-model", "CLIPModel", "CLIPProcessor", ("CLIPImageProcessorPil", "CLIPImageProcessor")
    ),
    "xclip": _EvalKind(
        XCLIP_LAYOUT, "--xclip-model", "XCLIPModel", "XCLIPProcessor", ("VideoMAEImageProcessorPil", "VideoMAEImageProcessor")
    ),
}
"""The evaluation models :func:`load_eval_model` loads, by name."""


def _pil_image_processor(transformers: Any, pil_name: str, fallback: str) -> Any:
    # The PIL processors give the same preprocessing on every machine (with or without torchvision),
    # so evaluation numbers compare across runs; transformers 4 only has the PIL-based class.
    return getattr(transformers, pil_name, None) or getattr(transformers, fallback)


def load_eval_model(
    kind: str,
    model: str | os.PathLike | ModelSource | None = None,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    *,
    local_files_only: bool | None = None,
) -> EvalModel:
    """Load the ``kind`` (``"clip"`` or ``"xclip"``) model from a hub id or folder, frozen and in eval mode.

    ``model`` None: the paper's model (:data:`DEFAULT_CLIP`, :data:`DEFAULT_XCLIP`). ``dtype``
    None = float32 on every device, so scores compare across machines.
    """
    if kind not in EVAL_MODEL_KINDS:
        raise ConfigError(f"unknown evaluation model {kind!r}: use {' or '.join(EVAL_MODEL_KINDS)}")
    spec = EVAL_MODEL_KINDS[kind]
    torch_device = resolve_device(device)
    torch_dtype = torch.float32 if dtype is None else resolve_dtype(dtype, torch_device)
    model = spec.layout.default_id if model is None else model
    source = model if isinstance(model, ModelSource) else resolve_model_source(
        model, revision, local_files_only, layout=spec.layout, option=spec.option
    )
    transformers = require("transformers")
    variant = choose_variant(source.variants("model"), torch_dtype, "auto")
    network = load_part(source, "model", getattr(transformers, spec.model_class), dtype=torch_dtype, variant=variant)
    tokenizer = load_part(source, "tokenizer", transformers.CLIPTokenizer)
    images = load_part(source, "image_processor", _pil_image_processor(transformers, *spec.image_processor))
    processor = getattr(transformers, spec.processor_class)(image_processor=images, tokenizer=tokenizer)
    return EvalModel(freeze(network, torch_device), processor, source)


def load_clip(
    model: str | os.PathLike | ModelSource = DEFAULT_CLIP,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    *,
    local_files_only: bool | None = None,
) -> tuple[Any, Any]:
    """Load ``(CLIPModel, CLIPProcessor)`` from a hub id or folder, frozen and in eval mode.

    ``dtype`` None = float32 on every device, so scores compare across machines. The processor's
    image part is the PIL one (CLIP's own resize/crop/normalisation, 224 px for the default model).
    :func:`load_eval_model` also gives the source (id, revision, folder) for reports.
    """
    loaded = load_eval_model("clip", model, device, dtype, revision, local_files_only=local_files_only)
    return loaded.model, loaded.processor


def load_xclip(
    model: str | os.PathLike | ModelSource = DEFAULT_XCLIP,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    *,
    local_files_only: bool | None = None,
) -> tuple[Any, Any]:
    """Load ``(XCLIPModel, XCLIPProcessor)`` like :func:`load_clip`.

    The processor normalises with X-CLIP's own (ImageNet) mean/std at 224 px, not CLIP's.
    """
    loaded = load_eval_model("xclip", model, device, dtype, revision, local_files_only=local_files_only)
    return loaded.model, loaded.processor
