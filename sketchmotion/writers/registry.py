"""The writer registry: the ``-o`` extension picks the writer.

Each writer lives in its own module of this package and exposes
``write(animation, path, options, frames) -> Path`` and, optionally, ``check(path) -> None``, which
raises :class:`~sketchmotion.errors.InputError` before anything of the export is written (e.g. a
folder that must not be replaced). Adding a format is adding a module and one :class:`WriterSpec`
line to :data:`BUILTIN_WRITERS` (or calling :func:`register_writer`).
Extensions may have several parts (``.lottie.json``); the longest matching one wins.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Callable, Sequence

from ..animation import Animation
from ..errors import ConfigError, InputError, WriterError
from ..io import check_writable_path
from .frames import FrameCache, check_raster_size
from .options import ExportOptions, Playback, output_frame_count

WriteFunction = Callable[[Animation, Path, ExportOptions, FrameCache], Path]

FOLDER = "folder"
"""Pseudo-extension of the frames-folder writer (a path ending in ``/``, an existing folder, or no suffix)."""


@dataclass(frozen=True)
class WriterSpec:
    """One output format.

    Attributes:
        name: short name shown to users (``"gif"``).
        extensions: lower-case file-name endings it is chosen by (``(".gif",)``), or ``(FOLDER,)``.
        module: module holding its ``write`` function, imported on first use.
        description: one line for help texts and summaries.
    """

    name: str
    extensions: tuple[str, ...]
    module: str
    description: str
    raster: bool = False
    """Whether it renders raster frames with resvg (their size is checked before anything is written)."""

    def load(self) -> ModuleType:
        """The writer's module (its ``write`` and optional ``check`` functions), imported on first use."""
        return importlib.import_module(self.module)

    def check(self, path: str | os.PathLike) -> None:
        """Raise :class:`InputError` when this writer must not write ``path`` (writes nothing)."""
        check = getattr(self.load(), "check", None)
        if check is not None:
            check(Path(os.fspath(path)))

    def write(
        self,
        animation: Animation,
        path: str | os.PathLike,
        options: ExportOptions | None = None,
        frames: FrameCache | None = None,
    ) -> Path:
        """Write one output atomically; ``frames`` (default: a fresh cache) supplies rendered frames.

        Raises:
            WriterError: the file system refused the write.
        """
        options = options or ExportOptions()
        frames = frames or FrameCache(animation, options.size, options.raster_background)
        path = Path(os.fspath(path))
        write: WriteFunction = self.load().write
        try:
            return write(animation, path, options, frames)
        except OSError as exc:
            raise WriterError(f"cannot write {path}: {exc.strerror or exc}") from None


BUILTIN_WRITERS: tuple[WriterSpec, ...] = (
    WriterSpec("svg", (".svg",), "sketchmotion.writers.animated_svg", "animated SVG (SMIL), source coordinates"),
    WriterSpec("gif", (".gif",), "sketchmotion.writers.gif", "GIF, loops forever", raster=True),
    WriterSpec("mp4", (".mp4",), "sketchmotion.writers.mp4", "MP4 video, H.264 yuv420p", raster=True),
    WriterSpec("filmstrip", (".png",), "sketchmotion.writers.filmstrip", "filmstrip PNG, frames side by side", raster=True),
    WriterSpec("frames", (FOLDER,), "sketchmotion.writers.frames_dir", "folder of per-frame SVG and PNG", raster=True),
    WriterSpec("html", (".html", ".htm"), "sketchmotion.writers.html", "self-contained HTML preview with player and run metrics"),
    WriterSpec("lottie", (".lottie.json", ".lottie"), "sketchmotion.writers.lottie", "Lottie JSON, or zipped dotLottie (.lottie)"),
)

_registry: dict[str, WriterSpec] = {}


def register_writer(spec: WriterSpec) -> None:
    """Add (or replace) a writer for each of ``spec.extensions``."""
    for ext in spec.extensions:
        if ext != FOLDER and not ext.startswith("."):
            raise ValueError(f"writer extensions start with '.', got {ext!r}")
        _registry[ext.lower()] = spec


for _spec in BUILTIN_WRITERS:
    register_writer(_spec)


def supported_extensions() -> list[str]:
    """File extensions with a writer, sorted (the frames folder is not listed: it has none)."""
    return sorted(ext for ext in _registry if ext != FOLDER)


