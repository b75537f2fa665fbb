"""Resolving a model name to a complete local folder: the only network access of sketchmotion.

A model is named by a Hugging Face hub id (``ali-vilab/text-to-video-ms-1.7b``) or a local folder.
:func:`resolve_model_source` turns either into a local folder that is known to be complete (see
:mod:`.layouts`); every ``from_pretrained`` call then reads that folder with
``local_files_only=True``, so the hub libraries never go to the network on their own (no silent
retry loops). The network is used in exactly one place, :func:`_download_snapshot`, and only when
offline mode is off (:func:`~.environment.offline_requested`). A local folder needs no hub library
at all. When weights are missing, :class:`~sketchmotion.errors.ModelNotFoundError` says what is
missing and how to get it.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import torch

from ..errors import ConfigError, InputError, MissingDependencyError, ModelNotFoundError
from ..limits import MAX_MODEL_CONFIG_BYTES, MAX_TOKENIZER_BYTES, MAX_TRAIN_TIMESTEPS
from .toy import TOY_DIRS, TOY_MODEL
from .environment import hub_cache_dir, library_versions, offline_requested, probe_hub
from .layouts import (
    DEFAULT_TEXT_TO_VIDEO,
    KNOWN_HUB_IDS,
    LAYOUTS,
    RENAMED_HUB_IDS,
    TEXT_TO_VIDEO_LAYOUT,
    Layout,
    WeightFile,
    check_folder,
    choose_variant,
    classify_weight_files,
    folder_weights,
    is_weight_file,
    read_model_json,
)

_HUB_ID = re.compile(r"^(?:[A-Za-z0-9][\w.\-]*/)?[A-Za-z0-9][\w.\-]*$")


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
        + (f" (or try the pipeline now with the shipped toy prior: {option} {TOY_MODEL} \"moving right\")"
           if option == "--model" else "")
    )


def _looks_like_path(model: str) -> bool:
    return (
        model.startswith((".", "/", "~"))
        or "\\" in model
        or model.count("/") > 1
        or model.endswith("/")
        or not _HUB_ID.match(model)
    )


def check_model_files(path: Path, layout: Layout) -> None:
    """Refuse a model folder the loaders could hang on or be flooded by, before any of them reads it.

    Every entry of the folder and of its parts' subfolders must be a folder or a regular file
    (diffusers and transformers open whatever they find by name: a FIFO would block them forever);
    its JSON files are at most :data:`~sketchmotion.limits.MAX_MODEL_CONFIG_BYTES` and its tokenizer
    files :data:`~sketchmotion.limits.MAX_TOKENIZER_BYTES`; a scheduler's ``num_train_timesteps`` is an
    integer in ``[1, MAX_TRAIN_TIMESTEPS]`` (the scheduler allocates tables of that length).

    Raises:
        InputError: naming the file and the limit.
    """
    folders = dict.fromkeys([path, *(path / part.subfolder for part in layout.parts if part.subfolder)])
    for folder in folders:
        if not folder.is_dir():
            continue
        for entry in folder.iterdir():
            try:
                info = entry.stat()
            except OSError:  # a dangling link: the layout check or the loader names it
                continue
            if stat.S_ISDIR(info.st_mode):
                continue
            if not stat.S_ISREG(info.st_mode):
                raise InputError(f"{entry} in the model folder is not a regular file (a FIFO or a device); refused")
            name = entry.name
            limit = (MAX_TOKENIZER_BYTES if name in _TOKENIZER_NAMES or name.endswith((".txt", ".model"))
                     else MAX_MODEL_CONFIG_BYTES if name.endswith(".json") and not is_weight_file(name) else None)
            if limit is not None and info.st_size > limit:
                raise InputError(f"{entry} is too large ({info.st_size / 2**20:.0f} MB; the limit is {limit // 2**20} MB)")
    for part in layout.parts:
        scheduler_file = path / part.subfolder / "scheduler_config.json"
        if part.name == "scheduler" and scheduler_file.is_file():
            config = read_model_json(scheduler_file, "scheduler config")
            steps = config.get("num_train_timesteps", 1000) if isinstance(config, dict) else None
            if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_TRAIN_TIMESTEPS:
                raise InputError(
                    f"{scheduler_file}: num_train_timesteps must be an integer in [1, {MAX_TRAIN_TIMESTEPS}], got {str(steps)[:40]}"
                )


_TOKENIZER_NAMES = frozenset({"tokenizer.json", "vocab.json", "merges.txt", "spiece.model"})
"""Tokenizer files, larger than configs (UMT5's ``tokenizer.json`` is 16 MB)."""


def _source_from_folder(path: Path, model_id: str, revision: str | None, from_hub: bool, layout: Layout) -> ModelSource:
    check_model_files(path, layout)
    weights = {}
    for part in layout.parts:
        if part.weights:
            folder = path / part.subfolder if part.subfolder else path
            weights[part.name] = tuple(folder_weights(folder, part.weights))
    return ModelSource(path, model_id, revision, from_hub, layout, weights)


_DENOISER_CLASSES = {
    "text-to-video model": ("unet", ("UNet3DConditionModel",)),
    "AnimateDiff text-to-video model": ("unet", ("UNetMotionModel", "UNet2DConditionModel")),
    "Wan text-to-video model": ("transformer", ("WanTransformer3DModel",)),
}


def _check_model_index(path: Path, layout: Layout) -> None:
    """A ``model_index.json`` that names another denoiser class means a different kind (family) of model."""
    if layout.kind not in _DENOISER_CLASSES or not (path / "model_index.json").is_file():
        return
    index = read_model_json(path / "model_index.json", "model index", ModelNotFoundError)
    key, classes = _DENOISER_CLASSES[layout.kind]
    entry = index.get(key) if isinstance(index, dict) else None
    if isinstance(entry, list) and len(entry) == 2 and entry[1] not in (None, *classes):
        raise InputError(
            f"{path} is not a {layout.kind}: its model_index.json names {key} {entry[1]} (expected "
            f"{' or '.join(classes)}); pass --model with a text-to-video model such as {DEFAULT_TEXT_TO_VIDEO}, "
            "or --prior-family for a folder of another family"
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

    * A folder is checked part by part (see :mod:`.layouts`); ``revision`` must be None.
    * A hub id (old ``damo-vilab/…`` names are mapped to ``ali-vilab/…`` and both are searched) is
      first looked up in the local cache without network (instant). If it is not there and offline
      mode is off (:func:`offline_requested`), the needed files are downloaded (only the weights to
      be loaded: fp16 ones when ``prefer_fp16`` and they exist).
    * ``layout``: :data:`TEXT_TO_VIDEO_LAYOUT`, :data:`CLIP_LAYOUT`, :data:`XCLIP_LAYOUT` or one
      of their names ``"text-to-video"``, ``"clip"``, ``"xclip"``.
    * ``option``: the CLI option named in messages (``--model``, ``--clip-model``...).
    * ``"toy"`` names the shipped toy model of the layout's kind (:data:`~.toy.TOY_DIRS`): the toy
      prior, the toy CLIP or the toy X-CLIP.

    Raises :class:`ModelNotFoundError` (missing or incomplete weights, hub unreachable),
    :class:`InputError` (a folder of another kind of model), :class:`ConfigError` (bad revision).
    """
    if isinstance(layout, str):
        layout = LAYOUTS[layout]
    name = os.fspath(model).strip()
    if not name:
        raise ConfigError(f"{option} must name a hub id or a folder")
    if name == TOY_MODEL and layout.kind in TOY_DIRS:
        folder = TOY_DIRS[layout.kind]
        if revision is not None:
            raise ConfigError(f"--revision applies to hub ids, not to the shipped toy {layout.kind}")
        if check_folder(folder, layout):
            raise ModelNotFoundError(f"the toy {layout.kind}'s weights are missing from {folder}; reinstall sketchmotion")
        return _source_from_folder(folder, TOY_MODEL, None, False, layout)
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
            if "/" in name and canonical not in KNOWN_HUB_IDS:  # "runs/model" may have meant a folder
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
        if base.endswith((".json", ".txt")) and not is_weight_file(base):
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
