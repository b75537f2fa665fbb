"""The run folder: the file names ``animate`` writes and everything that reads them back.

A run folder holds::

    config.json      the resolved RunConfig (read by resume, eval, ablate, inspect)
    checkpoint.pt    the optimisation state (every checkpoint_every steps and at the end)
    animation.npz    the result (re-exportable with ``sketchmotion export``)
    history.json     the loss terms of every step
    losses.png, motion.png, filmstrip.png    the run's pictures (:mod:`.report`)
    eval.json, animation.svg                 written by ``ablate``: the cached scores, a preview
    attempts.jsonl   written by ``batch`` / ``ablate``: one line per event of each attempt at the run

This module is the only place those names are written. It sits low (it needs the animation file
format, not the optimiser): the loop, the evaluation and the pipeline all read a run through it.
``config.json`` is read here as a JSON object (:func:`read_config_file`);
:meth:`~sketchmotion.optim.RunConfig.load` builds the typed config from that object (every value
type- and range-checked; its file paths absolute as ``animate`` writes them, or relative to the
run folder).

A run folder is untrusted input (it is what people share): every reader here takes regular files
within the limits of :mod:`sketchmotion.limits` only, and ``checkpoint.pt`` is read weights-only
(:func:`load_checkpoint`): nothing in a run folder can run code.
"""

from __future__ import annotations

import json
import os
import re
import stat
from enum import Enum
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..animation import Animation
from .. import names
from ..bounded_io import check_regular_file, finite_json, read_bytes, read_json, read_npz
from ..errors import AnimationFileError, CheckpointError, ConfigError, InputError, OutputPathError
from ..io import atomic_path, atomic_write_text
from ..limits import MAX_CHECKPOINT_BYTES, MAX_CONFIG_BYTES, MAX_HISTORY_BYTES, MAX_NPZ_BYTES, MAX_RUN_LOG_BYTES
from ..video_io import check_video_budget

CONFIG_NAME = "config.json"
CHECKPOINT_NAME = "checkpoint.pt"
ANIMATION_NAME = "animation.npz"
HISTORY_NAME = "history.json"
EVAL_NAME = "eval.json"
"""``ablate``'s cached evaluation of the run (with what it was computed from)."""
PREVIEW_NAME = "animation.svg"
"""``ablate``'s animated-SVG preview of the run."""
ATTEMPTS_NAME = "attempts.jsonl"
"""``batch``'s log of the run: one JSON line per event (``start``, ``running`` with the step it
resumed from, ``done`` / ``failed`` / ``interrupted``), each with the worker (``host:pid``); a
``start`` not followed by an end is an attempt whose worker was lost. Appended, never rewritten."""
GENERATED_NAME = "generated.npz"
"""``--method video``: the clip sampled from the prior (``frames``: ``(F, S, S, 3)`` uint8 RGB), the
fit's target; a resumed run reads it instead of sampling again."""
GENERATED_VIDEO_NAME = "generated.mp4"
"""The same clip as a video, to watch."""
GENERATED_PICTURE = "generated.png"
"""The same clip as a filmstrip, beside ``filmstrip.png`` (the fitted result)."""
LOSSES_PICTURE = "losses.png"
MOTION_PICTURE = "motion.png"
FILMSTRIP_PICTURE = "filmstrip.png"
RUN_PICTURES = (LOSSES_PICTURE, MOTION_PICTURE, FILMSTRIP_PICTURE)
assert RUN_PICTURES == names.RUN_PICTURES  # the CLI's help reads them from sketchmotion.names

_RESULTS = (ANIMATION_NAME, CHECKPOINT_NAME, HISTORY_NAME, EVAL_NAME, PREVIEW_NAME, GENERATED_NAME)
"""What a run made with one configuration leaves that another must not resume or reuse."""

RUN_FILE_NAMES = frozenset({
    CONFIG_NAME, CHECKPOINT_NAME, ANIMATION_NAME, HISTORY_NAME, EVAL_NAME, PREVIEW_NAME, ATTEMPTS_NAME,
    GENERATED_NAME, GENERATED_VIDEO_NAME, GENERATED_PICTURE, *RUN_PICTURES,
})
"""Every name this module writes into a run folder."""