def is_folder_output(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a frames folder: it ends in ``/``, is an existing folder, or has no suffix."""
    text = os.fspath(path)
    if text.endswith(("/", os.sep)):
        return True
    as_path = Path(text)
    return as_path.is_dir() or as_path.suffix == ""


def writer_for(path: str | os.PathLike) -> WriterSpec:
    """The writer chosen by ``path``'s extension (case-insensitive, longest match).

    Raises:
        InputError: no writer handles this extension (the message lists the supported ones).
    """
    if is_folder_output(path):
        return _registry[FOLDER]
    name = Path(os.fspath(path)).name.lower()
    matches = [ext for ext in _registry if ext != FOLDER and name.endswith(ext)]
    if not matches:
        suffix = Path(name).suffix
        raise InputError(
            f"no writer for '{suffix}' ({os.fspath(path)}): use one of {', '.join(supported_extensions())}, "
            "or a folder name ending in '/' for frames"
        )
    return _registry[max(matches, key=len)]


def write_outputs(
    animation: Animation,
    outputs: Sequence[str | os.PathLike],
    *,
    size: int = 512,
    playback: Playback = "loop",
    background: str | None = "white",
    filmstrip_frames: int = 8,
    svg_interpolation: str = "discrete",
    fps: float | None = None,
    interpolate: str = "cubic",
) -> list[Path]:
    """Write ``animation`` to every path in ``outputs``, each in the format its extension names.

    All paths (:func:`check_outputs`) and options are checked before anything is written; every
    frame is rendered at most once however many raster outputs are asked for; each output is
    written to a temporary name and renamed, so an interrupted export leaves no partial file. See
    :class:`~sketchmotion.writers.options.ExportOptions` for the options.

    ``fps`` (not None and not the animation's rate) resamples the animation once, before any
    writer sees it (:meth:`Animation.resampled`): every output, the animated SVG's SMIL values and
    keyTimes and the Lottie keyframes included, then holds the frames of the resampled curve at
    ``fps`` (a path's SMIL or Lottie interpolation is a straight line between two values; only a
    keyframe per output frame plays the curve itself).

    Returns:
        the written paths, in the order given.

    Raises:
        InputError: an unknown extension or a path given twice; ConfigError: a bad option, or
        raster frames over :data:`~sketchmotion.writers.frames.MAX_RASTER_PIXELS`;
        WriterError: an output could not be written.
    """
    options = ExportOptions(
        size=size, playback=playback, background=background, filmstrip_frames=filmstrip_frames, svg_interpolation=svg_interpolation,  # type: ignore[arg-type]
        fps=fps, interpolate=interpolate,  # type: ignore[arg-type]
    )
    plan = check_outputs(outputs)
    if options.fps is not None:
        output_frame_count(animation.num_frames, animation.fps, options.fps)
        animation = animation.resampled(options.fps, options.interpolate)
    check_raster_outputs(animation.sketch, outputs, options.size)
    frames = FrameCache(animation, options.size, options.raster_background)
    return [spec.write(animation, path, options, frames) for path, spec in plan]


def check_raster_outputs(sketch, outputs: Sequence[str | os.PathLike], size: int) -> None:
    """Refuse (:class:`ConfigError`) raster outputs whose frames of ``sketch``, ``size`` px wide,
    would exceed :data:`~sketchmotion.writers.frames.MAX_RASTER_PIXELS`; renders nothing.

    ``animate`` calls it once the sketch is read, before its optimisation: the run's work is not
    lost to an export that cannot be rendered.
    """
    for output in outputs:
        if writer_for(output).raster:
            check_raster_size(sketch, size, f"the frames of {os.fspath(output)}")


def check_outputs(outputs: Sequence[str | os.PathLike]) -> list[tuple[Path, WriterSpec]]:
    """Check output paths without writing anything; call it before long work whose result they receive.

    Returns:
        ``(path, writer)`` for every output, in order.

    Raises:
        ConfigError: no output; InputError: an unknown extension, a path given twice, a path that
        cannot be created (:class:`~sketchmotion.errors.OutputPathError`: a parent is a file, no
        permission) or one its writer refuses (e.g. a folder of other files where frames would go).
    """
    if not outputs:
        raise ConfigError("no output given")
    plan: list[tuple[Path, WriterSpec]] = []
    seen: set[Path] = set()
    for output in outputs:
        spec = writer_for(output)
        path = Path(os.fspath(output))
        if path.resolve() in seen:
            raise InputError(f"output given twice: {path}")
        seen.add(path.resolve())
        check_writable_path(path)
        spec.check(path)
        plan.append((path, spec))
    return plan
