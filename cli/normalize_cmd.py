"""``sketchmotion normalize``: write what the tool sees, every stroke as ``M … C … [Z]``, no transforms."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from sketchmotion.errors import InputError

from .choices import Fit
from .common import check_finite_options, check_output_file, console, err_console, guarded
from .panels import INPUT_OUTPUT, OBJECTS, PanelledCommand


def register(app: typer.Typer) -> None:
    """Add the ``normalize`` command to the application."""
    app.command("normalize", cls=PanelledCommand, help="Rewrite an SVG sketch as plain cubic Bézier strokes with resolved styles.")(normalize)


@guarded
def normalize(
    source: Annotated[Path, typer.Argument(help="The SVG sketch to normalize.", show_default=False)],
    output: Annotated[Path, typer.Option("--output", "-o", metavar="FILE", help="Where to write the normalized SVG.", show_default=False, rich_help_panel=INPUT_OUTPUT)],
    canvas: Annotated[
        Optional[int],
        typer.Option(
            "--canvas",
            metavar="PX",
            min=8,
            max=16384,
            help="Fit the drawing into a PX x PX canvas (default: keep its viewBox).",
            rich_help_panel=INPUT_OUTPUT,
        ),
    ] = None,
    fit: Annotated[Fit, typer.Option("--fit", metavar="MODE", help="With --canvas: content (tight bounds) or viewbox (the page's frame).", rich_help_panel=INPUT_OUTPUT)] = Fit.content,
    max_segment_length: Annotated[
        Optional[float],
        typer.Option(
            "--max-segment-length",
            metavar="PX",
            min=0.01,
            help="Split longer segments (canvas px): more control points.",
            rich_help_panel=OBJECTS,
        ),
    ] = None,
) -> None:
    """Rewrite an SVG sketch as plain cubic Bézier strokes (``M … C … [Z]``), resolved styles, no transforms.

    By default the result keeps the input's viewBox and coordinates, so it renders like the input
    (fills, text and other things the tool does not draw aside: they are listed as warnings).
    """
    check_finite_options(max_segment_length=max_segment_length)
    check_output_file(output)
    from sketchmotion.io import atomic_write_text
    from sketchmotion.svg.reader import load_sketch
    from sketchmotion.svg.writer import sketch_to_svg

    if output.suffix.lower() != ".svg":
        raise InputError(f"the output must be an .svg file, got {output.name!r}")
    if output.is_dir():
        raise InputError(f"{output} is a folder; give a file name ending in .svg")
    sketch = load_sketch(source, canvas_size=canvas or 256, max_segment_length=max_segment_length, fit=fit.value)
    coordinates = "canvas" if canvas else "source"
    atomic_write_text(output, sketch_to_svg(sketch, coordinates=coordinates))
    for warning in sketch.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False, soft_wrap=True)
    where = f"{sketch.canvas_size} px canvas" if canvas else "source coordinates"
    console.print(
        f"wrote [bold]{escape(str(output))}[/]: {sketch.num_strokes} strokes, {sketch.num_segments} segments, "
        f"{sketch.num_points} control points ({where})",
        highlight=False,
        soft_wrap=True,
    )
