"""``sketchmotion batch``: animate every (sketch, prompt, preset, seed) of a manifest, in this process or on a Ray cluster."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .choices import DEVICE_HELP, DTYPE_HELP, FIT_HELP, PRESET_NAMES, Device, DType, Fit, MotionKind, Optimizer, Passes, Schedule
from .common import EXIT_INPUT, EXIT_INTERNAL, console, err_console, fail, guarded
from .panels import EVALUATION, EXECUTOR, INPUT_OUTPUT, METHOD, PRIOR, REGULARISERS, RUN, PanelledCommand

MANIFEST_HELP = "Sketches and prompts: JSON Lines, or a {sketch: prompt} object."


class Executor(str, Enum):
    local = "local"
    ray = "ray"


ExecutorOption = Annotated[Executor, typer.Option(metavar="NAME", help="local (in this process) or ray (a pool of Ray actors).", rich_help_panel=EXECUTOR)]
WorkersOption = Annotated[Optional[int], typer.Option(metavar="N", help="Ray workers, each loading the prior once (default: one per GPU).", min=1, show_default=False, rich_help_panel=EXECUTOR)]
RayAddressOption = Annotated[Optional[str], typer.Option("--ray-address", metavar="auto|HOST:PORT", help="Join a running Ray cluster (auto: this machine's); default: a new one.", show_default=False, rich_help_panel=EXECUTOR)]
GpusOption = Annotated[Optional[float], typer.Option("--gpus-per-run", metavar="G", help="GPUs each Ray worker reserves (default 1 with GPUs, else 0).", min=0, show_default=False, rich_help_panel=EXECUTOR)]
CpusOption = Annotated[float, typer.Option("--cpus-per-run", metavar="N", help="CPUs each Ray worker reserves (and its torch threads).", min=0.1, rich_help_panel=EXECUTOR)]
DropCheckpointsOption = Annotated[bool, typer.Option("--drop-checkpoints", metavar="", help="Delete each finished run's checkpoint.pt (~200 MB a run).", rich_help_panel=RUN)]
RetriesOption = Annotated[int, typer.Option(metavar="N", help="Ray: resubmissions of a run whose worker died (it resumes).", min=0, rich_help_panel=EXECUTOR)]


class BatchProgress:
    """One bar over all runs plus one line per worker (its run and step), on stderr; shown from the
    first run on (an error before it, such as an unreachable cluster, stays one line)."""

    def __init__(self) -> None:
        columns = [TextColumn("{task.description}"), BarColumn(bar_width=24), MofNCompleteColumn(), TimeElapsedColumn(),
                   TextColumn("{task.fields[note]}")]
        self.bar = Progress(*columns, console=err_console, transient=False)
        self.overall = self.bar.add_task("[bold]runs", total=None, note="")
        self.lines: dict[int, int] = {}
        self.failed = 0
        self.shown = False

    def __enter__(self) -> "BatchProgress":
        return self

    def __exit__(self, *exc) -> None:
        if self.shown:
            for task in self.lines.values():
                self.bar.update(task, visible=False)
            self.bar.stop()

    def on_start(self, runs) -> None:
        self.bar.update(self.overall, total=len(runs), completed=0)
        self.bar.start()
        self.shown = True

    def on_row(self, row) -> None:
        self.failed += row.status == "failed"
        label = escape(f"{row.preset}/{row.name}")
        note = f"{label} [red]failed[/]" if row.status == "failed" else f"{label} {row.status}"
        if self.failed:
            note += f"  [red]{self.failed} failed[/]"
        self.bar.update(self.overall, advance=1, note=note)

    def on_workers(self, states) -> None:
        for state in states:
            if state.slot not in self.lines:
                self.lines[state.slot] = self.bar.add_task("", total=None, note="")
            task = self.lines[state.slot]
            busy = state.run is not None
            self.bar.update(
                task, description=f"  worker {state.slot} [dim]{escape(state.worker)}[/]",
                total=state.total if busy and state.total else None, completed=state.step if busy else 0,
                note=f"{state.doing} {escape(state.run)}" if busy else "idle",
            )

    def log(self, message: str) -> None:
        err_console.print(f"[yellow]{escape(message)}[/]", highlight=False)


def executor_options(executor: Executor, workers, ray_address, gpus_per_run, cpus_per_run: float = 1.0, retries: int = 2):
    """The library's :class:`~sketchmotion.batch.ExecutorOptions`; ``--executor ray`` without Ray is a red line, exit 2."""
    from sketchmotion.batch import ExecutorOptions, require_ray
    from sketchmotion.errors import MissingDependencyError

    if executor is Executor.ray:
        try:
            require_ray()
        except MissingDependencyError as exc:
            raise fail(str(exc), EXIT_INPUT) from None
    elif workers is not None or ray_address is not None or gpus_per_run is not None:
        raise fail("--workers, --ray-address and --gpus-per-run need --executor ray")
    return ExecutorOptions(executor.value, workers, ray_address, gpus_per_run, cpus_per_run, retries)