CONFIG_SIGNATURE = ("sketch", "prompt", "optim", "losses")
"""Keys every ``config.json`` we wrote holds (``optim`` and ``losses`` as objects): how a folder
with a ``config.json`` is told from another program's (see :meth:`RunFolder.is_run_folder`)."""

_OUR_TEMP_FILE = re.compile(r"\..+\.\d+-[0-9a-f]+\.part.*")
"""The temporary names :func:`sketchmotion.io.atomic_path` writes before renaming (a killed run leaves them)."""

_NOT_IDENTITY = (("device",), ("motion", "seed"))
"""Config fields that do not change a run's result: where it ran, and ``motion.seed`` (a run's
network is built with ``optim.seed``)."""


class RunStatus(str, Enum):
    """How a run is (or was) done: from scratch, from its checkpoint, or not at all (finished earlier).

    The values are the words ``ablate`` writes into ``results.jsonl``.
    """

    ANIMATED = "animated"
    RESUMED = "resumed"
    SKIPPED = "skipped"


def read_config_file(path: str | os.PathLike) -> dict[str, Any]:
    """The JSON object of a ``config.json``; :class:`ConfigError` when it is unreadable or not an object."""
    path = Path(path)
    data = read_json(path, "run config", MAX_CONFIG_BYTES, ConfigError)  # a regular file of at most 1 MB
    if not isinstance(data, dict):
        raise ConfigError(f"cannot read run config {path}: not a JSON object")
    return data


