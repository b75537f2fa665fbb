"""``sketchmotion animate``: optimise the motion of a sketch and write the outputs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from .choices import Device, DType, FIT_HELP, Fit, MotionKind, Optimizer, Passes, Preset, Schedule
from .common import console, err_console, fail, guarded


def _terms_text(terms: dict[str, float]) -> str:
    keep = [k for k in ("sds", "target", "length", "area", "arap", "fidelity") if k in terms]
    return "  ".join(f"{k} {terms[k]:.3g}" for k in keep)


def animate(
    sketch: Annotated[Optional[Path], typer.Argument(help="Input SVG sketch.", dir_okay=False, show_default=False)] = None,
    prompt: Annotated[Optional[str], typer.Argument(help="Text prompt describing the motion (optional with --target).", show_default=False)] = None,
    output: Annotated[Optional[List[str]], typer.Option("--output", "-o", help="Output file(s): .gif .mp4 .svg .png (filmstrip) .html .lottie.json or a folder/ of frames; repeatable.")] = None,
    preset: Annotated[Preset, typer.Option(help="Named settings: paper (full method), livesketch (no LA/ARAP), no-la, no-arap, fast.")] = Preset.paper,
    steps: Annotated[Optional[int], typer.Option(help="Optimisation steps (preset default: 1000; fast: 200).", min=0)] = None,
    frames: Annotated[Optional[int], typer.Option(help="Number of frames (default 24; with --target, the target's).", min=2, max=128, show_default=False)] = None,
    size: Annotated[int, typer.Option(help="Render size in px of the frames given to the guidance.", min=8, max=2048)] = 256,
    fps: Annotated[float, typer.Option(help="Playback frames per second of the outputs.", min=0.1)] = 8.0,
    model: Annotated[str, typer.Option(help="Text-to-video model: hub id or local folder.")] = "ali-vilab/text-to-video-ms-1.7b",
    revision: Annotated[Optional[str], typer.Option(help="Hub revision (branch, tag or commit) of --model.")] = None,
    offline: Annotated[bool, typer.Option("--offline", help="Never contact the Hugging Face hub: use --model PATH or the local cache only (like HF_HUB_OFFLINE=1).")] = False,
    device: Annotated[Device, typer.Option(help="Where to run: auto picks cuda, then mps, then cpu.")] = Device.auto,
    dtype: Annotated[DType, typer.Option(help="Precision of the prior: auto = float16 on CUDA, float32 elsewhere.")] = DType.auto,
    seed: Annotated[int, typer.Option(help="Seed of the network initialisation and every random draw.")] = 0,
    run_dir: Annotated[Optional[Path], typer.Option(help="Run folder (config, checkpoints, animation); default runs/<sketch name>.", file_okay=False)] = None,
    resume: Annotated[Optional[Path], typer.Option(help="Continue the run in this folder where it stopped.", file_okay=False, exists=True)] = None,
    target: Annotated[Optional[Path], typer.Option(help="Target animation (.npz) or video (.gif/.mp4) to retarget onto the sketch instead of a prompt.", dir_okay=False)] = None,
    motion: Annotated[MotionKind, typer.Option(help="Motion network: livesketch (the paper's) or field (size independent of points and frames).")] = MotionKind.livesketch,
    schedule: Annotated[Schedule, typer.Option(help="How LA and ARAP enter: joint (same backward) or paper (refinement MLP after each update).")] = Schedule.joint,
    passes: Annotated[Optional[Passes], typer.Option(help="two: local and global guidance passes per step (LiveSketch, the default); single: one (default with --target and for --preset fast).", show_default=False)] = None,
    lambda_length: Annotated[Optional[float], typer.Option(help="Weight of the stroke-length term (paper 0.1).", min=0)] = None,
    lambda_area: Annotated[Optional[float], typer.Option(help="Weight of the swept-area term (paper 1e-5).", min=0)] = None,
    lambda_arap: Annotated[Optional[float], typer.Option(help="Weight of the ARAP term (paper 0.1).", min=0)] = None,
    guidance_scale: Annotated[float, typer.Option(help="Classifier-free guidance scale of the local pass.", min=0)] = 30.0,
    guidance_scale_global: Annotated[float, typer.Option(help="Classifier-free guidance scale of the global pass.", min=0)] = 40.0,
    lr_local: Annotated[Optional[float], typer.Option(help="Learning rate of the local path (default 0.005; 0.01 with --target and the livesketch network).", min=0, show_default=False)] = None,
    optimizer: Annotated[Optional[Optimizer], typer.Option(help="adam: LiveSketch's (the default); tensorwise-adam: one second moment per tensor, keeps relative gradient sizes (default with --target and the livesketch network).", show_default=False)] = None,
    lr_global: Annotated[Optional[float], typer.Option(help="Learning rate of the global path (default 1e-4; 0.01 with --target).", min=0, show_default=False)] = None,
    t_min: Annotated[int, typer.Option(help="Lowest diffusion timestep sampled by SDS.", min=0, max=999)] = 50,
    t_max: Annotated[int, typer.Option(help="Timesteps are sampled in [t-min, t-max).", min=1, max=1000)] = 950,
    negative_prompt: Annotated[str, typer.Option(help="Prompt for the unconditional branch of classifier-free guidance.")] = "",
    canvas: Annotated[int, typer.Option(help="Canvas size in px the sketch is fitted into.", min=16, max=4096)] = 256,
    fit: Annotated[Fit, typer.Option(help=FIT_HELP)] = Fit.content,
    max_segment_length: Annotated[Optional[float], typer.Option(help="Subdivide segments longer than this (canvas px) for more control points.", min=1)] = None,
    checkpoint_every: Annotated[int, typer.Option(help="Write a checkpoint every N steps.", min=1)] = 50,
    export_size: Annotated[int, typer.Option(help="Width in px of exported raster outputs.", min=16, max=4096)] = 512,
) -> None:
    """Animate SKETCH following PROMPT and write the outputs (and a resumable run folder)."""
    from sketchmotion.optim import RunConfig, apply_preset, apply_target_defaults
    from sketchmotion.pipeline import animate as run_animate, load_run_config

    if resume is not None:
        config = load_run_config(resume)
        if steps is not None:
            config.optim.steps = steps
        run_folder = resume
    else:
        if sketch is None:
            raise fail("missing SKETCH (an SVG file), or --resume RUN_DIR")
        if not sketch.is_file():
            raise fail(f"sketch not found: {sketch}")
        if target is None and not prompt:
            raise fail("missing PROMPT (or --target TARGET for target-video guidance)")
        if target is not None and not target.is_file():
            raise fail(f"target not found: {target}")
        config = RunConfig(sketch=str(sketch), prompt=prompt or "", negative_prompt=negative_prompt,
                           target=str(target) if target else None, model=model, revision=revision, offline=offline,
                           device=device.value, dtype=dtype.value, canvas_size=canvas, fit=fit.value,
                           max_segment_length=max_segment_length, fps=fps, motion_kind=motion.value)
        apply_preset(config, preset.value)
        if target is not None:
            apply_target_defaults(config)
        if frames is None:
            if target is not None:
                from sketchmotion.guidance.target import target_frame_count

                frames = target_frame_count(target)
            else:
                frames = 24
        o = config.optim
        o.num_frames, o.render_size, o.seed, o.checkpoint_every = frames, size, seed, checkpoint_every
        o.regularizer_schedule = schedule.value
        if passes is not None:
            o.passes = passes.value
        o.guidance_scale_local, o.guidance_scale_global = guidance_scale, guidance_scale_global
        if lr_local is not None:
            o.lr_local = lr_local
        if optimizer is not None:
            o.optimizer = optimizer.value
        if lr_global is not None:
            o.lr_global = lr_global
        if steps is not None:
            o.steps = steps
        g = config.guidance
        g.guidance_scale, g.t_min, g.t_max = guidance_scale, t_min, t_max
        if t_min >= t_max:
            raise fail("--t-min must be below --t-max")
        losses = config.losses
        if lambda_length is not None:
            losses.lambda_length = lambda_length
        if lambda_area is not None:
            losses.lambda_area = lambda_area
        if lambda_arap is not None:
            losses.lambda_arap = lambda_arap
        run_folder = run_dir

    columns = [
        TextColumn("[bold]{task.fields[phase]}"),
        BarColumn(bar_width=20),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[terms]}"),
    ]
    # the counts and times keep their width: the loss terms get what is left of the line, cut with "…"
    room = max(0, err_console.width - (56 + 2 * len(str(config.optim.steps))))

    def terms_text(terms: dict[str, float]) -> str:
        text = _terms_text(terms)
        return text if len(text) <= room else text[: max(0, room - 1)] + "…"

    with Progress(*columns, console=err_console, transient=False) as bar:
        # an indeterminate bar while the sketch and the model load; the step bar starts when they are ready
        task = bar.add_task("animate", total=None, terms="", phase="loading")

        def on_ready(steps: int) -> None:
            bar.reset(task, total=steps, phase="animating", terms="")

        def on_step(info) -> None:
            bar.update(task, completed=info.step, terms=terms_text(info.terms))

        result = run_animate(
            config,
            outputs=list(output or []),
            run_dir=run_folder,
            resume=resume is not None,
            progress=on_step,
            log=lambda message: err_console.print(f"[yellow]{message}[/]", highlight=False),
            export_size=export_size,
            on_ready=on_ready,
        )
    console.print(f"run folder: [bold]{result.run_dir}[/]  ({result.result.step} steps)")
    for path in result.outputs:
        console.print(f"wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("animate", help="Animate a sketch from a text prompt (or retarget a motion with --target).")(guarded(animate))
