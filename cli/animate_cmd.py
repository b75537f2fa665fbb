"""``sketchmotion animate``: optimise the motion of a sketch and write the outputs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from sketchmotion.limits import MAX_FPS

from .choices import (
    DEVICE_HELP, DTYPE_HELP, FIT_HELP, INTERPOLATE_HELP, PRESET_HELP, PRIOR_FAMILY_HELP, Device, DType, Fit, Interpolation,
    MotionKind, Optimizer, Passes, Preset, PriorFamily, Schedule,
)
from .common import check_finite_options, check_output_folder, check_outputs, err_console, fail, guarded, markup_safe, say, warn
from .panels import GUIDANCE, INPUT_OUTPUT, METHOD, OBJECTS, PRIOR, REGULARISERS, RUN, SAMPLING, PanelledCommand


def _terms_text(terms: dict[str, float]) -> str:
    # the scene's SDS, each object's (sds_<id>), then the regularisers
    objects = [k for k in terms if k.startswith("sds_") and not k.startswith("sds_grad") and not k.endswith("_global")]
    keep = [k for k in ("sds", *objects, "target", "length", "area", "arap", "fidelity") if k in terms]
    return "  ".join(f"{k} {terms[k]:.3g}" for k in keep)


_SETTINGS_OF_OPTION = {
    "steps": ("optim.steps",), "frames": ("optim.num_frames",), "size": ("optim.render_size",), "min_width": ("optim.min_width",),
    "seed": ("optim.seed",), "motion": ("motion_kind",), "local_space": ("motion.local_space",), "schedule": ("optim.regularizer_schedule",),
    "passes": ("optim.passes",), "lambda_length": ("losses.lambda_length",), "lambda_area": ("losses.lambda_area",),
    "lambda_arap": ("losses.lambda_arap",), "guidance_scale": ("optim.guidance_scale_local", "guidance.guidance_scale"),
    "guidance_scale_global": ("optim.guidance_scale_global",), "lr_local": ("optim.lr_local",),
    "lr_global": ("optim.lr_global",), "optimizer": ("optim.optimizer",), "t_min": ("guidance.t_min",),
    "t_max": ("guidance.t_max",), "canvas": ("canvas_size",), "fit": ("fit",),
    "checkpoint_every": ("optim.checkpoint_every",),
}
"""The run settings each option sets: what a model folder's own defaults must not override when given."""


def parse_object_prompts(values: list[str]) -> dict[str, str]:
    """``--object ID=PROMPT`` (repeatable) -> ``{id: prompt}`` (a red one-line error for a malformed or repeated one)."""
    prompts: dict[str, str] = {}
    for value in values:
        name, sep, text = value.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise fail(f"--object takes ID=PROMPT (e.g. --object kite=\"moving left\"), got {value!r}")
        if name in prompts:
            raise fail(f"--object {name} is given twice")
        prompts[name] = text
    return prompts


def check_objects_option(value: str) -> None:
    """``--objects``: a mode of :data:`sketchmotion.svg.objects.OBJECT_MODES` or an existing JSON file."""
    from sketchmotion.svg.objects import OBJECT_MODES

    if value not in OBJECT_MODES and not Path(value).is_file():
        raise fail(f"--objects must be one of {', '.join(OBJECT_MODES)} or a JSON file; {value!r} is neither")


def parse_vae_chunk(value: str) -> str | int:
    """``--vae-chunk``: ``auto``, ``all`` or a positive frame count (a red one-line error otherwise)."""
    from sketchmotion.guidance.sds import VAE_CHUNK_MODES

    text = value.strip().lower()
    if text in VAE_CHUNK_MODES:
        return text
    if text.isdigit() and int(text) >= 1:
        return int(text)
    raise fail(f"--vae-chunk must be {', '.join(VAE_CHUNK_MODES)} or a number of frames >= 1, got {value!r}")


def parse_autocast(value: str) -> str:
    """``--autocast``: one of :data:`sketchmotion.guidance.sds.AUTOCASTS`."""
    from sketchmotion.guidance.sds import AUTOCASTS

    text = value.strip().lower()
    if text not in AUTOCASTS:
        raise fail(f"--autocast must be one of {', '.join(AUTOCASTS)}, got {value!r}")
    return text


