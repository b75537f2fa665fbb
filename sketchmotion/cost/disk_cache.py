"""Counts kept on disk between runs: the estimate line of ``animate`` without counting again.

Counting a prior on the meta device (building weightless twins of its UNet, VAE and text encoder,
then tracing one call of each) and a sketch's rasterizer and motion network costs seconds every
time ``animate`` starts, for numbers that depend only on configs and shapes. :func:`remember`
keeps them in ``SKETCHMOTION_CACHE_DIR`` (default ``$XDG_CACHE_HOME/sketchmotion`` or
``~/.cache/sketchmotion``), one small JSON file per key, named by the key's SHA-256 (which
includes the versions of torch, diffusers, transformers and sketchmotion and a digest of the
counting code's sources, so an upgrade or an edit counts anew). ``SKETCHMOTION_CACHE_DIR=off`` turns it off.

A cache file is data like any other: read only if it is a regular file under
:data:`MAX_ENTRY_BYTES`, parsed as JSON of integers, strings and lists into the caller's record
(a malformed one is counted again and overwritten); written atomically; a folder that cannot be
written just means no cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import stat
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

MAX_ENTRY_BYTES = 64 * 1024
"""Largest cache file read (an entry is a few hundred bytes)."""

CACHE_VARIABLE = "SKETCHMOTION_CACHE_DIR"
"""Where counts are kept; ``off`` keeps none."""


def cache_dir() -> Path | None:
    """The folder counts are kept in (not created here), or None when the cache is off."""
    value = os.environ.get(CACHE_VARIABLE, "").strip()
    if value.lower() in ("off", "0", "none"):
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base).expanduser() if base else Path.home() / ".cache") / "sketchmotion"


_COUNTED_PACKAGES = ("cost", "motion", "render", "losses", "geometry")
"""The subpackages whose code decides a count: their sources are part of every key."""


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of the counting code's sources, so that a changed counting rule never reads an old count."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for name in _COUNTED_PACKAGES:
        for source in sorted((package / name).glob("*.py")):
            digest.update(source.name.encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()


def _versions() -> list[str]:
    versions = [f"source={_source_digest()}"]
    for name in ("sketchmotion", "torch", "diffusers", "transformers"):
        try:
            versions.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name}=none")
    return versions


def _entry_path(kind: str, key: Any) -> Path | None:
    folder = cache_dir()
    if folder is None:
        return None
    digest = hashlib.sha256(json.dumps([kind, _versions(), key], sort_keys=True, default=str).encode()).hexdigest()
    return folder / "counts" / f"{kind}-{digest[:40]}.json"


def read_entry(path: Path, max_bytes: int) -> bytes | None:
    """The bytes of a cache file, or None unless it is a regular file (not a link) of at most
    ``max_bytes``; never more than that is read."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > max_bytes:
            return None
        chunks, left = [], max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError:
        return None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    return data if len(data) <= max_bytes else None


def write_entry(path: Path, data: bytes) -> None:
    """Write a cache file atomically (a temporary file, then a rename); a folder that cannot be
    written keeps nothing."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError:  # a read-only or full disk: no cache, same numbers
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass


def _read(path: Path) -> Any:
    data = read_entry(path, MAX_ENTRY_BYTES)
    if data is None:
        return None
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None


def _write(path: Path, value: Any) -> None:
    write_entry(path, json.dumps(value).encode("utf-8"))


def remember(kind: str, key: Any, compute: Callable[[], Any], encode: Callable[[Any], Any],
             decode: Callable[[Any], Any]) -> Any:
    """``compute()``, or what it returned before for ``(kind, key)``.

    ``encode`` turns the result into JSON data; ``decode`` turns that data back into the result and
    raises ``TypeError``/``ValueError``/``KeyError`` on anything malformed (then it is computed again).
    """
    path = _entry_path(kind, key)
    if path is not None:
        data = _read(path)
        if data is not None:
            try:
                return decode(data)
            except (TypeError, ValueError, KeyError, AttributeError):
                pass
    result = compute()
    if path is not None:
        _write(path, encode(result))
    return result
