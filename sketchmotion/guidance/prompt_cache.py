"""Prompt embeddings kept on disk between runs: a repeat run of a prompt reads no text encoder.

SDS encodes its two prompts (the negative and the run's) once, then releases the text encoder. A
run that repeats a prompt (another seed, preset or drawing) would load that encoder again for the
same ``(2, L, D)`` numbers: for the toy prior 0.35 s on our CPU (transformers' CLIP code and the
tiny encoder's weights; diffusers has imported the rest of transformers already), for
ModelScope's prior its ~700 MB OpenCLIP text encoder, read from disk and moved to the device.
:func:`prompt_key` names what the numbers depend on -- the model (hub id and revision, or folder),
its family, a fingerprint of every file of its ``text_encoder/`` and ``tokenizer/`` (name, size,
modification time: a changed or replaced file is a new key), the prompts, the device type and
dtype, and the versions of sketchmotion, torch and transformers. The embeddings are kept under
``SKETCHMOTION_CACHE_DIR`` (:func:`~sketchmotion.cost.disk_cache.cache_dir`; ``off`` keeps none)
in ``prompts/``, one safetensors file per key, named by the key's SHA-256.

A cache file is data like any other: read only if it is a regular file (not a link) under
:data:`MAX_ENTRY_BYTES`, parsed by safetensors (a plain tensor format: nothing in it can run), and
used only if it holds exactly one tensor of the expected dtype and form; anything else is encoded
again and overwritten. Written atomically; a folder that cannot be written just means no cache.
"""

from __future__ import annotations

import hashlib
import json
import stat
from importlib import metadata
from pathlib import Path
from typing import Any

import torch

from ..cost.disk_cache import cache_dir, read_entry, write_entry

MAX_ENTRY_BYTES = 64 * 1024 * 1024
"""Largest cache file read (ModelScope's two prompts: 0.3 MB; Wan's, float32: 16 MB)."""

MAX_FINGERPRINT_FILES = 256
"""A text encoder or tokenizer folder of more files than this is not cached (a real one has < 10)."""

_TEXT_PARTS = ("text_encoder", "tokenizer")


def _versions() -> list[str]:
    versions = []
    for name in ("sketchmotion", "torch", "transformers"):
        try:
            versions.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name}=none")
    return versions


def _fingerprint(folder: Path) -> list[list[Any]] | None:
    """``[[relative name, size, mtime_ns], ...]`` of the text parts' files (None: not cacheable)."""
    rows: list[list[Any]] = []
    for part in _TEXT_PARTS:
        base = folder / part
        if not base.is_dir():
            return None
        for path in sorted(base.rglob("*")):
            if len(rows) >= MAX_FINGERPRINT_FILES:
                return None
            try:
                info = path.stat()  # a hub snapshot's files are links to its blobs: their targets count
            except OSError:
                return None
            if stat.S_ISREG(info.st_mode):
                rows.append([str(path.relative_to(folder)), info.st_size, info.st_mtime_ns])
    return rows


def prompt_key(source: Any, family: str, prompts: list[str], device: torch.device, dtype: torch.dtype) -> Path | None:
    """The cache file of ``prompts`` encoded by the text encoder of ``source`` (a resolved
    :class:`~sketchmotion.pretrained.source.ModelSource`), or None when nothing is cached (the cache
    is off, or the folder has no text parts to fingerprint)."""
    folder = cache_dir()
    if folder is None or source.path is None:
        return None
    fingerprint = _fingerprint(Path(source.path))
    if fingerprint is None:
        return None
    key = [source.model_id, source.revision, str(source.path), family, fingerprint, list(prompts), torch.device(device).type,
           str(dtype), _versions()]
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    return folder / "prompts" / f"{digest[:40]}.safetensors"


def load_embeddings(path: Path | None, count: int, dtype: torch.dtype) -> torch.Tensor | None:
    """The cached embeddings ``(count, L, D)`` of ``dtype`` at ``path``, or None (no usable entry)."""
    data = read_entry(path, MAX_ENTRY_BYTES) if path is not None else None
    if data is None:
        return None
    try:
        from safetensors.torch import load

        tensors = load(data)
    except Exception:  # any malformed file (safetensors raises its own error types): encode again
        return None
    embeddings = tensors.get("embeddings")
    if (set(tensors) != {"embeddings"} or embeddings.dtype != dtype or embeddings.dim() != 3
            or embeddings.shape[0] != count or not bool(torch.isfinite(embeddings).all())):
        return None
    return embeddings


def save_embeddings(path: Path | None, embeddings: torch.Tensor) -> None:
    """Keep ``embeddings (N, L, D)`` at ``path`` (atomically; a failed write keeps nothing)."""
    if path is None:
        return
    from safetensors.torch import save

    write_entry(path, save({"embeddings": embeddings.detach().to("cpu").contiguous()}))