def _given(ctx: typer.Context, name: str) -> bool:
    source = ctx.get_parameter_source(name)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")


def animate(
    ctx: typer.Context,
    sketch: Annotated[Optional[Path], typer.Argument(help="Input SVG sketch.", dir_okay=False, show_default=False)] = None,
    prompt: Annotated[Optional[str], typer.Argument(help="Text prompt describing the motion (optional with --target).", show_default=False)] = None,
    output: Annotated[Optional[List[str]], typer.Option("--output", "-o", metavar="FILE", help="Output: .gif .mp4 .svg .png .html .lottie.json or DIR/; repeatable.", rich_help_panel=INPUT_OUTPUT)] = None,
    preset: Annotated[Preset, typer.Option(metavar="NAME", help=PRESET_HELP, rich_help_panel=METHOD)] = Preset.paper,
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Optimisation steps (preset: 1000; fast: 200); 0: the still drawing.", min=0, rich_help_panel=RUN)] = None,
    frames: Annotated[Optional[int], typer.Option(metavar="N", help="Number of frames (default 24; with --target, the target's).", min=2, max=128, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    size: Annotated[int, typer.Option(metavar="PX", help="Frame size the guidance sees.", min=8, max=2048, rich_help_panel=INPUT_OUTPUT)] = 256,
    min_width: Annotated[Optional[float], typer.Option(metavar="PX", help="Thinnest stroke the guidance sees, in its px (default 1; 0: own).", min=0, max=64, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    fps: Annotated[Optional[float], typer.Option(metavar="FPS", help="Output frame rate: keyframes resampled in time (default: as run).", min=0.1, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    interpolate: Annotated[Interpolation, typer.Option(metavar="MODE", help=INTERPOLATE_HELP, rich_help_panel=INPUT_OUTPUT)] = Interpolation.cubic,
    loop: Annotated[bool, typer.Option("--loop", metavar="", help="Periodic motion: frame F would be frame 0 again (kept by --resume).", rich_help_panel=METHOD)] = False,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id, folder, or toy (shipped, CPU).", rich_help_panel=PRIOR)] = "ali-vilab/text-to-video-ms-1.7b",
    revision: Annotated[Optional[str], typer.Option(metavar="REV", help="Hub revision (branch, tag or commit) of --model.", rich_help_panel=PRIOR)] = None,
    prior_family: Annotated[Optional[PriorFamily], typer.Option(metavar="NAME", help=PRIOR_FAMILY_HELP, show_default=False, rich_help_panel=PRIOR)] = None,
    offline: Annotated[bool, typer.Option("--offline", metavar="", help="Never contact the Hugging Face hub (like HF_HUB_OFFLINE=1).", rich_help_panel=PRIOR)] = False,
    device: Annotated[Device, typer.Option(metavar="NAME", help=DEVICE_HELP, rich_help_panel=PRIOR)] = Device.auto,
    dtype: Annotated[DType, typer.Option(metavar="NAME", help=DTYPE_HELP, rich_help_panel=PRIOR)] = DType.auto,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of every random draw.", rich_help_panel=RUN)] = 0,
    run_dir: Annotated[Optional[Path], typer.Option(metavar="DIR", help="Run folder (default runs/<sketch name>).", file_okay=False, rich_help_panel=INPUT_OUTPUT)] = None,
    resume: Annotated[Optional[Path], typer.Option(metavar="DIR", help="Continue the run in this folder.", file_okay=False, exists=True, rich_help_panel=RUN)] = None,
    target: Annotated[Optional[Path], typer.Option(metavar="FILE", help="Follow this motion (.npz, .gif, .mp4) instead of a prompt.", dir_okay=False, rich_help_panel=INPUT_OUTPUT)] = None,
    motion: Annotated[MotionKind, typer.Option(metavar="NAME", help="Motion network: livesketch (the paper's) or field (compact).", rich_help_panel=METHOD)] = MotionKind.livesketch,
    local_space: Annotated[Optional[str], typer.Option(metavar="NAME", help="Local path: free (LiveSketch) or nonaffine (no affine part).", show_default=False, rich_help_panel=METHOD)] = None,
    schedule: Annotated[Schedule, typer.Option(metavar="NAME", help="How LA and ARAP enter: joint (one backward) or paper (refined).", rich_help_panel=REGULARISERS)] = Schedule.joint,
    passes: Annotated[Optional[Passes], typer.Option(metavar="NAME", help="Guidance passes per step: fused (default), two or single.", show_default=False, rich_help_panel=METHOD)] = None,
    vae_chunk: Annotated[str, typer.Option(metavar="MODE", help="VAE graph: auto, all (one graph) or N frames re-encoded at once.", rich_help_panel=PRIOR)] = "auto",
    compile: Annotated[bool, typer.Option("--compile/--no-compile", metavar="", help="torch.compile the UNet and VAE encoder (faster GPU steps).", rich_help_panel=PRIOR)] = False,
    autocast: Annotated[str, typer.Option(metavar="MODE", help="UNet mixed precision: auto, bfloat16, float16 or off.", rich_help_panel=PRIOR)] = "auto",
    lambda_length: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the length term (paper 0.1).", min=0, rich_help_panel=REGULARISERS)] = None,
    lambda_area: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the swept-area term (paper 1e-5).", min=0, rich_help_panel=REGULARISERS)] = None,
    lambda_arap: Annotated[Optional[float], typer.Option(metavar="W", help="Weight of the ARAP term (paper 0.1).", min=0, rich_help_panel=REGULARISERS)] = None,
    guidance_scale: Annotated[float, typer.Option(metavar="S", help="Guidance scale of the local pass.", min=0, rich_help_panel=GUIDANCE)] = 30.0,
    guidance_scale_global: Annotated[float, typer.Option(metavar="S", help="Guidance scale of the global pass.", min=0, rich_help_panel=GUIDANCE)] = 40.0,
    lr_local: Annotated[Optional[float], typer.Option(metavar="LR", help="Learning rate of the local path (default 0.005).", min=0, show_default=False, rich_help_panel=RUN)] = None,
    optimizer: Annotated[Optional[Optimizer], typer.Option(metavar="NAME", help="adam (LiveSketch's, the default) or tensorwise-adam.", show_default=False, rich_help_panel=RUN)] = None,
    lr_global: Annotated[Optional[float], typer.Option(metavar="LR", help="Learning rate of the global path (default 1e-4).", min=0, show_default=False, rich_help_panel=RUN)] = None,
    t_min: Annotated[int, typer.Option(metavar="T", help="Lowest timestep SDS samples.", min=0, max=999, rich_help_panel=SAMPLING)] = 50,
    t_max: Annotated[int, typer.Option(metavar="T", help="Timesteps are in [t-min, t-max).", min=1, max=1000, rich_help_panel=SAMPLING)] = 950,
    negative_prompt: Annotated[str, typer.Option(metavar="TEXT", help="Prompt of the unconditional branch.", rich_help_panel=GUIDANCE)] = "",
    canvas: Annotated[int, typer.Option(metavar="PX", help="Canvas the sketch is fitted into.", min=16, max=4096, rich_help_panel=INPUT_OUTPUT)] = 256,
    fit: Annotated[Fit, typer.Option(metavar="MODE", help=FIT_HELP, rich_help_panel=INPUT_OUTPUT)] = Fit.content,
    method: Annotated[str, typer.Option(metavar="NAME", help="sds, or video: sample one clip, then fit it.", rich_help_panel=METHOD)] = "sds",
    fitter: Annotated[str, typer.Option(metavar="NAME", help="Fit of a target clip: joint, or track (large motions of parts).", rich_help_panel=METHOD)] = "joint",
    global_init: Annotated[Optional[str], typer.Option(metavar="NAME", help="Start of a target fit: register (searched; default) or rest.", show_default=False, rich_help_panel=METHOD)] = None,
    strength: Annotated[float, typer.Option(metavar="X", help="--method video: SDEdit strength (1 = from pure noise).", min=0.01, max=1.0, rich_help_panel=SAMPLING)] = 0.8,
    sample_steps: Annotated[int, typer.Option(metavar="N", help="--method video: denoising steps of the whole schedule.", min=1, max=1000, rich_help_panel=SAMPLING)] = 25,
    sampler: Annotated[str, typer.Option(metavar="NAME", help="--method video: ddim or dpm.", rich_help_panel=SAMPLING)] = "ddim",
    anchor_first: Annotated[bool, typer.Option("--anchor-first/--no-anchor-first", metavar="", help="--method video: keep the first frame at the sketch.", rich_help_panel=METHOD)] = True,
    objects: Annotated[Optional[str], typer.Option(metavar="MODE|FILE", help="Objects: none, groups, auto or FILE.json (default: see docs).", show_default=False, rich_help_panel=OBJECTS)] = None,
    object_prompt: Annotated[Optional[List[str]], typer.Option("--object", metavar="ID=PROMPT", help="Guide this object, rendered alone, by its own prompt; repeatable.", show_default=False, rich_help_panel=OBJECTS)] = None,
    max_segment_length: Annotated[Optional[float], typer.Option(metavar="PX", help="Split longer segments (canvas px): more control points.", min=1, rich_help_panel=OBJECTS)] = None,
    checkpoint_every: Annotated[int, typer.Option(metavar="N", help="Write a checkpoint every N steps.", min=1, rich_help_panel=RUN)] = 50,
    export_size: Annotated[int, typer.Option(metavar="PX", help="Width of exported raster outputs.", min=16, max=4096, rich_help_panel=INPUT_OUTPUT)] = 512,
) -> None:
    """Animate SKETCH following PROMPT and write the outputs (and a resumable run folder)."""
    # options and output paths are checked before anything loads: a bad one fails now, not after the run
    check_finite_options(
        fps=fps, lambda_length=lambda_length, lambda_area=lambda_area, lambda_arap=lambda_arap, guidance_scale=guidance_scale,
        guidance_scale_global=guidance_scale_global, lr_local=lr_local, lr_global=lr_global, strength=strength,
        max_segment_length=max_segment_length,
    )
    if fps is not None and fps > MAX_FPS:
        raise fail(f"--fps must be at most {MAX_FPS:g}, got {fps:g}")
    check_outputs(output)
    check_output_folder(run_dir, "--run-dir")
    from sketchmotion.optim import RunConfig
    from sketchmotion.pipeline import animate as run_animate, check_loop, load_run_config

    if resume is not None:
        config = load_run_config(resume).with_overrides({"optim.steps": steps})
        if _given(ctx, "loop") and loop != config.loop:
            raise fail("--loop cannot be added by --resume: the run was not looped, and a looped network cannot continue it")
        run_folder = resume
    else:
        if sketch is None:
            raise fail("missing SKETCH (an SVG file), or --resume RUN_DIR")
        if not sketch.is_file():
            raise fail(f"sketch not found: {sketch}")
        prompts_by_object = parse_object_prompts(object_prompt or [])
        if target is None and not prompt and not prompts_by_object:
            raise fail("missing PROMPT (or --object ID=PROMPT, or --target TARGET for target-video guidance)")
        if target is not None and prompts_by_object:
            raise fail("--object prompts guide by text; they cannot be combined with --target")
        if objects is not None:
            check_objects_option(objects)
        if target is not None and not target.is_file():
            raise fail(f"target not found: {target}")
        if t_min >= t_max:
            raise fail("--t-min must be below --t-max")
        parse_vae_chunk(vae_chunk), parse_autocast(autocast)  # a bad value fails before anything loads
        from sketchmotion.guidance.generate import SAMPLERS

        if method not in ("sds", "video"):
            raise fail(f"--method must be sds or video, got {method!r}")
        if sampler not in SAMPLERS:
            raise fail(f"--sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
        if fitter not in ("joint", "track"):
            raise fail(f"--fitter must be joint or track, got {fitter!r}")
        if global_init is not None and global_init not in ("rest", "register"):
            raise fail(f"--global-init must be rest or register, got {global_init!r}")
        if global_init is not None and target is None and method != "video":
            raise fail("--global-init sets where the fit of a target clip starts: use it with --target or --method video")
        if fitter == "track" and target is None and method != "video":
            raise fail("--fitter track fits a target clip: use it with --target or --method video")
        if method == "video" and (target is not None or not prompt or object_prompt):
            raise fail("--method video samples one clip from PROMPT: give a prompt (and no --target or --object)")
        if frames is None and target is not None:
            from sketchmotion.guidance.target import target_frame_count

            frames = target_frame_count(target)
        # None keeps the default: the preset's, then --target's (see RunConfig.with_overrides)
        config = RunConfig().with_overrides({
            "sketch": str(sketch), "prompt": prompt or "", "negative_prompt": negative_prompt,
            "target": str(target) if target else None, "model": model, "revision": revision, "offline": offline,
            "prior_family": prior_family.value if prior_family is not None else None,
            "device": device.value, "dtype": dtype.value, "canvas_size": canvas, "fit": fit.value,
            "max_segment_length": max_segment_length, "loop": loop, "motion_kind": motion.value, "preset": preset.value,
            "motion.local_space": local_space,
            "objects": objects, "object_prompts": prompts_by_object or None, "method": method,
            "generation.strength": strength, "generation.steps": sample_steps, "generation.sampler": sampler,
            "generation.anchor_first": anchor_first,
            "optim.steps": steps, "optim.num_frames": frames, "optim.render_size": size, "optim.min_width": min_width, "optim.seed": seed,
            "optim.checkpoint_every": checkpoint_every, "optim.regularizer_schedule": schedule.value, "optim.fitter": fitter,
            "optim.global_init": global_init,
            "optim.passes": passes.value if passes is not None else None,
            "optim.optimizer": optimizer.value if optimizer is not None else None,
            "optim.lr_local": lr_local, "optim.lr_global": lr_global,
            "optim.guidance_scale_local": guidance_scale, "optim.guidance_scale_global": guidance_scale_global,
            "guidance.guidance_scale": guidance_scale, "guidance.t_min": t_min, "guidance.t_max": t_max,
            "guidance.vae_chunk": parse_vae_chunk(vae_chunk), "guidance.compile": compile or None,
            "guidance.unet_autocast": parse_autocast(autocast),
            "losses.lambda_length": lambda_length, "losses.lambda_area": lambda_area, "losses.lambda_arap": lambda_arap,
        })
        # a model folder that records its own settings (--model toy) fills what the user left unset
        from sketchmotion.optim.model_defaults import apply_model_defaults, describe_applied

        given = [key for option, keys in _SETTINGS_OF_OPTION.items() if _given(ctx, option) for key in keys]
        if target is None:
            config, applied = apply_model_defaults(config, given=given, preset_chosen=_given(ctx, "preset"))
            if applied:
                say(describe_applied(model, applied), "cyan", stderr=True)
        check_loop(config)  # --loop with too few frames or the track fitter fails now, not after loading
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
        text = _terms_text(terms)  # object ids come from the SVG: escaped, as the column reads markup
        return markup_safe(text if len(text) <= room else text[: max(0, room - 1)] + "…")

    with Progress(*columns, console=err_console, transient=False) as bar:
        # an indeterminate bar while the sketch and the model load; the step bar starts when they are ready
        task = bar.add_task("animate", total=None, terms="", phase="loading")

        def on_ready(steps: int) -> None:
            bar.reset(task, total=steps, phase="animating", terms="")

        def on_step(info) -> None:
            bar.update(task, completed=info.step, terms=terms_text(info.terms))

        try:
            result = run_animate(
                config,
                outputs=list(output or []),
                run_dir=run_folder,
                resume=resume is not None,
                progress=on_step,
                log=warn,
                export_size=export_size,
                on_ready=on_ready,
                export_fps=fps,
                interpolate=interpolate.value,
            )
        except BaseException:
            if bar.tasks[0].total is None:  # refused while loading: the error is the one line left
                bar.update(task, visible=False)
            raise
    say(f"run folder: {result.run_dir}  ({result.result.step} steps)")
    for path in result.outputs:
        say(f"wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("animate", cls=PanelledCommand, help="Animate a sketch from a text prompt (or retarget a motion with --target).")(guarded(animate))
