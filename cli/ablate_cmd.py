"""``sketchmotion ablate``: animate every sketch of a manifest with each preset, evaluate all, print the paper-style table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from sketchmotion.names import ABLATION_PRESETS as DEFAULT_PRESETS

from .batch_cmd import (
    MANIFEST_HELP as _MANIFEST_HELP,
    BatchProgress,
    Executor,
    ExecutorOption,
    GpusOption,
    DropCheckpointsOption,
    RayAddressOption,
    WorkersOption,
    executor_options,
    print_summary,
    split_presets,
)
from .choices import DEVICE_HELP, FIT_HELP, PRESET_NAMES, Fit, MotionKind, Optimizer, Schedule
from .common import console, fail, guarded
from .eval_cmd import _OFFLINE_HELP, TABLE_NOTE, Device, methods_table, print_skipped
from .panels import EVALUATION, INPUT_OUTPUT, METHOD, PRIOR, REGULARISERS, RUN, PanelledCommand


def ablate(
    manifest: Annotated[Path, typer.Argument(metavar="MANIFEST", help=_MANIFEST_HELP, dir_okay=False, show_default=False)],
    out: Annotated[Path, typer.Option("--out", metavar="DIR", help="Output: DIR/<preset>/<name>/ run folders, DIR/results.jsonl.", file_okay=False, show_default=False, rich_help_panel=INPUT_OUTPUT)],
    presets: Annotated[str, typer.Option(metavar="NAMES", help=f"Comma-separated presets ({PRESET_NAMES}).", rich_help_panel=METHOD)] = ",".join(DEFAULT_PRESETS),
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Optimisation steps of every run (preset default: 1000).", min=0, show_default=False, rich_help_panel=RUN)] = None,
    frames: Annotated[Optional[int], typer.Option(metavar="N", help="Number of frames (default 24, or the model folder's own).", min=2, max=128, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    size: Annotated[Optional[int], typer.Option(metavar="PX", help="Frame size the guidance sees (default 256, or the model's own).", min=8, max=2048, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id, local folder or toy.", rich_help_panel=PRIOR)] = "ali-vilab/text-to-video-ms-1.7b",
    device: Annotated[Device, typer.Option(metavar="NAME", help=DEVICE_HELP, rich_help_panel=PRIOR)] = Device.auto,
    clip_model: Annotated[Optional[str], typer.Option("--clip-model", metavar="ID|DIR", help="CLIP judge (default: toy with --model toy, else the paper's).", show_default=False, rich_help_panel=EVALUATION)] = None,
    xclip_model: Annotated[Optional[str], typer.Option("--xclip-model", metavar="ID|DIR", help="X-CLIP judge (default: toy with --model toy, else the paper's).", show_default=False, rich_help_panel=EVALUATION)] = None,
    motion: Annotated[MotionKind, typer.Option(metavar="NAME", help="Motion network of every run: livesketch or field.", rich_help_panel=METHOD)] = MotionKind.livesketch,
    schedule: Annotated[Schedule, typer.Option(metavar="NAME", help="How LA and ARAP enter: joint (one backward) or paper (refined).", rich_help_panel=REGULARISERS)] = Schedule.joint,
    optimizer: Annotated[Optimizer, typer.Option(metavar="NAME", help="Optimiser of every run: adam (LiveSketch's) or tensorwise-adam.", rich_help_panel=RUN)] = Optimizer.adam,
    fit: Annotated[Fit, typer.Option(metavar="MODE", help=FIT_HELP, rich_help_panel=INPUT_OUTPUT)] = Fit.content,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of every run.", rich_help_panel=RUN)] = 0,
    offline: Annotated[bool, typer.Option("--offline", metavar="", help=_OFFLINE_HELP, rich_help_panel=PRIOR)] = False,
    executor: ExecutorOption = Executor.local,
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    gpus_per_run: GpusOption = None,
    drop_checkpoints: DropCheckpointsOption = False,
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
        clip_model=clip_model, xclip_model=xclip_model, local_files_only=local_files_only, keep_checkpoints=not drop_checkpoints,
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
    app.command("ablate", cls=PanelledCommand, help="Animate a manifest of sketches with several presets, evaluate and table them (resumable).")(guarded(ablate))
