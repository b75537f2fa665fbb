"""``sketchmotion ablate``: animate every sketch of a manifest with each preset, evaluate all, print the paper-style table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from sketchmotion.ablation import DEFAULT_PRESETS

from .batch_cmd import (
    MANIFEST_HELP as _MANIFEST_HELP,
    BatchProgress,
    Executor,
    ExecutorOption,
    GpusOption,
    RayAddressOption,
    WorkersOption,
    executor_options,
    print_summary,
    split_presets,
)
from .choices import FIT_HELP, PRESET_NAMES, Fit, MotionKind, Optimizer, Schedule
from .common import console, fail, guarded
from .eval_cmd import _CLIP_HELP, _OFFLINE_HELP, _XCLIP_HELP, JUDGES_DEFAULT, TABLE_NOTE, Device, methods_table, print_skipped


def ablate(
    manifest: Annotated[Path, typer.Argument(metavar="MANIFEST", help=_MANIFEST_HELP, dir_okay=False, show_default=False)],
    out: Annotated[Path, typer.Option("--out", metavar="DIR", help="Output folder: DIR/<preset>/<sketch name>/ run folders and DIR/results.jsonl.", file_okay=False, show_default=False)],
    presets: Annotated[str, typer.Option(help=f"Comma-separated presets, one table row each ({PRESET_NAMES}).")] = ",".join(DEFAULT_PRESETS),
    steps: Annotated[Optional[int], typer.Option(help="Optimisation steps of every run (preset default: 1000).", min=0, show_default=False)] = None,
    frames: Annotated[Optional[int], typer.Option(help="Number of frames (default 24, or the model folder's own: 8 for --model toy).", min=2, max=128, show_default=False)] = None,
    size: Annotated[Optional[int], typer.Option(help="Render size in px of the frames given to the guidance (default 256, or the model folder's own: 64 for --model toy).", min=8, max=2048, show_default=False)] = None,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id or local folder.")] = "ali-vilab/text-to-video-ms-1.7b",
    device: Annotated[Device, typer.Option(help="Where to run: auto picks cuda, then mps, then cpu.")] = Device.auto,
    clip_model: Annotated[Optional[str], typer.Option("--clip-model", metavar="ID|DIR", help=_CLIP_HELP + " " + JUDGES_DEFAULT, show_default=False)] = None,
    xclip_model: Annotated[Optional[str], typer.Option("--xclip-model", metavar="ID|DIR", help=_XCLIP_HELP + " " + JUDGES_DEFAULT, show_default=False)] = None,
    motion: Annotated[MotionKind, typer.Option(help="Motion network of every run: livesketch or field.")] = MotionKind.livesketch,
    schedule: Annotated[Schedule, typer.Option(help="How LA and ARAP enter: joint (same backward) or paper (refinement MLP).")] = Schedule.joint,
    optimizer: Annotated[Optimizer, typer.Option(help="Optimiser of every run: adam (LiveSketch's) or tensorwise-adam (one second moment per tensor).")] = Optimizer.adam,
    fit: Annotated[Fit, typer.Option(help=FIT_HELP)] = Fit.content,
    seed: Annotated[int, typer.Option(help="Seed of every run.")] = 0,
    offline: Annotated[bool, typer.Option("--offline", help=_OFFLINE_HELP)] = False,
    executor: ExecutorOption = Executor.local,
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    gpus_per_run: GpusOption = None,
) -> None:
    """Animate every sketch of MANIFEST with each preset, score every run and print mean ± std per preset.

    `sketchmotion batch --eval` plus the table: resumable (run the same command again and finished
    runs are skipped, interrupted ones resumed), in this process or on Ray (--executor ray).
    DIR/results.jsonl is an eval manifest (sketchmotion eval --manifest DIR/results.jsonl).
    """
    from sketchmotion.ablation import AblationSettings, plan_runs, run_ablation
    from sketchmotion.evaluation.evaluate import EvalModels
    from sketchmotion.evaluation.records import read_manifest

    if not manifest.is_file():
        raise fail(f"manifest not found: {manifest}")
    options = executor_options(executor, workers, ray_address, gpus_per_run)
    local_files_only = True if offline else None
    settings = AblationSettings(
        presets=split_presets(presets), steps=steps, num_frames=frames, render_size=size, model=model, device=device.value,
        motion_kind=motion.value, regularizer_schedule=schedule.value, optimizer=optimizer.value, fit=fit.value, seed=seed,
        clip_model=clip_model, xclip_model=xclip_model, local_files_only=local_files_only,
    )
    plan_runs(read_manifest(manifest, require=("sketch", "prompt")), out, settings)  # bad input fails before any output
    models = EvalModels(settings.clip_model, settings.xclip_model, device.value, local_files_only)
    with BatchProgress() as progress:
        result = run_ablation(manifest, out, settings, options, models=models, on_start=progress.on_start,
                              on_row=progress.on_row, on_workers=progress.on_workers, log=progress.log)
    console.print(methods_table(result.methods, f"{len(result.rows)} runs in {escape(str(out))} ({TABLE_NOTE} per preset)"))
    print_skipped([row.evaluation for row in result.rows if row.evaluation is not None])
    print_summary(result, out)


def register(app: typer.Typer) -> None:
    app.command("ablate", help="Animate a manifest of sketches with several presets, evaluate and table them (resumable).")(guarded(ablate))
