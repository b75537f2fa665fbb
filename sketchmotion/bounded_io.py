"""Reading untrusted files within limits: regular files only, sizes checked before reading.

Each reader refuses, with a one-line error of the caller's class (an
:class:`~sketchmotion.errors.InputError` subclass, CLI exit code 2), anything that is not a
regular file -- a FIFO would block a plain ``open`` forever, ``/dev/zero`` never ends -- and any
file over the limit it is given (:mod:`sketchmotion.limits`). Files are opened with
``O_NONBLOCK`` and checked with ``fstat`` on the open descriptor, so a FIFO put in place between a
check and the open still cannot block, and at most ``max_bytes + 1`` bytes are ever read (a
``/proc`` file reports size 0 and may be endless).

* :func:`open_regular_file`, :func:`read_bytes`, :func:`read_text`, :func:`read_json`;
* :func:`check_regular_file` for files handed by name to another program (ffmpeg);
* :func:`read_npz`: every member's ``.npy`` header is read from the zip and shown to the caller's
  ``check`` (declared shape and dtype) before a single array byte is inflated; object arrays are
  refused (nothing is ever unpickled).
"""

from __future__ import annotations

import json
import math
import os
import stat
import zipfile
import zlib
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from .errors import InputError
from .limits import MAX_NPY_HEADER_BYTES, MAX_NPZ_MEMBERS, MIB

ErrorType = type[InputError]


def _size_text(num_bytes: int) -> str:
    return f"{num_bytes / MIB:.0f} MB" if num_bytes >= MIB else f"{num_bytes} bytes"


def _kind_of(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_regular_file(path: str | os.PathLike, what: str, max_bytes: int, error: ErrorType = InputError) -> os.stat_result:
    """``os.stat`` of ``path`` (symbolic links followed) when it is a regular file of at most
    ``max_bytes``; else ``error`` naming ``what`` and why. For a file another program opens by name."""
    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    _check_stat(info, path, what, max_bytes, error)
    return info


def _check_stat(info: os.stat_result, path: Path, what: str, max_bytes: int, error: ErrorType) -> None:
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{what} {path} is {_kind_of(info.st_mode)}, not a regular file; refused")
    if info.st_size > max_bytes:
        raise error(f"{what} {path} is too large ({_size_text(info.st_size)}; the limit is {_size_text(max_bytes)})")


def open_regular_file(path: str | os.PathLike, what: str, max_bytes: int, error: ErrorType = InputError) -> BinaryIO:
    """``path`` opened for binary reading, once it is known to be a regular file of at most ``max_bytes``.

    The open never blocks (``O_NONBLOCK``: a FIFO opens at once and is then refused by ``fstat``).
    """
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        _check_stat(os.fstat(fd), path, what, max_bytes, error)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)  # a regular file: ordinary reads from here on
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_bytes(path: str | os.PathLike, what: str, max_bytes: int, error: ErrorType = InputError) -> bytes:
    """The content of a regular file of at most ``max_bytes`` (never more is read, whatever its size says)."""
    with open_regular_file(path, what, max_bytes, error) as handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{what} {path} is too large (over {_size_text(max_bytes)}, the limit)")
    return data


