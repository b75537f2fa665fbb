"""``sketchmotion eval``: the paper's scores (CLIP, X-CLIP) and the motion metrics of one result or a manifest."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Mapping, Optional, Sequence

import typer
from rich.markup import escape
from rich.table import Table

from .choices import DEVICE_HELP, Device
from .common import check_output_file, console, err_console, fail, guarded
from .panels import EVALUATION, INPUT_OUTPUT, PanelledCommand

if TYPE_CHECKING:
    from sketchmotion.evaluation.records import Evaluation


_CLIP_HELP = "CLIP model of consistency: hub id, local folder, or toy."
_XCLIP_HELP = "X-CLIP model of alignment: hub id, local folder, or toy."
_OFFLINE_HELP = "Never download weights; metrics whose model is not cached are skipped."


def format_value(metric: str, value: Any) -> str:
    """A table cell: model scores with 4 decimals (the paper's), motion metrics with 4 significant digits."""
    if value is None:
        return "—"
    from sketchmotion.evaluation.evaluate import ALIGNMENT, CONSISTENCY

    return f"{value:.4f}" if metric in (CONSISTENCY, ALIGNMENT) else f"{value:.4g}"


def format_mean_ci(metric: str, cell: Mapping[str, Any]) -> str:
    """``mean ± h`` of an :func:`~sketchmotion.evaluation.evaluate.aggregate` cell, ``h`` half the width
    of its 95 % bootstrap interval (with the mean's decimals), ``—`` when nothing was measured."""
    if cell.get("mean") is None:
        return "—"
    mean = format_value(metric, cell["mean"])
    half = (cell["ci_high"] - cell["ci_low"]) / 2 if cell.get("ci_low") is not None else 0.0
    if "e" in mean:
        return f"{mean} ± {half:.2g}"
    decimals = len(mean.split(".")[1]) if "." in mean else 0
    return f"{mean} ± {half:.{decimals}f}"


TABLE_NOTE = "mean ± half the 95 % bootstrap interval over runs"
"""What a methods table's cells are (its titles say it)."""


def result_table(evaluation: "Evaluation") -> Table:
    """The Rich table of one evaluation: metric, value, and the model or the reason it was skipped."""
    from sketchmotion.evaluation.evaluate import ALIGNMENT, CONSISTENCY, METRIC_LABELS, MOTION, TABLE_METRICS

    table = Table(title=f"Evaluation of {escape(str(evaluation.result))}", title_justify="left")
    table.add_column("Metric")
    table.add_column("Value", justify="right")
    table.add_column("Notes", overflow="fold")
    values = evaluation.metrics()
    skipped = evaluation.skipped
    notes = {
        CONSISTENCY: f"CLIP {evaluation.model_name('clip')}, {evaluation.frames.count} frames vs the input sketch",
        ALIGNMENT: f"X-CLIP {evaluation.model_name('xclip')}, frames {evaluation.frames.xclip_indices}",
    }
    explained: set[str] = set()
    for metric in TABLE_METRICS:
        key = metric if metric in (CONSISTENCY, ALIGNMENT) else MOTION
        if key in skipped:  # the reason once per skipped group (the motion metrics share one)
            value = "[yellow]skipped[/]"
            note = "" if key in explained else f"[yellow]{escape(skipped[key])}[/]"
            explained.add(key)
        else:
            value, note = format_value(metric, values[metric]), escape(notes.get(metric, ""))
        table.add_row(METRIC_LABELS[metric], value, note)
    return table


def methods_table(methods: Mapping[str, Mapping[str, Any]], title: str) -> Table:
    """The paper-style table: one row per method, every metric's mean ± half its 95 % interval (n = runs)."""
    from sketchmotion.evaluation.evaluate import METRIC_LABELS, TABLE_METRICS

    table = Table(title=title, title_justify="left")
    table.add_column("Method", no_wrap=True)
    table.add_column("n", justify="right")
    for metric in TABLE_METRICS:
        table.add_column(METRIC_LABELS[metric], justify="right")
    for method, summary in methods.items():
        table.add_row(escape(method), str(summary["count"]), *(format_mean_ci(metric, summary[metric]) for metric in TABLE_METRICS))
    return table


def print_skipped(rows: Sequence["Evaluation"]) -> None:
    """One yellow footnote per metric that some run skipped, with the reason."""
    from sketchmotion.evaluation.evaluate import skipped_reasons

    for metric, reason in skipped_reasons(rows).items():
        console.print(f"[yellow]skipped {metric}: {escape(reason)}[/]", highlight=False, soft_wrap=True)


def write_json(path: Path, data: Any) -> None:
    from sketchmotion.evaluation.records import to_json
    from sketchmotion.io import atomic_write_text

    if path.is_dir():
        raise fail(f"--json {path} is a folder; give a file name")
    atomic_write_text(path, to_json(data))
    console.print(f"wrote {escape(str(path))}", highlight=False)


def eval_command(
    result: Annotated[Optional[Path], typer.Argument(metavar="RESULT", help="Run folder, animation .npz, or GIF/MP4 (with --sketch and --prompt).", show_default=False)] = None,
    sketch: Annotated[Optional[Path], typer.Option("--sketch", metavar="IN.svg", help="Input sketch (default: the result's own).", dir_okay=False, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    prompt: Annotated[Optional[str], typer.Option("--prompt", metavar="TEXT", help="Text prompt (default: the result's own).", show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", metavar="OUT.json", help="Write every number, model id and library version to this file.", show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    clip_model: Annotated[str, typer.Option("--clip-model", metavar="ID|DIR", help=_CLIP_HELP, rich_help_panel=EVALUATION)] = "openai/clip-vit-base-patch32",
    xclip_model: Annotated[str, typer.Option("--xclip-model", metavar="ID|DIR", help=_XCLIP_HELP, rich_help_panel=EVALUATION)] = "microsoft/xclip-base-patch32",
    device: Annotated[Device, typer.Option(metavar="NAME", help=DEVICE_HELP, rich_help_panel=EVALUATION)] = Device.auto,
    manifest: Annotated[Optional[Path], typer.Option("--manifest", metavar="RUNS.jsonl", help="Evaluate every line; print mean ± std per method.", dir_okay=False, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    offline: Annotated[bool, typer.Option("--offline", metavar="", help=_OFFLINE_HELP, rich_help_panel=EVALUATION)] = False,
) -> None:
    """Score a result: sketch-to-video consistency (CLIP), text-to-video alignment (X-CLIP) and motion metrics.

    Both model scores are cosine similarities in [-1, 1] (the paper's scale). Frames are rendered
    at 224 px over white for every method. Without weights the motion metrics are still printed
    and the skipped scores say why.
    """
    from sketchmotion.evaluation.evaluate import EvalModels, load_result, score, score_manifest

    if manifest is not None and result is not None:
        raise fail("give RESULT or --manifest, not both")
    if manifest is None and result is None:
        raise fail("missing RESULT (a run folder, animation .npz, GIF or MP4), or --manifest RUNS.jsonl")
    if manifest is not None and (sketch is not None or prompt is not None):
        raise fail("--sketch and --prompt apply to one RESULT; with --manifest put them on each line")
    if sketch is not None and not sketch.is_file():
        raise fail(f"sketch not found: {sketch}")
    check_output_file(json_path, "--json")
    models = EvalModels(clip_model, xclip_model, device.value, True if offline else None)

    if manifest is not None:
        with err_console.status("evaluating…") as status:
            def on_result(index: int, total: int, entry) -> None:
                status.update(f"evaluating {index + 1}/{total}: {escape(str(entry.result))}")

            scored = score_manifest(manifest, models, progress=on_result)
        console.print(methods_table(scored.methods, f"{len(scored.runs)} results of {escape(str(manifest))} ({TABLE_NOTE})"))
        print_skipped(scored.runs)
        data: Any = scored
    else:
        with err_console.status("evaluating…"):
            data = evaluation = score(load_result(result, sketch, prompt), models)  # type: ignore[arg-type]
        if evaluation.prompt:
            console.print(f"prompt: {escape(evaluation.prompt)}", highlight=False)
        console.print(result_table(evaluation))
    if json_path is not None:
        write_json(json_path, data)  # the same keys as evaluate() / evaluate_manifest() return


def register(app: typer.Typer) -> None:
    app.command("eval", cls=PanelledCommand, help="Score results: CLIP sketch-to-video consistency, X-CLIP text-to-video alignment, motion metrics.")(
        guarded(eval_command)
    )
