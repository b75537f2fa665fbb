"""Finding and loading pretrained weights: the only module of sketchmotion that calls ``from_pretrained``.

A model is named by a Hugging Face hub id (``ali-vilab/text-to-video-ms-1.7b``) or a local folder.
:func:`resolve_model_source` turns either into a local folder that is known to be complete, and
every ``from_pretrained`` call below reads that folder with ``local_files_only=True``; the hub
libraries therefore never go to the network on their own (no silent retry loops). The network is
used in exactly one place, :func:`_download_snapshot`, and only when offline mode is off.

Offline mode is decided before any hub library is imported and re-read at every call:
``HF_HUB_OFFLINE`` / ``TRANSFORMERS_OFFLINE`` in the environment, the ``local_files_only``
argument, or an already-imported ``huggingface_hub`` that was started offline. A local folder needs
no hub library at all. When weights are missing, :class:`~sketchmotion.errors.ModelNotFoundError`
says what is missing and how to get it.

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

import contextlib
import dataclasses
import importlib.metadata
import importlib.util
import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import torch

from ..errors import ConfigError, InputError, MissingDependencyError, ModelNotFoundError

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

_KNOWN_HUB_IDS = {DEFAULT_TEXT_TO_VIDEO, DEFAULT_CLIP, DEFAULT_XCLIP, *RENAMED_HUB_IDS.values()}
_TRUE = {"1", "on", "yes", "true"}
_HUB_ID = re.compile(r"^(?:[A-Za-z0-9][\w.\-]*/)?[A-Za-z0-9][\w.\-]*$")
_COMMIT = re.compile(r"^[0-9a-f]{40}$")
_WEIGHT_FILE = re.compile(
    r"^(?P<stem>diffusion_pytorch_model|model|pytorch_model)"
    r"(?:\.(?P<variant1>[A-Za-z0-9_]+))??"
    r"(?:-\d{5}-of-\d{5})?"
    r"(?:\.(?P<variant2>[A-Za-z0-9_]+))??"
    r"\.(?P<ext>safetensors|bin)(?P<index>\.index\.json)?$"
)


# ----------------------------------------------------------------------------------------------
# Layouts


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

_LAYOUTS = {"text-to-video": TEXT_TO_VIDEO_LAYOUT, "clip": CLIP_LAYOUT, "xclip": XCLIP_LAYOUT}


@dataclass(frozen=True)
class WeightFile:
    """Weights of one part: ``variant`` (None = full precision), ``format`` and the files."""

    variant: str | None
    format: str  # "safetensors" | "bin"
    files: tuple[str, ...]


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
                shard_names = set(json.loads((folder / indexes[0]).read_text())["weight_map"].values())
            except (OSError, ValueError, KeyError, TypeError):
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


# ----------------------------------------------------------------------------------------------
# Environment: offline mode, cache, versions


def offline_requested(local_files_only: bool | None = None) -> bool:
    """Whether the network is off limits for this call.

    ``local_files_only`` wins when given; otherwise ``HF_HUB_OFFLINE`` / ``TRANSFORMERS_OFFLINE``
    as they are now, or an already-imported ``huggingface_hub`` that read them at its import.
    """
    if local_files_only is not None:
        return bool(local_files_only)
    for name in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"):
        if os.environ.get(name, "").strip().lower() in _TRUE:
            return True
    constants = sys.modules.get("huggingface_hub.constants")
    return bool(getattr(constants, "HF_HUB_OFFLINE", False))


def hub_endpoint() -> str:
    """The hub's base URL: ``HF_ENDPOINT`` (mirrors, private hubs) or ``https://huggingface.co``."""
    return (os.environ.get("HF_ENDPOINT") or "https://huggingface.co").rstrip("/")


