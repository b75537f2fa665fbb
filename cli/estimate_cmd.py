"""``sketchmotion estimate``: what a run costs before it starts (FLOPs, memory, seconds on named GPUs)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from .animate_cmd import _SETTINGS_OF_OPTION, _given, parse_vae_chunk
from .choices import DTYPE_HELP, PRESET_HELP, DType, MotionKind, Passes, Preset
from .common import console, fail, guarded, markup_safe, say
from .panels import INPUT_OUTPUT, METHOD, PRIOR, RUN, SAMPLING, PanelledCommand

_PART_ROWS = (
    ("unet", "UNet"),
    ("vae_encode", "VAE encode"),
    ("vae_backward", "VAE backward"),
    ("render", "rasterizer"),
    ("motion", "motion network"),
    ("regularizers", "regularisers"),
)


def estimate(
    ctx: typer.Context,
    sketch: Annotated[Path, typer.Argument(help="Input SVG sketch (its strokes set the sketch parts' cost).", dir_okay=False, show_default=False)],
    frames: Annotated[Optional[int], typer.Option(metavar="N", help="Number of frames (default 24).", min=2, max=128, show_default=False, rich_help_panel=INPUT_OUTPUT)] = None,
    size: Annotated[int, typer.Option(metavar="PX", help="Frame size the guidance sees.", min=8, max=2048, rich_help_panel=INPUT_OUTPUT)] = 256,
    passes: Annotated[Optional[Passes], typer.Option(metavar="NAME", help="two (LiveSketch), fused or single; default: the preset's.", show_default=False, rich_help_panel=METHOD)] = None,
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Optimisation steps (preset default: 1000; fast: 200).", min=0, show_default=False, rich_help_panel=RUN)] = None,
    model: Annotated[str, typer.Option(metavar="ID|DIR", help="Text-to-video model: hub id (shipped or cached), folder, or toy.", rich_help_panel=PRIOR)] = "ali-vilab/text-to-video-ms-1.7b",
    dtype: Annotated[DType, typer.Option(metavar="NAME", help=DTYPE_HELP, rich_help_panel=PRIOR)] = DType.auto,
    preset: Annotated[Preset, typer.Option(metavar="NAME", help=PRESET_HELP, rich_help_panel=METHOD)] = Preset.paper,
    motion: Annotated[MotionKind, typer.Option(metavar="NAME", help="Motion network: livesketch (the paper's) or field.", rich_help_panel=METHOD)] = MotionKind.livesketch,
    vae_chunk: Annotated[str, typer.Option(metavar="MODE", help="VAE graph: auto, all (one graph) or N frames re-encoded at once.", rich_help_panel=PRIOR)] = "auto",
    method: Annotated[str, typer.Option(metavar="NAME", help="sds, or video: sample one clip, then fit it.", rich_help_panel=METHOD)] = "sds",
    strength: Annotated[float, typer.Option(metavar="X", help="--method video: SDEdit strength.", min=0.01, max=1.0, rich_help_panel=SAMPLING)] = 0.8,
    sample_steps: Annotated[int, typer.Option(metavar="N", help="--method video: denoising steps of the whole schedule.", min=1, max=1000, rich_help_panel=SAMPLING)] = 25,
    utilisation: Annotated[float, typer.Option(metavar="U", help="Share of each GPU's peak assumed sustained, in (0, 1].", rich_help_panel=RUN)] = 0.4,
    json_path: Annotated[Optional[Path], typer.Option("--json", metavar="FILE", help="Also write the estimate as JSON to this file.", dir_okay=False, rich_help_panel=INPUT_OUTPUT)] = None,
) -> None:
    """Count the FLOPs of every part of one step and of the whole run, the memory, and the seconds
    per animation on named GPUs, on the meta device (no weights, no download)."""
    from sketchmotion.estimate import estimate_run, format_flops
    from sketchmotion.io import atomic_write_text
    from sketchmotion.optim import RunConfig
    from sketchmotion.optim.model_defaults import apply_model_defaults, describe_applied

    if not sketch.is_file():
        raise fail(f"sketch not found: {sketch}")
    if not 0 < utilisation <= 1:
        raise fail(f"--utilisation must be in (0, 1], got {utilisation:g}")
    chunk = parse_vae_chunk(vae_chunk)
    if method not in ("sds", "video"):
        raise fail(f"--method must be sds or video, got {method!r}")
    config = RunConfig().with_overrides({
        "sketch": str(sketch), "model": model, "dtype": dtype.value, "preset": preset.value, "motion_kind": motion.value,
        "optim.steps": steps, "optim.num_frames": frames, "optim.render_size": size,
        "optim.passes": passes.value if passes is not None else None, "guidance.vae_chunk": chunk,
        "method": method, "generation.strength": strength, "generation.steps": sample_steps,
    })
    # as `animate` does: a model folder that records its own settings (--model toy) fills what is unset
    given = [key for option, keys in _SETTINGS_OF_OPTION.items() if option in ctx.params and _given(ctx, option) for key in keys]
    config, applied = apply_model_defaults(config, given=given, preset_chosen=_given(ctx, "preset"))
    if applied:
        say(describe_applied(model, applied), "cyan", stderr=True)

    result = estimate_run(config, vae_chunk=chunk, utilisation=utilisation)
    _print_tables(result)
    if result.generation:
        console.print(
            f"--method video: the clip costs {format_flops(result.generation['total'])} once "
            f"({result.generation['unet_calls']} guided UNet calls and one encode), then each fit step "
            f"{format_flops(result.flops_per_step['total'])}: {format_flops(result.flops_per_animation, digits=2)} in all",
            highlight=False,
        )
    if json_path is not None:
        atomic_write_text(json_path, result.to_json() + "\n")
        say(f"wrote {json_path}")


def _millions(count: int) -> str:
    return f"{count / 1e6:,.1f} M" if count >= 1e5 else f"{count:,}"


def _print_tables(result) -> None:
    from sketchmotion.estimate import format_bytes, format_flops, format_seconds

    mode = "one graph" if result.vae_mode == "one_graph" else f"chunks of {result.vae_chunk}"
    parts = Table(
        title=f"{markup_safe(result.model)}: one step, {result.passes} passes, {result.num_frames} frames, VAE {mode} "
              f"({result.frame_size} px frames, {result.latent_size}² latents, {result.dtype})",
        title_justify="left",
    )
    for column in ("part", "per step", "share", "params", f"weights ({result.dtype})"):
        parts.add_column(column, justify="left" if column == "part" else "right")
    total = result.flops_per_step["total"] or 1
    weights, params = result.memory["weights"], result.parameters
    extra = {
        "unet": (_millions(params["unet"]), format_bytes(weights["unet"])),
        "vae_encode": (f"{_millions(params['vae_encoder'])} of {_millions(params['vae'])}", format_bytes(weights["vae"])),
        "motion": (_millions(params["motion"]), f"{format_bytes(result.memory['motion_state'])} state"),
    }
    for key, label in _PART_ROWS:
        flops = result.flops_per_step[key]
        param_text, weight_text = extra.get(key, ("", ""))
        parts.add_row(label, format_flops(flops), f"{100 * flops / total:.1f} %", param_text, weight_text)
    parts.add_row(
        "text encoder", f"{format_flops(result.prompt_encoding)} once", "", _millions(params["text_encoder"]),
        f"{format_bytes(weights['text_encoder'])}, released",
    )
    parts.add_row("[bold]total[/]", f"[bold]{format_flops(result.flops_per_step['total'])}[/]", "100 %", "",
                  f"{format_bytes(weights['resident'])} resident")
    console.print(parts)
    console.print(
        f"per animation: {format_flops(result.flops_per_animation, digits=3)} for {result.steps} steps", highlight=False
    )

    gpus = Table(title=f"seconds per animation at {result.utilisation * 100:g} % of peak (vae-chunk {result.vae_setting})",
                 title_justify="left")
    for column in ("GPU", "memory", "VAE mode", "time", "peak", "fits"):
        gpus.add_column(column, justify="left" if column in ("GPU", "VAE mode") else "right")
    for name, info in result.gpus.items():
        chosen = "one graph" if info["vae_mode"] == "one_graph" else f"chunks of {info['vae_chunk']}"
        gpus.add_row(name, f"{info['memory'] / 2**30:g} GiB", chosen, format_seconds(info["seconds"]), format_bytes(info["peak"]),
                     "yes" if info["fits"] else "[red]no[/]")
    console.print(gpus)

    modes = Table(title="VAE modes", title_justify="left")
    for column in ("mode", "per step", "VAE graph", "peak"):
        modes.add_column(column, justify="left" if column == "mode" else "right")
    rows = [("one_graph", "one graph")]
    if result.memory["chunked"] is not None:
        rows.append(("chunked", f"chunks of {result.memory['chunked']['chunk']}"))
    for key, label in rows:
        memory = result.memory[key]
        modes.add_row(label, format_flops(result.flops_by_mode[key]["total"]), format_bytes(memory["vae_graph"]), format_bytes(memory["peak"]))
    console.print(modes)
    if result.memory["chunked"] is None:
        console.print(f"(the {result.family} VAE encodes the clip as a whole: it has no chunked mode)", highlight=False)
    console.print(
        f"peak = resident weights ({format_bytes(weights['resident'])}) + motion-network state "
        f"({format_bytes(result.memory['motion_state'])}) + the mode's activations",
        highlight=False,
    )
    console.print(result.one_line(), highlight=False)


def register(app: typer.Typer) -> None:
    app.command("estimate", cls=PanelledCommand, help="What a run costs before it starts: FLOPs per part, memory and seconds on named GPUs.")(guarded(estimate))
