"""``sketchmotion export``: write a saved animation as animated SVG, GIF, MP4, filmstrip or frames."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from sketchmotion.errors import ConfigError
from sketchmotion.limits import MAX_FPS
from sketchmotion.names import OUTPUT_EXTENSIONS

from .choices import INTERPOLATE_HELP, Interpolation
from .common import check_finite_options, check_outputs, console, fail, guarded, markup_safe

_OUTPUT_HELP = "Repeatable: " + " ".join(ext for ext in OUTPUT_EXTENSIONS if ext != ".htm") + " or DIR/."


def _size_text(path: Path) -> str:
    if path.is_dir():
        files = [entry for entry in path.iterdir() if entry.is_file()]
        return f"{len(files)} files, {_human(sum(entry.stat().st_size for entry in files))}"
    return _human(path.stat().st_size)


def _human(num_bytes: int) -> str:
    if num_bytes < 1024:
        return f"{num_bytes} B"
    if num_bytes < 1024**2:
        return f"{num_bytes / 1024:.1f} KB"
    return f"{num_bytes / 1024**2:.1f} MB"


def _animation_file(path: Path) -> Path:
    """The animation file itself, or the ``animation.npz`` of a run folder."""
    if not path.is_dir():
        return path
    from sketchmotion.runs import RunFolder

    return RunFolder(path).require_animation()


@guarded
def export(
    animation_path: Annotated[Path, typer.Argument(metavar="ANIMATION", help="Animation (.npz) saved by `sketchmotion animate`, or its run folder.")],
    outputs: Annotated[Optional[list[str]], typer.Option("--output", "-o", metavar="PATH", help=_OUTPUT_HELP, show_default=False)] = None,
    size: Annotated[int, typer.Option("--size", metavar="PX", help="Width in px of raster outputs (height follows the drawing's aspect).")] = 512,
    fps: Annotated[Optional[float], typer.Option("--fps", metavar="FPS", help="Output frame rate: keyframes resampled in time (default: as saved).", show_default=False)] = None,
    interpolate: Annotated[Interpolation, typer.Option("--interpolate", metavar="MODE", help=INTERPOLATE_HELP)] = Interpolation.cubic,
    pingpong: Annotated[bool, typer.Option("--pingpong", help="Play forward then backward (2F-2 frames per cycle) instead of looping.")] = False,
    filmstrip_frames: Annotated[int, typer.Option("--filmstrip-frames", metavar="N", help="Frames in a .png filmstrip (evenly spaced, at most all).")] = 8,
    background: Annotated[str, typer.Option("--background", metavar="COLOUR", help="Colour raster frames are drawn on (SVG outputs stay transparent).")] = "white",
    smooth_svg: Annotated[bool, typer.Option("--smooth-svg", help="Animated SVG: browsers morph between frames instead of holding each.")] = False,
) -> None:
    """Write a saved animation to one or more outputs (e.g. -o out.gif -o out.mp4 -o out.svg -o frames/)."""
    if not outputs:
        raise fail(f"no output given: add -o with one of {', '.join(OUTPUT_EXTENSIONS)} or a folder/ for frames")
    # imported here, not at the top: the command's --help must not import torch
    from sketchmotion.animation import Animation
    from sketchmotion.writers import playback_order, write_outputs, writer_for
    from sketchmotion.writers.options import output_frame_count

    check_finite_options(fps=fps)
    check_outputs(outputs)
    if fps is not None and not (0 < fps <= MAX_FPS):
        raise ConfigError(f"--fps must be a number > 0 and at most {MAX_FPS:g}, got {fps:g}")
    keyframes = animation = Animation.load(_animation_file(animation_path))
    if fps is not None:  # resampled once, here: every writer gets the same frames
        output_frame_count(animation.num_frames, animation.fps, fps)
        animation = animation.resampled(fps, interpolate.value)
    playback = "pingpong" if pingpong else "loop"
    written = write_outputs(
        animation,
        outputs,
        size=size,
        playback=playback,
        background=background,
        filmstrip_frames=filmstrip_frames,
        svg_interpolation="linear" if smooth_svg else "discrete",
    )
    cycle = len(playback_order(animation.num_frames, playback))
    source = f" from {keyframes.num_frames} keyframes at {keyframes.fps:g} fps ({interpolate.value})" if animation is not keyframes else ""
    looped = ", periodic motion" if animation.loop else ""
    table = Table(title=f"{animation.num_frames} frames at {animation.fps:g} fps{source}{looped}, {playback} ({cycle / animation.fps:.2f} s per cycle)")
    table.add_column("output", overflow="fold")
    table.add_column("format")
    table.add_column("size", justify="right")
    for path in written:
        table.add_row(markup_safe(path), writer_for(path).description, _size_text(path))
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add the ``export`` command to the application."""
    app.command("export")(export)