def split_presets(presets: str) -> list[str]:
    chosen = [name.strip() for name in presets.split(",") if name.strip()]
    if not chosen:
        raise fail("--presets lists no preset")
    return chosen


def print_summary(result, out: Path) -> None:
    """Failed runs (one red line each) and the counts."""
    for row in result.rows:
        if row.status == "failed":
            console.print(f"[red]{escape(row.preset)}/{escape(row.name)} failed: {escape(row.error or '')}[/]", highlight=False)
    counts = {mode: sum(row.mode.value == mode and row.status != "failed" for row in result.rows) for mode in ("animated", "resumed", "skipped")}
    failed = sum(row.status == "failed" for row in result.rows)
    console.print(
        f"{counts['animated']} animated, {counts['resumed']} resumed, {counts['skipped']} finished earlier, {failed} failed; "
        f"wrote {escape(str(result.results_path))}",
        highlight=False,
    )


def batch(
    manifest: Annotated[Path, typer.Argument(metavar="MANIFEST", help=MANIFEST_HELP, dir_okay=False, show_default=False)],
    out: Annotated[Path, typer.Option("--out", metavar="DIR", help="Output: DIR/<preset>/<name>/ run folders, DIR/results.jsonl.", file_okay=False, show_default=False, rich_help_panel=INPUT_OUTPUT)],
    presets: Annotated[str, typer.Option(metavar="NAMES", help=f"Comma-separated presets ({PRESET_NAMES}).", rich_help_panel=METHOD)] = "paper",
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Optimisation steps of every run (preset default: 1000).", min=0, show_default=False, rich_help_panel=RUN)] = None,
    frames: Annotated[Optional[int], typer.Option(metavar="N", help="Number of frames (default 24, or the model folder's own).", min=2, max=128, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    size: Annotated[Optional[int], typer.Option(metavar="PX", help="Frame size the guidance sees (default 256, or the model's own).", min=8, max=2048, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    fps: Annotated[float, typer.Option(metavar="FPS", help="Playback frames per second.", min=0.1, rich_help_panel=INPUT_OUTPUT)] = 8.0,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id, folder or toy (every worker's path).", rich_help_panel=PRIOR)] = "ali-vilab/text-to-video-ms-1.7b",
    revision: Annotated[Optional[str], typer.Option(metavar="REV", help="Hub revision (branch, tag or commit) of --model.", show_default=False, rich_help_panel=PRIOR)] = None,
    offline: Annotated[bool, typer.Option("--offline", metavar="", help="Never contact the Hugging Face hub: --model PATH or the cache.", rich_help_panel=PRIOR)] = False,
    device: Annotated[Device, typer.Option(metavar="NAME", help=DEVICE_HELP, rich_help_panel=PRIOR)] = Device.auto,
    dtype: Annotated[DType, typer.Option(metavar="NAME", help=DTYPE_HELP, rich_help_panel=PRIOR)] = DType.auto,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of every run whose manifest line gives none.", min=0, rich_help_panel=RUN)] = 0,
    motion: Annotated[MotionKind, typer.Option(metavar="NAME", help="Motion network of every run: livesketch or field.", rich_help_panel=METHOD)] = MotionKind.livesketch,
    schedule: Annotated[Schedule, typer.Option(metavar="NAME", help="How LA and ARAP enter: joint (one backward) or paper (refined).", rich_help_panel=REGULARISERS)] = Schedule.joint,
    passes: Annotated[Optional[Passes], typer.Option(metavar="NAME", help="Guidance passes per step: fused (default), two or single.", show_default=False, rich_help_panel=METHOD)] = None,
    optimizer: Annotated[Optimizer, typer.Option(metavar="NAME", help="Optimiser of every run: adam (LiveSketch's) or tensorwise-adam.", rich_help_panel=RUN)] = Optimizer.adam,
    fit: Annotated[Fit, typer.Option(metavar="MODE", help=FIT_HELP, rich_help_panel=INPUT_OUTPUT)] = Fit.content,
    canvas: Annotated[int, typer.Option(metavar="PX", help="Canvas each sketch is fitted into.", min=16, max=4096, rich_help_panel=INPUT_OUTPUT)] = 256,
    checkpoint_every: Annotated[int, typer.Option(metavar="N", help="Write a checkpoint every N steps (a lost run resumes there).", min=1, rich_help_panel=RUN)] = 50,
    lambda_length: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the length term (preset default).", min=0, show_default=False, rich_help_panel=REGULARISERS)] = None,
    lambda_area: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the swept-area term (preset default).", min=0, show_default=False, rich_help_panel=REGULARISERS)] = None,
    lambda_arap: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the ARAP term (preset default).", min=0, show_default=False, rich_help_panel=REGULARISERS)] = None,
    executor: ExecutorOption = Executor.local,
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    gpus_per_run: GpusOption = None,
    cpus_per_run: CpusOption = 1.0,
    retries: RetriesOption = 2,
    evaluate: Annotated[bool, typer.Option("--eval", metavar="", help="Score every finished run (CLIP, X-CLIP, motion metrics).", rich_help_panel=EVALUATION)] = False,
    clip_model: Annotated[Optional[str], typer.Option("--clip-model", metavar="ID|DIR", help="CLIP model of --eval (default: toy with --model toy).", show_default=False, rich_help_panel=EVALUATION)] = None,
    xclip_model: Annotated[Optional[str], typer.Option("--xclip-model", metavar="ID|DIR", help="X-CLIP model of --eval (default: toy with --model toy).", show_default=False, rich_help_panel=EVALUATION)] = None,
    drop_checkpoints: DropCheckpointsOption = False,
) -> None:
    """Animate every (sketch, prompt, preset, seed) of MANIFEST, one run folder each, and list them in DIR/results.jsonl.

    Resumable and fault-tolerant: run the same command again and finished runs are skipped,
    interrupted ones resume from their checkpoints; a failing run is one failed row and the others
    go on. Exit 0 when every run is done, 1 when some failed.
    """
    from sketchmotion.batch import BatchSettings, plan_runs, run_batch
    from sketchmotion.evaluation.records import read_manifest

    if not manifest.is_file():
        raise fail(f"manifest not found: {manifest}")
    options = executor_options(executor, workers, ray_address, gpus_per_run, cpus_per_run, retries)
    overrides = {
        "optim.checkpoint_every": checkpoint_every, "optim.passes": passes.value if passes is not None else None,
        "losses.lambda_length": lambda_length, "losses.lambda_area": lambda_area, "losses.lambda_arap": lambda_arap,
    }
    settings = BatchSettings(
        presets=split_presets(presets), steps=steps, num_frames=frames, render_size=size, model=model, revision=revision,
        device=device.value, dtype=dtype.value, motion_kind=motion.value, regularizer_schedule=schedule.value,
        optimizer=optimizer.value, fit=fit.value, seed=seed, canvas_size=canvas, fps=fps,
        overrides={key: value for key, value in overrides.items() if value is not None}, evaluate=evaluate,
        clip_model=clip_model, xclip_model=xclip_model, local_files_only=True if offline else None,
        keep_checkpoints=not drop_checkpoints,
    )
    plan_runs(read_manifest(manifest, require=("sketch", "prompt")), out, settings)  # bad input fails before any output
    with BatchProgress() as progress:
        result = run_batch(manifest, out, settings, options, on_start=progress.on_start, on_row=progress.on_row,
                           on_workers=progress.on_workers, log=progress.log)
    if evaluate:
        from sketchmotion.evaluation.evaluate import summarise

        from .eval_cmd import TABLE_NOTE, methods_table, print_skipped

        methods = summarise(((row.preset, row.metrics()) for row in result.rows), list(dict.fromkeys(settings.presets)))
        console.print(methods_table(methods, f"{len(result.rows)} runs in {escape(str(out))} ({TABLE_NOTE})"))
        print_skipped([row.evaluation for row in result.rows if row.evaluation is not None])
    print_summary(result, out)
    if not result.ok:
        raise typer.Exit(EXIT_INTERNAL)


def register(app: typer.Typer) -> None:
    app.command("batch", cls=PanelledCommand, help="Animate a manifest of sketches × presets × seeds, in this process or on a Ray cluster (resumable).")(guarded(batch))