def probe_hub(endpoint: str | None = None, timeout: float = 3.0) -> str | None:
    """``None`` when the hub answers an HTTP request within ``timeout`` seconds, else why not.

    Any HTTP status counts as reachable (the download reports the status itself); proxies from the
    environment are honoured (urllib reads ``HTTPS_PROXY``/``NO_PROXY``). Without this probe a
    machine with no network waits ~25 s in huggingface_hub's own retries before failing.
    """
    import urllib.error
    import urllib.request

    url = endpoint or hub_endpoint()
    request = urllib.request.Request(url, method="HEAD", headers={"User-Agent": "sketchmotion"})
    try:
        with urllib.request.urlopen(request, timeout=timeout):
            return None
    except urllib.error.HTTPError:
        return None
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        return f"{url} is unreachable ({reason})"


def hub_cache_dir() -> Path:
    """The Hugging Face hub cache folder, from the environment as it is now.

    Same precedence as ``huggingface_hub``: ``HF_HUB_CACHE``, ``HUGGINGFACE_HUB_CACHE``,
    ``HF_HOME``/hub, ``XDG_CACHE_HOME``/huggingface/hub, ``~/.cache/huggingface/hub``.
    """
    for name in ("HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE"):
        if os.environ.get(name):
            return Path(os.path.expandvars(os.environ[name])).expanduser()
    home = os.environ.get("HF_HOME") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "huggingface"
    )
    return Path(os.path.expandvars(home)).expanduser() / "hub"


def library_versions(names: Sequence[str] = ("torch", "diffusers", "transformers", "huggingface_hub", "kornia")) -> dict[str, str | None]:
    """Installed versions (None when missing) of ``names``; by default the libraries whose behaviour
    the scores and gradients depend on."""
    versions: dict[str, str | None] = {}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@contextlib.contextmanager
