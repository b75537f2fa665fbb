"""``sketchmotion ablate``: animate every sketch of a manifest with each preset, evaluate all, print the paper-style table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from sketchmotion.ablation import DEFAULT_PRESETS
from sketchmotion.runs import RunStatus

from .choices import FIT_HELP, PRESET_NAMES, Fit, MotionKind, Optimizer, Schedule
from .common import console, err_console, fail, guarded
from .eval_cmd import _CLIP_HELP, _OFFLINE_HELP, _XCLIP_HELP, Device, methods_table, print_skipped


_DOING = {RunStatus.ANIMATED: "animating", RunStatus.RESUMED: "resuming", RunStatus.SKIPPED: "finished earlier"}
"""What the bar says while a run of each status goes on."""

_MANIFEST_HELP = (
    'Sketches and prompts: JSON Lines {"sketch": "in.svg", "prompt": "…", "name": optional run name} '
    "(e.g. examples/eval-manifest.jsonl), or a .json object {sketch path: prompt} like examples/prompts.json. "
    "Paths are relative to the manifest."
)


def ablate(
    manifest: Annotated[Path, typer.Argument(metavar="MANIFEST", help=_MANIFEST_HELP, dir_okay=False, show_default=False)],
    out: Annotated[Path, typer.Option("--out", metavar="DIR", help="Output folder: DIR/<preset>/<sketch name>/ run folders and DIR/results.jsonl.", file_okay=False, show_default=False)],
    presets: Annotated[str, typer.Option(help=f"Comma-separated presets, one table row each ({PRESET_NAMES}).")] = ",".join(DEFAULT_PRESETS),
    steps: Annotated[Optional[int], typer.Option(help="Optimisation steps of every run (preset default: 1000).", min=0, show_default=False)] = None,
    frames: Annotated[Optional[int], typer.Option(help="Number of frames (default 24, or the model folder's own: 8 for --model toy).", min=2, max=128, show_default=False)] = None,
    size: Annotated[Optional[int], typer.Option(help="Render size in px of the frames given to the guidance (default 256, or the model folder's own: 64 for --model toy).", min=8, max=2048, show_default=False)] = None,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id or local folder.")] = "ali-vilab/text-to-video-ms-1.7b",
    device: Annotated[Device, typer.Option(help="Where to run: auto picks cuda, then mps, then cpu.")] = Device.auto,
    clip_model: Annotated[str, typer.Option("--clip-model", metavar="ID|DIR", help=_CLIP_HELP)] = "openai/clip-vit-base-patch32",
    xclip_model: Annotated[str, typer.Option("--xclip-model", metavar="ID|DIR", help=_XCLIP_HELP)] = "microsoft/xclip-base-patch32",
    motion: Annotated[MotionKind, typer.Option(help="Motion network of every run: livesketch or field.")] = MotionKind.livesketch,
    schedule: Annotated[Schedule, typer.Option(help="How LA and ARAP enter: joint (same backward) or paper (refinement MLP).")] = Schedule.joint,
    optimizer: Annotated[Optimizer, typer.Option(help="Optimiser of every run: adam (LiveSketch's) or tensorwise-adam (one second moment per tensor).")] = Optimizer.adam,
    fit: Annotated[Fit, typer.Option(help=FIT_HELP)] = Fit.content,
    seed: Annotated[int, typer.Option(help="Seed of every run.")] = 0,
    offline: Annotated[bool, typer.Option("--offline", help=_OFFLINE_HELP)] = False,
) -> None:
    """Animate every sketch of MANIFEST with each preset, score every run and print mean ± std per preset.

    Resumable: run the same command again and finished runs are skipped, interrupted ones resumed.
    DIR/results.jsonl is an eval manifest (sketchmotion eval --manifest DIR/results.jsonl).
    """
    from sketchmotion.ablation import AblationSettings, plan_runs, run_ablation
    from sketchmotion.evaluation.evaluate import EvalModels
    from sketchmotion.evaluation.records import read_manifest

    if not manifest.is_file():
        raise fail(f"manifest not found: {manifest}")
    chosen = [name.strip() for name in presets.split(",") if name.strip()]
    if not chosen:
        raise fail("--presets lists no preset")
    local_files_only = True if offline else None
    settings = AblationSettings(
        presets=chosen, steps=steps, num_frames=frames, render_size=size, model=model, device=device.value,
        motion_kind=motion.value, regularizer_schedule=schedule.value, optimizer=optimizer.value, fit=fit.value, seed=seed,
        clip_model=clip_model, xclip_model=xclip_model, local_files_only=local_files_only,
    )
    plan_runs(read_manifest(manifest, require=("sketch", "prompt")), out, settings)  # bad input fails before any output
    models = EvalModels(clip_model, xclip_model, device.value, local_files_only)
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("{task.fields[note]}")]
    with Progress(*columns, console=err_console, transient=False) as bar:
        overall = bar.add_task("[bold]runs", total=None, note="")
        current = bar.add_task("", total=None, note="", visible=False)

        def on_run(run) -> None:
            label = f"{run.preset}/{run.name}"
            if not run.finished:
                bar.update(overall, total=run.total, completed=run.index, note=escape(label))
                skipped = run.status is RunStatus.SKIPPED
                bar.reset(current, total=run.steps, completed=run.steps if skipped else 0,
                          description=f"{_DOING[run.status]} {escape(label)}", note="", visible=True)
            else:
                bar.update(overall, completed=run.index + 1, note=escape(label) + (" [red]failed[/]" if run.error else ""))

        def on_step(info) -> None:
            bar.update(current, completed=info.step, total=info.total)

        result = run_ablation(
            manifest, out, settings, models=models, on_run=on_run, on_step=on_step,
            log=lambda message: err_console.print(f"[yellow]{escape(message)}[/]", highlight=False),
        )
        bar.update(current, visible=False)
    counts = {status: sum(row.status is status for row in result.rows) for status in RunStatus}
    console.print(methods_table(result.methods, f"{len(result.rows)} runs in {escape(str(out))} (mean ± std per preset)"))
    print_skipped([row.evaluation for row in result.rows if row.evaluation is not None])
    for row in result.rows:
        if row.error:
            console.print(f"[red]{escape(row.preset)}/{escape(row.name)} failed: {escape(row.error)}[/]", highlight=False)
    console.print(
        f"{counts[RunStatus.ANIMATED]} animated, {counts[RunStatus.RESUMED]} resumed, "
        f"{counts[RunStatus.SKIPPED]} finished earlier; wrote {escape(str(result.results_path))}",
        highlight=False,
    )


def register(app: typer.Typer) -> None:
    app.command("ablate", help="Animate a manifest of sketches with several presets, evaluate and table them (resumable).")(guarded(ablate))
