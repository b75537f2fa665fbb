"""``sketchmotion inspect``: what the tool sees in a sketch (strokes, control points, mesh, mapping)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from sketchmotion.errors import InputError
from sketchmotion.names import RUN_PICTURES

from .choices import FIT_HELP, Fit
from .common import check_finite_options, check_output_file, console, err_console, guarded
from .panels import INPUT_OUTPUT, OBJECTS, PanelledCommand

MAX_STROKE_ROWS = 40
MAX_OBJECT_ROWS = 40
OBJECTS_HELP = "Objects: groups (named <g>), none, auto (touching) or FILE.json."
_PICTURE_NAMES = ", ".join(RUN_PICTURES[:-1]) + f" and {RUN_PICTURES[-1]}"


def register(app: typer.Typer) -> None:
    """Add the ``inspect`` command to the application."""
    app.command("inspect", cls=PanelledCommand, help="Show the strokes, objects, control points, Delaunay mesh and canvas mapping of an SVG sketch.")(inspect)


@guarded
def inspect(
    target: Annotated[Path, typer.Argument(help="The SVG sketch, or a run folder written by `animate`, to inspect.", show_default=False)],
    output: Annotated[
        Optional[Path],
        typer.Option("--output", "-o", metavar="FILE", help="Also draw the strokes, control points and mesh (.png or .svg).", rich_help_panel=INPUT_OUTPUT),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", metavar="", help="Print the facts as JSON on stdout instead of tables.", rich_help_panel=INPUT_OUTPUT)] = False,
    canvas: Annotated[
        int, typer.Option("--canvas", metavar="PX", min=8, max=16384, help="Side of the square canvas the sketch is fitted into.", rich_help_panel=INPUT_OUTPUT)
    ] = 256,
    fit: Annotated[Fit, typer.Option("--fit", metavar="MODE", help=FIT_HELP, rich_help_panel=INPUT_OUTPUT)] = Fit.content,
    max_segment_length: Annotated[
        Optional[float],
        typer.Option("--max-segment-length", metavar="PX", min=0.01, help="Split longer segments (canvas px): more control points.", rich_help_panel=OBJECTS),
    ] = None,
    size: Annotated[
        Optional[int],
        typer.Option("--size", metavar="PX", min=16, max=8192, help="Width of the PNG picture (default: twice the canvas, at least 512).", rich_help_panel=INPUT_OUTPUT),
    ] = None,
    pictures: Annotated[
        bool, typer.Option("--pictures", metavar="", help=f"Run folder: rewrite {_PICTURE_NAMES}.", rich_help_panel=INPUT_OUTPUT)
    ] = False,
    objects: Annotated[
        str, typer.Option("--objects", metavar="MODE|FILE", help=OBJECTS_HELP, rich_help_panel=OBJECTS)
    ] = "groups",
) -> None:
    """Show the strokes, objects, control points, Delaunay mesh and canvas mapping of an SVG sketch, or summarise a run folder."""
    check_finite_options(max_segment_length=max_segment_length)
    check_output_file(output)
    if target.is_dir():
        _inspect_run(target, as_json, pictures)
        return
    _inspect_svg(target, output, as_json, canvas, max_segment_length, size, fit.value, objects)


def _number_text(value) -> str:
    """A history value as the table shows it: a number to 4 digits, anything else (null, text) as it is."""
    return f"{value:.4g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def _inspect_run(run_dir: Path, as_json: bool, pictures: bool) -> None:
    from sketchmotion.animation import Animation
    from sketchmotion.evaluation import motion_metrics
    from sketchmotion.pipeline import load_run_config
    from sketchmotion.runs import RunFolder

    folder = RunFolder(run_dir)
    animation = Animation.load(folder.require_animation("; inspect takes an SVG file or a run folder"))
    config = load_run_config(run_dir)
    history = folder.history()
    written: list[str] = []
    if pictures:
        from sketchmotion.runs.report import write_run_pictures

        written = [str(p) for p in write_run_pictures(run_dir)]
    metrics = motion_metrics(animation)
    target_rms = None
    if config.target:
        from sketchmotion.evaluation.recovery import target_error

        target_rms = target_error(animation, config.target)
    last = {k: v for k, v in (history[-1] if history else {}).items() if k != "step"}
    facts = {
        "run_dir": str(run_dir),
        "sketch": config.sketch,
        "prompt": config.prompt,
        "target": config.target,
        "target_rms_px": target_rms,
        "preset": config.preset,
        "motion": config.motion_kind,
        "schedule": config.optim.regularizer_schedule,
        "steps_done": len(history),
        "steps": config.optim.steps,
        "frames": animation.num_frames,
        "fps": animation.fps,
        "final_terms": last,
        "motion_metrics": {k: v for k, v in metrics.items() if k != "per_frame"},
        "pictures": [str(path) for path in folder.pictures()],
        "written": written,
    }
    if as_json:
        from sketchmotion.bounded_io import finite_json

        typer.echo(json.dumps(finite_json(facts), indent=2, allow_nan=False))  # strict JSON: no NaN / Infinity
        return
    table = Table(title=f"run {escape(str(run_dir))}", show_header=False, title_justify="left")
    table.add_column("fact", style="bold")
    table.add_column("value")
    for key in ("sketch", "prompt", "target", "preset", "motion", "schedule"):
        if facts[key]:
            table.add_row(key, escape(str(facts[key])))
    table.add_row("steps", f"{facts['steps_done']} / {facts['steps']}")
    table.add_row("frames", f"{animation.num_frames} at {animation.fps:g} fps")
    if target_rms is not None:
        table.add_row("target RMS", f"{target_rms:.4g} px (control points vs the target animation)")
    if last:
        table.add_row("last step", escape("  ".join(f"{k} {_number_text(v)}" for k, v in last.items())))
    for key, value in facts["motion_metrics"].items():
        table.add_row(key.replace("_", " "), f"{value:.4g}" if isinstance(value, (int, float)) else escape(str(value)))
    for picture in facts["pictures"]:
        table.add_row("picture", escape(picture))
    console.print(table)
    if not facts["pictures"]:
        console.print(f"no pictures yet: run with --pictures to write {_PICTURE_NAMES}")


def _inspect_svg(
    path: Path, output: Path | None, as_json: bool, canvas: int, max_segment_length: float | None, size: int | None,
    fit: str = "content",
    objects: str = "groups",
) -> None:
    from sketchmotion.svg.mesh_picture import PICTURE_FORMATS, write_mesh_picture
    from sketchmotion.svg.objects import assign_objects, sketch_triangles
    from sketchmotion.svg.reader import load_sketch
    from sketchmotion.svg.summary import sketch_summary

    if output is not None and output.suffix.lower() not in PICTURE_FORMATS:
        raise InputError(f"the picture must be .png or .svg, got {output.name!r}")
    sketch = assign_objects(load_sketch(path, canvas_size=canvas, max_segment_length=max_segment_length, fit=fit), objects)
    triangles = sketch_triangles(sketch)
    summary = sketch_summary(sketch, triangles)
    if output is not None:
        write_mesh_picture(sketch, output, size=size, triangles=triangles)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))  # strict JSON: the reader refuses non-finite values
        if output is not None:
            err_console.print(f"wrote {escape(str(output))}", highlight=False, soft_wrap=True)
        return
    _print_tables(summary)
    if output is not None:
        console.print(f"wrote [bold]{escape(str(output))}[/]", highlight=False, soft_wrap=True)


def _print_tables(summary: dict[str, Any]) -> None:
    mapping = summary["mapping"]
    overview = Table(title=f"sketch {escape(str(summary['source']))}", show_header=False, title_justify="left")
    overview.add_column("fact", style="bold")
    overview.add_column("value")
    overview.add_row("strokes", f"{summary['strokes']} ({summary['closed_strokes']} closed)")
    overview.add_row("segments", f"{summary['segments']} cubic")
    overview.add_row("control points", f"{summary['control_points']} ({summary['anchors']} anchors, {summary['handles']} handles)")
    mesh = "Delaunay of the control points" if len(summary["objects"]) == 1 else "Delaunay of each object's control points"
    overview.add_row("objects", str(len(summary["objects"])))
    overview.add_row("triangles", f"{summary['triangles']} ({mesh})")
    overview.add_row("canvas", f"{summary['canvas_size']} x {summary['canvas_size']} px")
    vb = " ".join(f"{v:g}" for v in mapping["view_box"])
    size = f", width {mapping['width']}, height {mapping['height']}" if mapping["width"] or mapping["height"] else ""
    overview.add_row("source", f"viewBox {vb}{escape(size)}")
    overview.add_row(
        "mapping",
        f"canvas = source x {mapping['scale']:.6g} + ({mapping['offset'][0]:.6g}, {mapping['offset'][1]:.6g})",
    )
    overview.add_row("total length", f"{summary['total_length']:.1f} px")
    console.print(overview)

    strokes = Table(title="strokes (lengths and widths in canvas px)", title_justify="left")
    columns = (("#", "right"), ("element", "left"), ("segs", "right"), ("pts", "right"), ("closed", "center"),
               ("length", "right"), ("width", "right"), ("colour", "left"), ("alpha", "right"))
    for name, justify in columns:
        strokes.add_column(name, justify=justify)  # type: ignore[arg-type]
    details = summary["stroke_details"]
    for row in details[:MAX_STROKE_ROWS]:
        element = row["element"] + (f" [{row['subpath']}]" if row["subpath"] else "")
        strokes.add_row(
            str(row["index"]), escape(element), str(row["segments"]), str(row["control_points"]), "yes" if row["closed"] else "",
            f"{row['length']:.1f}", f"{row['width']:.2f}", escape(str(row["color"])), f"{row['opacity']:.2f}",
        )
    if len(details) > MAX_STROKE_ROWS:
        strokes.caption = f"… and {len(details) - MAX_STROKE_ROWS} more strokes (use --json for all)"
    console.print(strokes)

    objects = Table(title="objects (each has its own mesh)", title_justify="left")
    for name, justify in (("object", "left"), ("strokes", "left"), ("triangles", "right"), ("points", "right")):
        objects.add_column(name, justify=justify)  # type: ignore[arg-type]
    for row in summary["objects"][:MAX_OBJECT_ROWS]:
        objects.add_row(escape(row["id"]), _index_ranges(row["strokes"]), str(row["triangles"]), str(row["points"]))
    if len(summary["objects"]) > MAX_OBJECT_ROWS:
        objects.caption = f"… and {len(summary['objects']) - MAX_OBJECT_ROWS} more objects (use --json for all)"
    console.print(objects)
    if summary["warnings"]:
        for warning in summary["warnings"]:
            console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False, soft_wrap=True)
    else:
        console.print("no warnings", style="green")


def _index_ranges(indices: list[int]) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2, 5, 7-8"`` (ascending stroke indices)."""
    runs: list[list[int]] = []
    for index in indices:
        if runs and index == runs[-1][1] + 1:
            runs[-1][1] = index
        else:
            runs.append([index, index])
    return ", ".join(str(first) if first == last else f"{first}-{last}" for first, last in runs)
