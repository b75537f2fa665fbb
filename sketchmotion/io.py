"""Atomic file writing: every output goes to a temporary file in the same folder, then is renamed.

A killed process cannot half-write a destination, but it can leave its temporary file behind. The
temporary name carries the writer's process id (``.NAME.<pid>-<token>.part.EXT``), so the next
write of the same destination removes the ones whose process is gone (and, from before this naming,
``mkstemp`` names older than :data:`STALE_TEMP_AGE_S`) while never touching a live writer's file.
Where a destination cannot be written at all (a parent is a regular file, no permission) the
error is an :class:`~sketchmotion.errors.OutputPathError` naming the reason.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import time
from pathlib import Path
from typing import Callable, Iterator

from .errors import OutputPathError

STALE_TEMP_AGE_S = 3600.0
"""A temporary file of a destination without a process id in its name is stale after this long (s)."""


def check_writable_path(path: str | os.PathLike) -> None:
    """Raise :class:`OutputPathError` when ``path`` cannot be created: its nearest existing ancestor
    is not a folder (a regular file, say), or is a folder this process may not write into.

    Writes nothing; the folders up to ``path`` may not exist yet (they are created on writing).
    """
    path = Path(os.fspath(path))
    ancestor = path.absolute().parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        if ancestor.is_symlink():  # a dangling link: mkdir would fail on it
            raise OutputPathError(f"cannot write {path}: {ancestor} is a broken symbolic link")
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"cannot write {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {path}: no permission to write in {ancestor}")


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        check_writable_path(path)  # names the cause in one line when it is one of the usual ones
        raise OutputPathError(f"cannot create the folder of {path}: {exc.strerror or exc}") from None


def _temp_name(prefix: str, suffix: str) -> str:
    return f"{prefix}{os.getpid()}-{secrets.token_hex(4)}{suffix}"


def _remove_stale(folder: Path, prefix: str, suffix: str) -> None:
    """Remove temporary files (or folders) of one destination whose writer is gone (see the module docstring)."""
    ours = re.compile(re.escape(prefix) + r"(\d+)-[0-9a-f]+" + re.escape(suffix))
    legacy = re.compile(re.escape(prefix) + r"[A-Za-z0-9_]{8}" + re.escape(suffix))  # tempfile.mkstemp's names
    try:
        entries = [entry for entry in os.scandir(folder) if entry.name.startswith(prefix) and entry.name.endswith(suffix)]
    except OSError:
        return
    for entry in entries:
        match = ours.fullmatch(entry.name)
        try:
            if match is not None:
                if _process_alive(int(match.group(1))):
                    continue
            elif legacy.fullmatch(entry.name) is None or time.time() - entry.stat(follow_symlinks=False).st_mtime < STALE_TEMP_AGE_S:
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                os.unlink(entry.path)
        except OSError:  # removed meanwhile, or not ours to remove: never a reason to fail the write
            continue


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True  # this process may be writing the same destination in another thread
    if pid <= 0:
        return False  # not a process id (0 and negatives would signal process groups)
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    except (OverflowError, ValueError):  # not a process id at all
        return False
    return True


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``, else delete it.

    The temporary name keeps the extension (or ``suffix``) so libraries that pick a format from
    the file name still work. Stale temporary files of the same destination are removed first.

    Raises:
        OutputPathError: ``path`` cannot be created there (a parent is a file, no permission).
    """
    path = Path(path)
    _make_parent(path)
    ext = suffix if suffix is not None else "".join(path.suffixes[-2:]) or path.suffix
    prefix, tail = f".{path.stem}.", f".part{ext}"
    _remove_stale(path.parent, prefix, tail)
    tmp_path = path.parent / _temp_name(prefix, tail)
    try:
        fd = os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for any new file
    except OSError as exc:
        raise OutputPathError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically and return the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, replaceable: Callable[[os.DirEntry], bool] | None = None) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path`` (an old one is removed).

    Stale temporary folders of the same destination are removed first, as for :func:`atomic_path`.
    The old folder is first renamed aside under a name of this process's own, so no folder of
    anyone else's is ever removed in its place.

    Args:
        replaceable: when given, an existing ``path`` is replaced only if every entry in it passes
            (checked again just before the swap), and of the old folder only those entries are
            deleted, one by one (never a whole subtree), then the emptied folder; an entry that
            appeared meanwhile stays, with its folder, beside ``path``. ``None``: the old folder
            is removed as a whole.

    Raises:
        OutputPathError: ``path`` cannot be created there (a parent is a file, no permission), or
            holds an entry ``replaceable`` refuses.
    """
    path = Path(path)
    _make_parent(path)
    prefix, tail = f".{path.name}.", ".part"
    _remove_stale(path.parent, prefix, tail)
    tmp = path.parent / _temp_name(prefix, tail)
    try:
        tmp.mkdir(mode=0o777)  # the umask applies
    except OSError as exc:
        raise OutputPathError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        yield tmp
        if not os.path.lexists(path):
            os.replace(tmp, path)
            return
        if replaceable is not None:
            _check_replaceable(path, replaceable)
        old = path.parent / _temp_name(prefix, ".old")  # not ".part": stale removal never touches it
        os.replace(path, old)
        os.replace(tmp, path)
        if replaceable is None:
            shutil.rmtree(old, ignore_errors=True)
            return
        for entry in os.scandir(old):
            if replaceable(entry):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
        with contextlib.suppress(OSError):  # not empty: something appeared meanwhile, and it stays
            os.rmdir(old)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _check_replaceable(path: Path, replaceable: Callable[[os.DirEntry], bool]) -> None:
    if path.is_symlink() or not path.is_dir():
        raise OutputPathError(f"{path} exists and is not a folder; it is not replaced")
    foreign = sorted(entry.name for entry in os.scandir(path) if not replaceable(entry))
    if foreign:
        raise OutputPathError(f"{path} holds {foreign[0]!r}, which this tool did not write; the folder is not replaced")