def read_history_file(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a ``history.json`` (a JSON list of dicts); :class:`AnimationFileError` otherwise.

    A NaN or infinite value (``NaN``, ``Infinity``: Python's JSON reads them) is None in the rows,
    so that what is printed of them (``inspect --json``) is strict JSON.
    """
    path = Path(path)
    rows = read_json(path, "loss history", MAX_HISTORY_BYTES, AnimationFileError)
    if not isinstance(rows, list) or not all(isinstance(row, dict) for row in rows):
        raise AnimationFileError(f"{path} is not a loss history (a JSON list of objects)")
    return finite_json(rows)


def is_our_config(data: Any) -> bool:
    """Whether ``data`` (a parsed ``config.json``) looks like a run config we wrote (:data:`CONFIG_SIGNATURE`)."""
    return (isinstance(data, dict) and all(key in data for key in CONFIG_SIGNATURE)
            and isinstance(data["optim"], dict) and isinstance(data["losses"], dict))


def comparable_config(config: Mapping[str, Any] | None) -> Any:
    """A config dict as JSON holds it, without the fields that do not change the result (None if not a dict)."""
    if not isinstance(config, Mapping):
        return None
    data = json.loads(json.dumps(config))
    for path in _NOT_IDENTITY:
        section = data
        for key in path[:-1]:
            section = section.get(key) if isinstance(section, dict) else None
        if isinstance(section, dict):
            section.pop(path[-1], None)
    return data


def load_checkpoint(path: str | os.PathLike, map_location: Any = None) -> dict[str, Any]:
    """The state dict of a ``checkpoint.pt`` (written by :func:`save_checkpoint`).

    Read with ``weights_only=True``: torch's restricted unpickler builds only tensors, numbers,
    strings and plain containers, and refuses anything else. A checkpoint is shared data (run
    folders are copied between people and machines, a batch ``--out`` lives on shared disks), and a
    full unpickle would run whatever code the file names. A checkpoint that needs more (an old or
    foreign one), or that is not a state dict of :func:`save_checkpoint`'s form, is a
    :class:`CheckpointError` (one line, CLI exit code 2), never a crash.
    """
    import pickle

    import torch

    path = Path(path)
    check_regular_file(path, "checkpoint", MAX_CHECKPOINT_BYTES, CheckpointError)
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError:
        raise CheckpointError(
            f"{path} holds more than tensors and plain values (an old or foreign checkpoint); it is not loaded, since "
            "unpickling it could run code: delete it to start the run from step 0"
        ) from None
    except Exception as exc:  # a damaged file: torch raises RuntimeError, EOFError, ValueError, ... by where it breaks
        raise CheckpointError(f"{path} is not a readable checkpoint ({type(exc).__name__}); delete it to start the run from step 0") from None
    return check_checkpoint_state(state, path)


_CHECKPOINT_KEYS = ("step", "model", "opt_local", "opt_global", "generator", "torch_rng", "history")
"""What every checkpoint holds (``refiner``, ``opt_refine`` and ``config`` may be None)."""


def check_checkpoint_state(state: Any, path: str | os.PathLike) -> dict[str, Any]:
    """``state`` when it has the form :func:`save_checkpoint` writes (the keys, a step >= 0, state
    dicts, RNG states as byte tensors, a history of rows); :class:`CheckpointError` naming the first difference."""
    import torch

    if not isinstance(state, dict):
        raise CheckpointError(f"{path} is not a sketchmotion checkpoint (not a state dict)")
    missing = [key for key in _CHECKPOINT_KEYS if key not in state]
    if missing:
        raise CheckpointError(f"{path} is not a sketchmotion checkpoint (no {missing[0]!r})")
    step = state["step"]
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise CheckpointError(f"{path}: step must be an integer >= 0")
    for key in ("model", "opt_local", "opt_global"):
        if not isinstance(state[key], dict):
            raise CheckpointError(f"{path}: {key} must be a state dict")
    for key in ("refiner", "opt_refine"):
        if state.get(key) is not None and not isinstance(state[key], dict):
            raise CheckpointError(f"{path}: {key} must be a state dict or None")
    for key in ("generator", "torch_rng"):
        value = state[key]
        if not (isinstance(value, torch.Tensor) and value.dtype == torch.uint8 and value.ndim == 1):
            raise CheckpointError(f"{path}: {key} must be a random generator's state (a byte tensor)")
    history = state["history"]
    if not isinstance(history, list) or not all(isinstance(row, dict) for row in history):
        raise CheckpointError(f"{path}: history must be a list of rows")
    return state


def plain_state(value: Any) -> Any:
    """``value`` with everything :func:`load_checkpoint`'s weights-only reader refuses made plain:
    numpy arrays and scalars become tensors and numbers, enums their values, paths strings; dicts,
    lists and tuples are rebuilt. Tensors, numbers, strings, None are kept."""
    import torch

    if isinstance(value, Enum):
        return plain_state(value.value)
    if value is None or isinstance(value, (torch.Tensor, bool, int, float, str, bytes)):
        return value
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, (torch.dtype, torch.device)):
        return str(value)
    if isinstance(value, Mapping):
        return {plain_state(key): plain_state(item) for key, item in value.items()}
    if isinstance(value, tuple):
        return tuple(plain_state(item) for item in value)
    if isinstance(value, list):
        return [plain_state(item) for item in value]
    raise TypeError(f"cannot write a {type(value).__name__} into a checkpoint (only tensors, numbers, texts and containers)")


def save_checkpoint(path: str | os.PathLike, state: Mapping[str, Any]) -> None:
    """Write a checkpoint atomically (a Ctrl-C while saving leaves the previous one), every value made
    plain (:func:`plain_state`) so that :func:`load_checkpoint`'s weights-only reader takes it back."""
    import torch

    plain = plain_state(dict(state))
    with atomic_path(path) as tmp:
        torch.save(plain, tmp)


def snapshot(value: Any, copy: bool = True) -> Any:
    """A copy of a checkpoint state that later in-place updates cannot reach: every tensor copied to
    the CPU, every dict, list and tuple rebuilt; other values (numbers, strings) are immutable.
    ``copy=False``: tensors already on the CPU are kept, not copied (for a state nothing will
    update again)."""
    import torch

    if isinstance(value, torch.Tensor):
        return value.detach().to("cpu", copy=copy)
    if isinstance(value, Mapping):
        return {key: snapshot(item, copy) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(snapshot(item, copy) for item in value)
    return value


class CheckpointWriter:
    """Writes checkpoints (:func:`save_checkpoint`) on a background thread, one at a time.

    ``write(path, state)`` snapshots ``state`` (:func:`snapshot`, a memory copy) and returns at
    once: the optimisation goes on while the file is written. ``write(path, state, last=True)``
    does not copy what is on the CPU: for the state of a finished run, which nothing updates again
    (the copy of the horse's 860-MB state takes 0.7 s on our CPU). The LiveSketch network's checkpoint
    (its weights and both Adam moments, ~640 MB for 1624 control points) takes seconds to write to a
    new file, as long as tens of optimisation steps. A second ``write`` first waits for the one
    in flight; :meth:`wait` blocks until the last is on disk and raises the error it met, if any.
    As a context manager, leaving it waits (and raises a write's error unless another is already
    propagating). Each file is still written atomically, so a crash mid-write keeps the previous one.
    """

    def __init__(self) -> None:
        self._thread = None
        self._error: BaseException | None = None

    def write(self, path: str | os.PathLike, state: Mapping[str, Any], last: bool = False) -> None:
        import threading

        self.wait()
        copied = snapshot(dict(state), copy=not last)

        def work() -> None:
            try:
                save_checkpoint(path, copied)
            except BaseException as exc:  # handed to the caller by wait()
                self._error = exc

        self._thread = threading.Thread(target=work, name="sketchmotion-checkpoint")
        self._thread.start()

    def wait(self) -> None:
        """Block until the write in flight (if any) is done; raise its error."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def __enter__(self) -> "CheckpointWriter":
        return self

    def __exit__(self, kind, exc, traceback) -> None:
        try:
            self.wait()
        except BaseException:
            if exc is None:
                raise  # else the error already propagating wins


def append_json_line(path: str | os.PathLike, record: Mapping[str, Any]) -> None:
    """Append ``record`` as one JSON line to ``path``: a single ``write`` of the whole line in append
    mode, flushed and fsynced, so readers never see half a line from a finished write and
    concurrent appenders (one line each) do not interleave on a local filesystem.

    Only a regular file is appended to: a symbolic link at ``path`` is not followed (``O_NOFOLLOW``)
    and a FIFO or device is not written (``O_NONBLOCK`` keeps the open from waiting for a reader).

    Raises:
        OutputPathError: ``path`` is a symbolic link or not a regular file.
    """
    line = (json.dumps(dict(record), ensure_ascii=False, allow_nan=False, default=str) + "\n").encode("utf-8")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as exc:
        if os.path.islink(path):
            raise OutputPathError(f"{path} is a symbolic link; the log is not appended through it") from None
        raise OutputPathError(f"cannot append to {path}: {exc.strerror or exc}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OutputPathError(f"{path} is not a regular file; the log is not appended to it")
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


class RunFolder:
    """A run folder's paths and readers (the folder need not exist yet)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    # ---- paths
    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_NAME

    @property
    def checkpoint_path(self) -> Path:
        return self.path / CHECKPOINT_NAME

    @property
    def animation_path(self) -> Path:
        return self.path / ANIMATION_NAME

    @property
    def history_path(self) -> Path:
        return self.path / HISTORY_NAME

    @property
    def eval_path(self) -> Path:
        return self.path / EVAL_NAME

    @property
    def preview_path(self) -> Path:
        return self.path / PREVIEW_NAME

    @property
    def attempts_path(self) -> Path:
        return self.path / ATTEMPTS_NAME

    @property
    def generated_path(self) -> Path:
        return self.path / GENERATED_NAME

    @property
    def generated_video_path(self) -> Path:
        return self.path / GENERATED_VIDEO_NAME

    @property
    def generated_picture_path(self) -> Path:
        return self.path / GENERATED_PICTURE

    def picture_path(self, name: str) -> Path:
        """The path of one of :data:`RUN_PICTURES`."""
        if name not in RUN_PICTURES:
            raise ValueError(f"not a run picture: {name!r}")
        return self.path / name

    def pictures(self) -> list[Path]:
        """The run's pictures that exist, in :data:`RUN_PICTURES` order."""
        return [self.path / name for name in RUN_PICTURES if (self.path / name).is_file()]

    # ---- what is there
    def has_config(self) -> bool:
        return self.config_path.is_file()

    def is_run_folder(self) -> bool:
        """Whether a run may be written here without touching anything of another program's.

        True when the folder does not exist, or holds a ``config.json`` of ours (a regular file with
        :data:`CONFIG_SIGNATURE`; other files beside it are the user's outputs and stay), or holds
        nothing but names a run folder has (:data:`RUN_FILE_NAMES`, our temporary files; e.g. a
        run that failed before writing its config), which includes an empty folder.
        """
        try:
            names = [entry.name for entry in os.scandir(self.path)]
        except FileNotFoundError:
            return True
        except OSError:  # a file, or a folder we may not read
            return False
        if CONFIG_NAME in names:
            if not stat.S_ISREG(os.lstat(self.config_path).st_mode):
                return False  # a link, a folder or a FIFO named config.json is not ours
            try:
                return is_our_config(read_config_file(self.config_path))
            except ConfigError:
                return False
        return all(name in RUN_FILE_NAMES or _OUR_TEMP_FILE.fullmatch(name) for name in names)

    def require_run_folder(self, hint: str = "") -> None:
        """Raise :class:`OutputPathError` unless :meth:`is_run_folder` (``hint``: what to do instead)."""
        if self.is_run_folder():
            return
        if self.path.exists() and not self.path.is_dir():
            raise OutputPathError(f"{self.path} is a file, not a run folder{hint}")
        raise OutputPathError(
            f"{self.path} exists and is not a run folder of sketchmotion (no {CONFIG_NAME} of ours); "
            f"nothing is written into it{hint}"
        )

    def has_checkpoint(self) -> bool:
        return self.checkpoint_path.is_file()

    def has_animation(self) -> bool:
        return self.animation_path.is_file()

    # ---- reading
    def require_config(self) -> Path:
        """The path of ``config.json``; :class:`InputError` when the folder has none (not a run folder)."""
        if not self.has_config():
            raise InputError(f"{self.path} is not a run folder (no {CONFIG_NAME})")
        return self.config_path

    def config_data(self) -> dict[str, Any]:
        """The saved ``config.json`` as a dict (see :func:`read_config_file`); :class:`InputError` without one."""
        return read_config_file(self.require_config())

    def saved_config_data(self) -> dict[str, Any] | None:
        """``config.json`` as a dict, or None when it is missing or unreadable."""
        if not self.has_config():
            return None
        try:
            return read_config_file(self.config_path)
        except ConfigError:
            return None

    def require_animation(self, hint: str = "") -> Path:
        """The path of ``animation.npz``; :class:`AnimationFileError` (naming a checkpoint, ``hint``) without one."""
        if self.has_animation():
            return self.animation_path
        unfinished = " (it has a checkpoint: finish it with `sketchmotion animate --resume`)" if self.has_checkpoint() else ""
        raise AnimationFileError(f"{self.path} is not a run folder: no {ANIMATION_NAME}{unfinished}{hint}")

    def animation(self) -> Animation:
        """The run's :class:`Animation` (see :meth:`require_animation`)."""
        return Animation.load(self.require_animation())

    def generated_clip(self) -> np.ndarray:
        """``generated.npz``'s clip, ``(F, H, W, 3)`` uint8 RGB, its declared shape checked before it is
        inflated (F <= :data:`~sketchmotion.limits.MAX_FRAMES`, H x W <= :data:`~sketchmotion.limits.MAX_VIDEO_FRAME_PIXELS`,
        all <= :data:`~sketchmotion.limits.MAX_VIDEO_PIXELS`); :class:`AnimationFileError` otherwise."""
        path = self.generated_path

        def check(name: str, shape: tuple[int, ...], dtype: np.dtype) -> bool:
            if name != "frames":
                return False
            if dtype != np.uint8 or len(shape) != 4 or shape[3] != 3 or min(shape) < 1:
                raise AnimationFileError(f"{path}: frames must be (frames, height, width, 3) uint8, it declares {shape} {dtype}")
            check_video_budget(shape[0], shape[2], shape[1], f"{path}", AnimationFileError)
            return True

        arrays = read_npz(path, "generated clip", check, MAX_NPZ_BYTES, AnimationFileError)
        if "frames" not in arrays:
            raise AnimationFileError(f"{path} holds no frames")
        return arrays["frames"]

    def history(self) -> list[dict[str, Any]]:
        """The loss terms per step (``[]`` when there is no ``history.json``; a malformed one raises)."""
        return read_history_file(self.history_path) if self.history_path.is_file() else []

    def prompt(self, animation: Animation | None = None) -> str | None:
        """The run's prompt: the animation's metadata, else ``config.json`` (None when neither has one)."""
        prompt = animation.metadata.get("prompt") if animation is not None else None
        if not prompt:
            prompt = (self.saved_config_data() or {}).get("prompt")
        return prompt if isinstance(prompt, str) and prompt else None

    def status_for(self, config: Mapping[str, Any], steps: int) -> RunStatus:
        """How a run of ``config`` (a RunConfig dict) for ``steps`` steps goes on in this folder.

        :attr:`RunStatus.SKIPPED`: ``animation.npz`` was made with the same configuration (every
        setting that changes the result) for at least ``steps`` steps; :attr:`RunStatus.RESUMED`:
        ``config.json`` is the same and there is a checkpoint; else :attr:`RunStatus.ANIMATED`.
        """
        expected = comparable_config(config)
        if self.has_animation():
            try:
                metadata = Animation.load(self.animation_path).metadata
            except AnimationFileError:
                metadata = {}
            if comparable_config(metadata.get("config")) == expected and int(metadata.get("steps", -1)) >= steps:
                return RunStatus.SKIPPED
        if comparable_config(self.saved_config_data()) == expected and self.has_checkpoint():
            return RunStatus.RESUMED
        return RunStatus.ANIMATED

    def attempts(self) -> list[dict[str, Any]]:
        """The events of ``attempts.jsonl`` (``[]`` without one, or when it is not a regular file, e.g. a
        symbolic link; unreadable lines, e.g. a torn last line, are left out)."""
        try:
            if not stat.S_ISREG(os.lstat(self.attempts_path).st_mode):
                return []
        except OSError:
            return []
        data = read_bytes(self.attempts_path, "attempts log", MAX_RUN_LOG_BYTES, InputError)
        events = []
        for line in data.decode("utf-8", errors="replace").splitlines():
            try:
                event = json.loads(line)
            except (ValueError, RecursionError):  # a torn line, a 5000-digit number, deep nesting
                continue
            if isinstance(event, dict):
                events.append(event)
        return events

    def animation_stamp(self) -> dict[str, int]:
        """Size and modification time of ``animation.npz``: what a cached evaluation was made from."""
        stat = self.animation_path.stat()
        return {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns}

    # ---- writing
    def write_history(self, history: Sequence[Mapping[str, Any]]) -> Path:
        return atomic_write_text(self.history_path, json.dumps(finite_json(list(history)), allow_nan=False))  # strict JSON

    def append_attempt(self, event: Mapping[str, Any]) -> None:
        """Append one event to ``attempts.jsonl``: one line in one write, flushed to disk (a log, so not atomic-renamed)."""
        append_json_line(self.attempts_path, event)

    def remove_checkpoint(self) -> bool:
        """Delete ``checkpoint.pt`` when it is a regular file (never a link or a folder of that name).
        Returns whether one was deleted."""
        path = self.checkpoint_path
        if path.is_file() and not path.is_symlink():
            path.unlink()
            return True
        return False

    def remove_results(self) -> None:
        """Delete what another configuration left (animation, checkpoint, history, cached scores, preview).

        Only regular files of those names are deleted; a folder or a symbolic link of such a name is
        left as it is (not ours; a later atomic write replaces a link itself, never its target).
        """
        for name in _RESULTS:
            path = self.path / name
            try:
                if stat.S_ISREG(os.lstat(path).st_mode):
                    path.unlink()
            except FileNotFoundError:
                continue