def quiet_progress_bars() -> Iterator[None]:
    """Hide diffusers' and transformers' per-file progress bars while loading or saving tiny files.

    Only the bars: warnings (e.g. weights that were not initialised) still show. Download bars
    are not affected. The previous state is restored.
    """
    modules = []
    for name in ("diffusers.utils.logging", "transformers.utils.logging"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if module.is_progress_bar_enabled():
            module.disable_progress_bar()
            modules.append(module)
    try:
        yield
    finally:
        for module in modules:
            module.enable_progress_bar()


# ----------------------------------------------------------------------------------------------
# Devices and dtypes


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"auto"`` -> CUDA if available, else MPS if available, else CPU; other names are checked.

    Raises :class:`ConfigError` when a requested accelerator is not available to this torch build.
    """
    if isinstance(device, torch.device):
        name = str(device)
    else:
        name = str(device).strip().lower()
    mps = getattr(torch.backends, "mps", None)
    mps_available = bool(mps is not None and mps.is_available())
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        return torch.device("mps") if mps_available else torch.device("cpu")
    try:
        resolved = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"unknown device {device!r}: use auto, cpu, cuda, cuda:N or mps") from exc
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(
                f"device {name!r} requested but CUDA is not available to this torch ({torch.__version__}); "
                "use --device cpu or install a CUDA build of torch"
            )
        if resolved.index is not None and resolved.index >= torch.cuda.device_count():
            raise ConfigError(f"device {name!r} requested but only {torch.cuda.device_count()} CUDA device(s) exist")
    elif resolved.type == "mps" and not mps_available:
        raise ConfigError(f"device {name!r} requested but MPS is not available; use --device cpu")
    elif resolved.type not in ("cpu", "cuda", "mps"):
        raise ConfigError(f"unsupported device {name!r}: use auto, cpu, cuda, cuda:N or mps")
    return resolved


def default_dtype(device: str | torch.device) -> torch.dtype:
    """float16 on CUDA (as LiveSketch runs the prior), float32 elsewhere (CPU and MPS)."""
    return torch.float16 if torch.device(device).type == "cuda" else torch.float32


_DTYPES = {
    "fp16": torch.float16, "float16": torch.float16, "half": torch.float16,
    "bf16": torch.bfloat16, "bfloat16": torch.bfloat16,
    "fp32": torch.float32, "float32": torch.float32, "float": torch.float32,
}


def resolve_dtype(dtype: str | torch.dtype | None, device: str | torch.device) -> torch.dtype:
    """A torch dtype from ``None``/``"auto"`` (:func:`default_dtype`), a name (fp16, bf16, fp32, ...) or a dtype."""
    if dtype is None or (isinstance(dtype, str) and dtype.strip().lower() == "auto"):
        return default_dtype(device)
    if isinstance(dtype, torch.dtype):
        if dtype not in (torch.float16, torch.bfloat16, torch.float32):
            raise ConfigError(f"unsupported dtype {dtype}: use fp16, bf16 or fp32")
        return dtype
    try:
        return _DTYPES[str(dtype).strip().lower()]
    except KeyError:
        raise ConfigError(f"unknown dtype {dtype!r}: use auto, fp16, bf16 or fp32") from None


parse_dtype = resolve_dtype
"""Alias of :func:`resolve_dtype` (the name the pipeline uses)."""


# ----------------------------------------------------------------------------------------------
# Resolving a model name to a complete local folder


@dataclass(frozen=True)
class ModelSource:
    """A complete local model folder and where it came from.

    ``model_id``: the hub id (current name) or the folder as the user gave it; ``revision``: the
    commit of a hub snapshot (None for a user folder); ``from_hub``: whether it came from the hub
    cache; ``weights``: part name -> complete weight sets found in the folder.
    """

    path: Path
    model_id: str
    revision: str | None
    from_hub: bool
    layout: Layout = field(repr=False)
    weights: Mapping[str, tuple[WeightFile, ...]] = field(repr=False)

    def variants(self, part: str) -> list[str | None]:
        """Weight variants available for ``part`` (None = full precision), safetensors first."""
        seen: list[str | None] = []
        for weights in self.weights.get(part, ()):
            if weights.variant not in seen:
                seen.append(weights.variant)
        return seen

    def describe(self) -> dict[str, Any]:
        """JSON-ready identification for reports: id, revision, folder, library versions."""
        return {
            "model": self.model_id,
            "revision": self.revision,
            "path": str(self.path),
            "source": "hub cache" if self.from_hub else "local folder",
            "versions": library_versions(),
        }


def _how_to_get(model_id: str, option: str) -> str:
    return (
        f"download it with `huggingface-cli download {model_id}` (or `hf download {model_id}`) on a machine "
        f"with network access, set HF_HOME to a Hugging Face cache that has it, or pass {option} PATH "
        "to a downloaded model folder"
    )


def _looks_like_path(model: str) -> bool:
    return (
        model.startswith((".", "/", "~"))
        or "\\" in model
        or model.count("/") > 1
        or model.endswith("/")
        or not _HUB_ID.match(model)
    )


def _source_from_folder(path: Path, model_id: str, revision: str | None, from_hub: bool, layout: Layout) -> ModelSource:
    weights = {}
    for part in layout.parts:
        if part.weights:
            folder = path / part.subfolder if part.subfolder else path
            weights[part.name] = tuple(folder_weights(folder, part.weights))
    return ModelSource(path, model_id, revision, from_hub, layout, weights)


def _check_model_index(path: Path, layout: Layout) -> None:
    """A ``model_index.json`` that names other component classes means a different kind of model."""
    if layout is not TEXT_TO_VIDEO_LAYOUT or not (path / "model_index.json").is_file():
        return
    try:
        index = json.loads((path / "model_index.json").read_text())
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"{path}/model_index.json is unreadable ({exc})") from exc
    unet = index.get("unet") if isinstance(index, dict) else None
    if isinstance(unet, list) and len(unet) == 2 and unet[1] not in (None, "UNet3DConditionModel"):
        raise InputError(
            f"{path} is not a ModelScope-style text-to-video model: its model_index.json names unet "
            f"{unet[1]} (expected UNet3DConditionModel); pass --model with a text-to-video model such as "
            f"{DEFAULT_TEXT_TO_VIDEO}"
        )


def resolve_model_source(
    model: str | os.PathLike = DEFAULT_TEXT_TO_VIDEO,
    revision: str | None = None,
    local_files_only: bool | None = None,
    *,
    layout: Layout | str = TEXT_TO_VIDEO_LAYOUT,
    prefer_fp16: bool = False,
    option: str = "--model",
) -> ModelSource:
    """Turn a hub id or a folder into a complete local :class:`ModelSource`, or raise a clear error.

    * A folder is checked part by part (see the module docstring); ``revision`` must be None.
    * A hub id (old ``damo-vilab/…`` names are mapped to ``ali-vilab/…`` and both are searched) is
      first looked up in the local cache without network (instant). If it is not there and offline
      mode is off (:func:`offline_requested`), the needed files are downloaded (only the weights to
      be loaded: fp16 ones when ``prefer_fp16`` and they exist).
    * ``layout``: :data:`TEXT_TO_VIDEO_LAYOUT`, :data:`CLIP_LAYOUT`, :data:`XCLIP_LAYOUT` or one
      of their names ``"text-to-video"``, ``"clip"``, ``"xclip"``.
    * ``option``: the CLI option named in messages (``--model``, ``--clip-model``...).

    Raises :class:`ModelNotFoundError` (missing or incomplete weights, hub unreachable),
    :class:`InputError` (a folder of another kind of model), :class:`ConfigError` (bad revision).
    """
    if isinstance(layout, str):
        layout = _LAYOUTS[layout]
    name = os.fspath(model).strip()
    if not name:
        raise ConfigError(f"{option} must name a hub id or a folder")
    path = Path(name).expanduser()
    if path.exists() or _looks_like_path(name):
        if not path.exists():
            raise ModelNotFoundError(f"{layout.kind} folder {path} does not exist; pass {option} PATH to an existing folder")
        if not path.is_dir():
            raise ModelNotFoundError(f"{layout.kind} {path} is a file, not a model folder; pass {option} PATH to a folder")
        if revision is not None:
            raise ConfigError(f"--revision applies to hub ids, not to the local folder {path}")
        _check_model_index(path, layout)
        problems = check_folder(path, layout)
        if problems:
            raise ModelNotFoundError(
                f"{layout.kind} folder {path} is incomplete: {'; '.join(problems)}. Copy the complete folder, or "
                f"download one with `huggingface-cli download {layout.default_id} --local-dir {path}`"
            )
        return _source_from_folder(path.resolve(), name, None, False, layout)
    return _resolve_hub_id(name, revision, local_files_only, layout, prefer_fp16, option)


def _resolve_hub_id(
    name: str, revision: str | None, local_files_only: bool | None, layout: Layout, prefer_fp16: bool, option: str
) -> ModelSource:
    canonical = RENAMED_HUB_IDS.get(name.lower(), name)
    candidates = [canonical] + ([name] if canonical != name else [])
    offline = offline_requested(local_files_only)
    cache = hub_cache_dir()
    hint = _how_to_get(canonical, option)
    try:
        from huggingface_hub import snapshot_download
        from huggingface_hub.errors import LocalEntryNotFoundError
    except ImportError as exc:
        raise MissingDependencyError("huggingface_hub is not installed; reinstall sketchmotion (pip install -e .)") from exc

    incomplete: tuple[str, Path, list[str]] | None = None
    for repo_id in candidates:
        try:
            folder = Path(snapshot_download(repo_id, revision=revision, cache_dir=cache, local_files_only=True))
        except LocalEntryNotFoundError as exc:
            snapshot = getattr(exc, "snapshot_path", None)  # huggingface_hub's IncompleteSnapshotError
            if snapshot and incomplete is None:
                incomplete = (repo_id, Path(snapshot), [str(exc).split(". ")[0]])
            continue
        except (OSError, ValueError) as exc:
            raise ModelNotFoundError(f"could not read the cached {layout.kind} {repo_id}: {exc}") from exc
        problems = check_folder(folder, layout)
        if not problems:
            return _source_from_folder(folder, canonical, folder.name, True, layout)
        incomplete = incomplete or (repo_id, folder, problems)

    if offline:
        where = f"revision {revision} of " if revision else ""
        if incomplete:
            repo_id, folder, problems = incomplete
            reason = f"the cached copy of {repo_id} in {folder} is incomplete ({'; '.join(problems)})"
        else:
            reason = f"{where}{canonical} is not in the Hugging Face cache {cache}"
            if "/" in name and canonical not in _KNOWN_HUB_IDS:  # "runs/model" may have meant a folder
                reason += f" (and there is no local folder {name})"
        raise ModelNotFoundError(f"{layout.kind} {canonical} is not available offline: {reason}; {hint}")
    return _download_snapshot(candidates, canonical, revision, cache, layout, prefer_fp16, option)


def select_hub_files(files: Iterable[str], layout: Layout, prefer_fp16: bool) -> list[str]:
    """The repository files worth downloading for ``layout``: configs, tokenizer/processor files and
    ONE weight set per part (fp16 when ``prefer_fp16`` and present, else full precision;
    safetensors before bin). ``files`` are repo-relative paths."""
    files = list(files)
    chosen = []
    for path in files:
        folder, _, base = path.rpartition("/")
        if folder == "" and base == "model_index.json":
            chosen.append(path)
            continue
        part = next((p for p in layout.parts if p.subfolder == folder), None)
        if part is None:
            continue
        if base.endswith((".json", ".txt")) and not _WEIGHT_FILE.match(base):
            chosen.append(path)
    for part in layout.parts:
        if not part.weights:
            continue
        prefix = f"{part.subfolder}/" if part.subfolder else ""
        names = [path[len(prefix):] for path in files if path.startswith(prefix) and "/" not in path[len(prefix):]]
        groups = classify_weight_files(names, part.weights)
        if not groups:
            continue
        variants = [group.variant for group in groups]
        variant = choose_variant(variants, torch.float16 if prefer_fp16 else torch.float32, "auto")
        group = next(group for group in groups if group.variant == variant)
        chosen.extend(prefix + name for name in group.files)
    return sorted(set(chosen))


def _download_snapshot(
    candidates: list[str],
    canonical: str,
    revision: str | None,
    cache: Path,
    layout: Layout,
    prefer_fp16: bool,
    option: str,
) -> ModelSource:
    """Download the files :func:`select_hub_files` picks (the only network access of sketchmotion)."""
    hint = _how_to_get(canonical, option)
    unreachable = probe_hub()
    if unreachable:
        raise ModelNotFoundError(f"{layout.kind} {canonical} is not cached in {cache} and the hub {unreachable}; {hint}")
    from huggingface_hub import HfApi, snapshot_download
    from huggingface_hub.errors import RepositoryNotFoundError, RevisionNotFoundError

    last_error: Exception | None = None
    for repo_id in candidates:
        try:
            files = HfApi().list_repo_files(repo_id, revision=revision)
            patterns = select_hub_files(files, layout, prefer_fp16)
            folder = Path(snapshot_download(repo_id, revision=revision, cache_dir=cache, allow_patterns=patterns))
        except RevisionNotFoundError as exc:
            raise ConfigError(f"revision {revision!r} does not exist for {repo_id} on the Hugging Face hub") from exc
        except RepositoryNotFoundError as exc:
            last_error = exc
            continue
        except Exception as exc:  # connection, HTTP, disk: one message, the cause stays chained
            raise ModelNotFoundError(
                f"{layout.kind} {canonical} is not cached in {cache} and could not be downloaded "
                f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no details'}); {hint}"
            ) from exc
        problems = check_folder(folder, layout)
        if problems:
            raise ModelNotFoundError(f"the hub repository {repo_id} is not a complete {layout.kind}: {'; '.join(problems)}")
        return _source_from_folder(folder, canonical, folder.name, True, layout)
    raise ModelNotFoundError(
        f"{layout.kind} {canonical} was not found on the Hugging Face hub ({last_error}); check the id, "
        f"log in with `huggingface-cli login` if it is gated, or pass {option} PATH"
    )


# ----------------------------------------------------------------------------------------------
# Loading


def _require(module: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{module} is not installed (needed to load pretrained models); reinstall sketchmotion (pip install -e .)"
        ) from exc


def _diffusers_kwargs() -> dict[str, Any]:
    # Without accelerate diffusers warns and falls back to low_cpu_mem_usage=False; say it up front.
    return {} if importlib.util.find_spec("accelerate") is not None else {"low_cpu_mem_usage": False}


def _load_part(source: ModelSource, part: str, loader: Any, **kwargs: Any) -> Any:
    """``loader.from_pretrained`` on one part of a resolved folder, never touching the network."""
    subfolder = source.layout.part(part).subfolder
    if subfolder:
        kwargs["subfolder"] = subfolder
    try:
        with quiet_progress_bars():
            return loader.from_pretrained(str(source.path), local_files_only=True, **kwargs)
    except (OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelNotFoundError(
            f"could not load {part} of {source.layout.kind} {source.model_id} from {source.path}: {first}"
        ) from exc


@dataclass
class TextToVideoComponents:
    """The separately loaded parts of a ModelScope-style text-to-video model (diffusers style).

    ``unet``: ``UNet3DConditionModel`` taking latents ``(B, C, F, h, w)``; ``vae``:
    ``AutoencoderKL`` (frames ``(F, 3, H, W)`` in [-1, 1]); ``text_encoder``: ``CLIPTextModel``
    (None once released, see :class:`~sketchmotion.guidance.sds.SDSGuidance`); ``tokenizer``;
    ``scheduler``: ``DDPMScheduler`` (its ``alphas_cumprod`` define the noise levels).
    All models are in eval mode with ``requires_grad`` off, on ``device`` in ``dtype``.
    """

    unet: Any
    vae: Any
    text_encoder: Any
    tokenizer: Any
    scheduler: Any
    model_id: str
    revision: str | None
    path: Path | None = None
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    dtype: torch.dtype = torch.float32
    variants: dict[str, str | None] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """JSON-ready identification for run configs and reports."""
        return {
            "model": self.model_id,
            "revision": self.revision,
            "path": str(self.path) if self.path else None,
            "device": str(self.device),
            "dtype": str(self.dtype).removeprefix("torch."),
            "variants": dict(self.variants),
            "parameters": {
                name: sum(p.numel() for p in module.parameters())
                for name, module in (("unet", self.unet), ("vae", self.vae), ("text_encoder", self.text_encoder))
                if module is not None
            },
            "versions": library_versions(),
        }


def _freeze(module: Any, device: torch.device) -> Any:
    module.requires_grad_(False)
    module.eval()
    return module.to(device)


def load_text_to_video(
    model: str | os.PathLike | ModelSource = DEFAULT_TEXT_TO_VIDEO,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    variant: str | None = "auto",
    *,
    local_files_only: bool | None = None,
) -> TextToVideoComponents:
    """Load UNet3DConditionModel, AutoencoderKL, CLIPTextModel, CLIPTokenizer and DDPMScheduler one by one.

    ``model``: hub id, folder or an already resolved :class:`ModelSource`. ``dtype``: None/"auto"
    = float16 on CUDA, float32 elsewhere. ``variant``: "auto" (fp16 weights for a float16 dtype
    when present), "fp16" (required) or None (full-precision weights required). The deprecated
    ``TextToVideoSDPipeline`` is not used.
    """
    torch_device = resolve_device(device)
    torch_dtype = resolve_dtype(dtype, torch_device)
    if isinstance(model, ModelSource):
        source = model
    else:
        source = resolve_model_source(
            model, revision, local_files_only, layout=TEXT_TO_VIDEO_LAYOUT, prefer_fp16=torch_dtype == torch.float16
        )
    diffusers = _require("diffusers")
    transformers = _require("transformers")
    variants = {}
    for part in ("unet", "vae", "text_encoder"):
        variants[part] = choose_variant(source.variants(part), torch_dtype, variant)
    extra = _diffusers_kwargs()
    unet = _load_part(source, "unet", diffusers.UNet3DConditionModel, dtype=torch_dtype, variant=variants["unet"], **extra)
    vae = _load_part(source, "vae", diffusers.AutoencoderKL, dtype=torch_dtype, variant=variants["vae"], **extra)
    text_encoder = _load_part(
        source, "text_encoder", transformers.CLIPTextModel, dtype=torch_dtype, variant=variants["text_encoder"]
    )
    tokenizer = _load_part(source, "tokenizer", transformers.CLIPTokenizer)
    scheduler = _load_part(source, "scheduler", diffusers.DDPMScheduler)
    return TextToVideoComponents(
        unet=_freeze(unet, torch_device),
        vae=_freeze(vae, torch_device),
        text_encoder=_freeze(text_encoder, torch_device),
        tokenizer=tokenizer,
        scheduler=scheduler,
        model_id=source.model_id,
        revision=source.revision,
        path=source.path,
        device=torch_device,
        dtype=torch_dtype,
        variants=variants,
    )


def _pil_image_processor(transformers: Any, pil_name: str, fallback: str) -> Any:
    # The PIL processors give the same preprocessing on every machine (with or without torchvision),
    # so evaluation numbers compare across runs; transformers 4 only has the PIL-based class.
    return getattr(transformers, pil_name, None) or getattr(transformers, fallback)


def _load_eval_model(
    model: str | os.PathLike | ModelSource,
    device: str | torch.device,
    dtype: str | torch.dtype | None,
    revision: str | None,
    local_files_only: bool | None,
    layout: Layout,
    option: str,
    model_class: str,
    processor_class: str,
    image_processor: tuple[str, str],
) -> tuple[Any, Any]:
    torch_device = resolve_device(device)
    torch_dtype = torch.float32 if dtype is None else resolve_dtype(dtype, torch_device)
    source = model if isinstance(model, ModelSource) else resolve_model_source(
        model, revision, local_files_only, layout=layout, option=option
    )
    transformers = _require("transformers")
    variant = choose_variant(source.variants("model"), torch_dtype, "auto")
    network = _load_part(source, "model", getattr(transformers, model_class), dtype=torch_dtype, variant=variant)
    tokenizer = _load_part(source, "tokenizer", transformers.CLIPTokenizer)
    images = _load_part(source, "image_processor", _pil_image_processor(transformers, *image_processor))
    processor = getattr(transformers, processor_class)(image_processor=images, tokenizer=tokenizer)
    network = _freeze(network, torch_device)
    network.sketchmotion_source = source  # read back by model_description()
    return network, processor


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
    ``model_description(model)`` gives the id, revision and versions for reports.
    """
    return _load_eval_model(
        model, device, dtype, revision, local_files_only, CLIP_LAYOUT, "--clip-model",
        "CLIPModel", "CLIPProcessor", ("CLIPImageProcessorPil", "CLIPImageProcessor"),
    )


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
    return _load_eval_model(
        model, device, dtype, revision, local_files_only, XCLIP_LAYOUT, "--xclip-model",
        "XCLIPModel", "XCLIPProcessor", ("VideoMAEImageProcessorPil", "VideoMAEImageProcessor"),
    )


def model_description(model: Any) -> dict[str, Any]:
    """Id, revision, folder and library versions of a model returned by :func:`load_clip` / :func:`load_xclip`."""
    source = getattr(model, "sketchmotion_source", None)
    if source is None:
        return {"model": getattr(getattr(model, "config", None), "_name_or_path", None), "versions": library_versions()}
    return source.describe()