def read_text(path: str | os.PathLike, what: str, max_bytes: int, error: ErrorType = InputError) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``."""
    data = read_bytes(path, what, max_bytes, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text (byte {exc.start})") from None


def parse_json(text: str, where: str, error: ErrorType = InputError) -> Any:
    """``json.loads(text)`` with every way it can fail (bad syntax, an integer of over 4300 digits,
    nesting deeper than the interpreter's stack) turned into ``error`` naming ``where``."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{where} is not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    except ValueError as exc:  # e.g. "Exceeds the limit (4300 digits) for integer string conversion"
        raise error(f"{where} is not usable JSON: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise error(f"{where} is not usable JSON: nested too deeply") from None


def read_json(path: str | os.PathLike, what: str, max_bytes: int, error: ErrorType = InputError) -> Any:
    """The JSON value of a regular UTF-8 file of at most ``max_bytes`` (see :func:`parse_json`)."""
    return parse_json(read_text(path, what, max_bytes, error), f"{what} {path}", error)


def finite_json(value: Any) -> Any:
    """``value`` (parsed JSON) with every NaN or infinite float replaced by None: what strict JSON
    (RFC 8259, ``json.dumps(allow_nan=False)``) can hold."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(item) for item in value]
    return value


# ---------------------------------------------------------------------------------------- .npz
NpyCheck = Callable[[str, tuple[int, ...], np.dtype], bool]
"""``check(name, shape, dtype)`` of :func:`read_npz`: raise to refuse a member, return whether to load it."""

_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, ValueError,
               NotImplementedError, RuntimeError, OverflowError, KeyError, TypeError)
"""What zipfile and numpy's header parser raise for damaged, encrypted or unsupported archives."""


def _npy_header(member: BinaryIO) -> tuple[tuple[int, ...], bool, np.dtype]:
    """``(shape, fortran_order, dtype)`` from an ``.npy`` stream positioned at its start (reads only the header)."""
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(member, max_header_size=MAX_NPY_HEADER_BYTES)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(member, max_header_size=MAX_NPY_HEADER_BYTES)
    else:
        raise ValueError(f"unsupported .npy format version {version}")
    if not isinstance(shape, tuple) or not all(isinstance(side, int) and side >= 0 for side in shape):
        raise ValueError(f"malformed .npy shape {shape!r}")
    return shape, bool(fortran), np.dtype(dtype)


def _read_member_data(member: BinaryIO, shape: tuple[int, ...], fortran: bool, dtype: np.dtype) -> np.ndarray:
    count = math.prod(shape)
    array = np.empty(count, dtype=dtype)
    view = memoryview(array.view(np.uint8)) if array.nbytes else memoryview(b"")
    filled = 0
    while filled < array.nbytes:
        got = member.readinto(view[filled:])
        if not got:
            raise EOFError("the array data is shorter than its header says")
        filled += got
    return array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)


def read_npz(
    path: str | os.PathLike, what: str, check: NpyCheck, max_bytes: int, error: ErrorType = InputError,
    format_name: str = "an .npz file",
) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` (a zip of ``.npy`` files) that ``check`` accepts, by member name.

    The file must be a regular file of at most ``max_bytes`` holding at most
    :data:`~sketchmotion.limits.MAX_NPZ_MEMBERS` ``.npy`` members. Every member's header is read
    first and ``check(name, shape, dtype)`` called with what it declares (name without ``.npy``);
    it raises to refuse the file and returns whether to load the member. ``format_name`` says what
    the file is not when it is no zip of ``.npy`` members (``"a sketchmotion animation file"``). Only then are the
    accepted members read, each exactly as many bytes as its header declares (a member that
    inflates to more is never inflated past that). Object (pickled) and structured dtypes are
    refused. Every failure is ``error`` naming ``what`` and the file.
    """
    path = Path(path)
    where = f"{what} {path}"
    arrays: dict[str, np.ndarray] = {}
    with open_regular_file(path, what, max_bytes, error) as handle:
        try:
            archive = zipfile.ZipFile(handle)
        except _ZIP_ERRORS as exc:
            raise error(f"{path} is not {format_name} ({type(exc).__name__})") from None
        with archive:
            infos = archive.infolist()
            if len(infos) > MAX_NPZ_MEMBERS:
                raise error(f"{where} holds {len(infos)} members (the limit is {MAX_NPZ_MEMBERS})")
            headers: dict[str, tuple[zipfile.ZipInfo, tuple[int, ...], bool, np.dtype]] = {}
            for info in infos:
                name = info.filename
                if not name.endswith(".npy") or name[:-4] in headers:
                    raise error(f"{path} is not {format_name} (member {name[:80]!r})")
                try:
                    with archive.open(info) as member:
                        shape, fortran, dtype = _npy_header(member)
                except _ZIP_ERRORS as exc:
                    raise error(f"{where}: member {name[:80]!r} has no valid .npy header ({type(exc).__name__})") from None
                if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
                    raise error(f"{where}: member {name[:80]!r} holds {dtype} values (only plain numbers and text are read)")
                headers[name[:-4]] = (info, shape, fortran, dtype)
            wanted = [key for key, (_, shape, _, dtype) in headers.items() if check(key, shape, dtype)]
            for key in wanted:
                info, shape, fortran, dtype = headers[key]
                try:
                    with archive.open(info) as member:
                        _npy_header(member)
                        arrays[key] = _read_member_data(member, shape, fortran, dtype)
                except _ZIP_ERRORS as exc:
                    raise error(f"{where}: member {key!r} cannot be read ({type(exc).__name__})") from None
    return arrays
