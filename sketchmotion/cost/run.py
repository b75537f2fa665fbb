"""What a run costs before it starts: :func:`estimate_run`, FLOPs per part of one step, memory, seconds on named GPUs.

:func:`estimate_run` counts ONE optimisation step of a :class:`~sketchmotion.optim.RunConfig` part
by part: the prior's parts on the meta device and the sketch's on the run's real sketch
(:mod:`.counting`), summed for the run's ``optim.passes`` (:mod:`.step`). Both VAE modes are
estimated (FLOPs and peak memory), with the mode ``vae_chunk="auto"`` picks on each named GPU. The
model's configs come from the package for the default model, from the folder for ``--model PATH``
or ``toy``, and from the Hugging Face cache for another hub id (:mod:`.model_configs`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import torch

from ..errors import ConfigError, InputError
from .counting import count_prior, count_sketch
from .flops import CPU_MEASURED_FLOPS_PER_SECOND, DEFAULT_UTILISATION, GPUS, seconds
from .memory import available_memory, choose_vae_chunk, encoder_memory
from .model_configs import model_configs
from .report import RunEstimate
from .step import PASS_KINDS, SKETCH_PARTS, step_flops

if TYPE_CHECKING:
    from ..optim.config import RunConfig

__all__ = ["CHUNKED_FRAMES", "estimate_run"]

CHUNKED_FRAMES = 4
"""Frames per re-encoded chunk shown for the chunked VAE mode when the run does not fix one."""

_WEIGHT_PARTS = ("unet", "vae", "text_encoder")
_STATE_BYTES_PER_PARAMETER = 16
"""float32 motion-network state per parameter: the value, its gradient and Adam's two moments."""


def _run_dtype(config_dtype: str, dtype: str | torch.dtype | None) -> torch.dtype:
    """The weights' dtype estimated: ``auto`` is what a CUDA run uses (float16)."""
    from ..device import resolve_dtype

    chosen = dtype if dtype is not None else config_dtype
    if chosen is None or (isinstance(chosen, str) and chosen.strip().lower() == "auto"):
        return torch.float16
    return resolve_dtype(chosen, "cuda")


def _unet_dtype(weights: torch.dtype, autocast: str | None) -> torch.dtype:
    """The UNet's compute dtype on CUDA for :attr:`GuidanceConfig.unet_autocast` (as
    :func:`~sketchmotion.guidance.speed.unet_autocast_dtype` decides it on a bfloat16-capable GPU):
    ``bfloat16`` / ``float16`` autocast to that dtype, ``auto`` to bfloat16 for float32 weights."""
    if autocast == "bfloat16":
        return torch.bfloat16
    if autocast == "float16":
        return torch.float16
    if autocast == "auto" and weights == torch.float32:
        return torch.bfloat16
    return weights


def _vae_setting(config: RunConfig, vae_chunk: int | str | None) -> int | str:
    setting = vae_chunk if vae_chunk is not None else getattr(config.guidance, "vae_chunk", CHUNKED_FRAMES)
    if isinstance(setting, str) and setting.strip().lower() in ("auto", "all"):
        return setting.strip().lower()
    try:
        number = int(setting)
    except (TypeError, ValueError):
        raise ConfigError(f"vae_chunk must be 'auto', 'all' or a number of frames >= 1, got {setting!r}") from None
    if isinstance(setting, bool) or number < 1 or (isinstance(setting, float) and setting != number):
        raise ConfigError(f"vae_chunk must be 'auto', 'all' or a number of frames >= 1, got {setting!r}")
    return number


def estimate_run(
    config: RunConfig,
    *,
    vae_chunk: int | str | None = None,
    sketch=None,
    dtype: str | torch.dtype | None = None,
    utilisation: float = DEFAULT_UTILISATION,
    device: torch.device | str | None = None,
    free_memory: int | None = None,
) -> RunEstimate:
    """Count what one step and the whole run of ``config`` cost (see the module docstring).

    Args:
        config: the run (its sketch, model, frames, size, passes, regularisers, steps).
        vae_chunk: ``"auto"``, ``"all"`` (one graph) or frames per re-encoded chunk; None: the
            run's ``guidance.vae_chunk``.
        sketch: the loaded :class:`~sketchmotion.svg.sketch.Sketch` (None: read ``config.sketch``).
        dtype: the weights' dtype; None: ``config.dtype``, whose ``auto`` is estimated as float16
            (what a CUDA run uses).
        utilisation: share of each GPU's peak assumed sustained, in (0, 1].
        device: where ``vae_chunk="auto"`` plans the run's own mode (None: ``config.device``;
            an unavailable one plans one graph).
        free_memory: bytes the run's device has for activations once the weights are loaded;
            None: :func:`~sketchmotion.cost.available_memory` now, minus the resident weights and
            the motion network's state.

    Raises:
        ConfigError: unknown configs offline, bad settings; SVGError: an unreadable sketch.
    """
    if config.target:
        raise ConfigError("the estimate covers the text-to-video prior; a --target run has no prior to count")
    optim = config.optim
    optim.validate()  # as a run checks them
    if optim.passes not in PASS_KINDS:
        raise ConfigError(f"the estimate does not know the cost of passes={optim.passes!r} (it knows {', '.join(PASS_KINDS)})")
    if not 0 < utilisation <= 1:
        raise ConfigError(f"utilisation must be in (0, 1], got {utilisation}")
    setting = _vae_setting(config, vae_chunk)
    weights_dtype = _run_dtype(config.dtype, dtype)
    unet_dtype = _unet_dtype(weights_dtype, getattr(config.guidance, "unet_autocast", "off"))
    configs = model_configs(config.model, config.revision)
    size = config.guidance.render_size or configs.native_frame_shape or optim.render_size
    frame_shape = (int(size), int(size)) if isinstance(size, int) else (int(size[0]), int(size[-1]))
    frame_size = frame_shape[0]
    if frame_shape[0] % configs.vae_factor or frame_shape[1] % configs.vae_factor:
        raise ConfigError(f"the model's frames ({frame_shape[1]}x{frame_shape[0]} px) are not a multiple of its VAE factor {configs.vae_factor}")
    from ..pretrained.families import check_frame_count

    try:
        check_frame_count(configs.family, optim.num_frames, configs.unet.get("motion_max_seq_length") if configs.family == "animatediff" else None)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    if sketch is None:
        from ..svg.reader import load_sketch

        sketch = load_sketch(config.sketch, canvas_size=config.canvas_size, max_segment_length=config.max_segment_length, fit=config.fit)

    num_frames = optim.num_frames
    prior = count_prior(configs, num_frames, frame_shape, unet_dtype, weights_dtype)
    parts = count_sketch(config, sketch)
    paper = optim.regularizer_schedule == "paper"
    by_mode = {
        mode: step_flops(prior, parts, optim.passes, mode == "chunked", paper_schedule=paper, refine_steps=optim.refine_steps)
        for mode in ("one_graph", "chunked")
    }

    # ---- memory
    element = torch.finfo(weights_dtype).bits // 8
    weights = {name: prior.parameters[name] * element for name in _WEIGHT_PARTS}
    if unet_dtype != weights_dtype:  # autocast keeps a half-precision copy of the UNet's weights during the call
        unet_transient = prior.unet_transient + prior.parameters["unet"] * (torch.finfo(unet_dtype).bits // 8)
    else:
        unet_transient = prior.unet_transient
    weights["resident"] = weights["unet"] + weights["vae"]
    motion_state = parts.motion_parameters * _STATE_BYTES_PER_PARAMETER
    base = weights["resident"] + motion_state
    # Frames are encoded independently, so the graph's memory is linear in the frames (24 frames =
    # 24 x one frame to 0.01 %): counted once for all frames, scaled for a chunk.
    encoder = encoder_memory(configs.vae, num_frames, frame_shape, weights_dtype)
    chunkable = configs.family != "wan"  # Wan's causal VAE encodes the clip as a whole
    per_frame = -(-encoder.graph_peak // num_frames)

    def mode_memory(chunk: int | None) -> dict[str, Any]:
        if chunk is None:  # the graph is held while the UNet runs, then the backward runs on it
            activations = max(encoder.graph_held + unet_transient, encoder.graph_peak)
            return {"vae_graph": encoder.graph_peak, "unet_transient": unet_transient, "activations": activations,
                    "peak": base + activations}
        chunk = min(chunk, num_frames)
        graph = -(-encoder.graph_peak * chunk // num_frames)
        activations = max(encoder.no_grad_peak, unet_transient, graph)
        return {"chunk": chunk, "vae_graph": graph, "vae_encode_no_grad": encoder.no_grad_peak,
                "unet_transient": unet_transient, "activations": activations, "peak": base + activations}

    fraction = float(getattr(config.guidance, "memory_fraction", 0.8))

    def plan(free: int | None) -> int | None:
        if setting == "all" or not chunkable:
            return None
        if isinstance(setting, int):
            return setting
        return choose_vae_chunk(num_frames, per_frame, free, fraction)

    run_chunk = plan(_free_memory(config, device, free_memory, base))
    run_mode = "one_graph" if run_chunk is None else "chunked"
    shown_chunk = run_chunk if run_chunk is not None else (setting if isinstance(setting, int) else CHUNKED_FRAMES)
    memory: dict[str, Any] = {
        "weights": weights,
        "motion_state": motion_state,
        "vae_graph_per_frame": per_frame,
        "one_graph": mode_memory(None),
        "chunked": mode_memory(shown_chunk) if chunkable else None,  # None: the VAE cannot be re-encoded in chunks
    }
    memory["peak"] = memory[run_mode]["peak"]

    # ---- time
    def animation_seconds(gpu: str, flops: Mapping[str, int]) -> float:
        prior_seconds = seconds(flops["unet"], gpu, unet_dtype, utilisation)
        prior_seconds += seconds(flops["vae_encode"] + flops["vae_backward"], gpu, weights_dtype, utilisation)
        sketch_seconds = seconds(sum(flops[name] for name in SKETCH_PARTS), gpu, torch.float32, utilisation)
        return optim.steps * (prior_seconds + sketch_seconds)

    gpus: dict[str, dict[str, Any]] = {}
    for name, gpu in GPUS.items():
        chunk = plan(max(0, gpu.memory_bytes - base))
        mode = "one_graph" if chunk is None else "chunked"
        peak = (memory["one_graph"] if chunk is None else mode_memory(chunk))["peak"]
        gpus[name] = {
            "vae_mode": mode, "vae_chunk": chunk, "peak": peak, "fits": peak <= gpu.memory_bytes,
            "memory": gpu.memory_bytes, "seconds": animation_seconds(name, by_mode[mode]), "source": gpu.source,
        }
    per_step = by_mode[run_mode]
    generation: dict[str, int] = {}
    flops_per_animation = per_step["total"] * optim.steps
    if config.method == "video":
        # sample once (strength x steps guided UNet calls, one encode of the still clip), then fit the
        # strokes to the clip with target-video guidance: a single pass without the prior
        calls = max(1, round(config.generation.strength * config.generation.steps))
        generation = {"unet_calls": calls, "unet": calls * prior.unet_call, "vae_encode": prior.vae_forward}
        generation["total"] = generation["unet"] + generation["vae_encode"]
        fit = step_flops(prior, parts, "single", False, paper_schedule=paper, refine_steps=optim.refine_steps)
        per_step = {**fit, "unet": 0, "vae_encode": 0, "vae_backward": 0}
        per_step["total"] = sum(value for key, value in per_step.items() if key != "total")
        flops_per_animation = generation["total"] + per_step["total"] * optim.steps
        for name, info in gpus.items():
            fit_seconds = seconds(sum(per_step[part] for part in SKETCH_PARTS), name, torch.float32, utilisation)
            info["seconds"] = (seconds(generation["unet"], name, unet_dtype, utilisation)
                               + seconds(generation["vae_encode"], name, weights_dtype, utilisation) + optim.steps * fit_seconds)
    return RunEstimate(
        model=configs.model,
        model_source=configs.source,
        dtype=str(weights_dtype).removeprefix("torch."),
        unet_dtype=str(unet_dtype).removeprefix("torch."),
        steps=optim.steps,
        passes=optim.passes,
        num_frames=num_frames,
        render_size=optim.render_size,
        frame_size=frame_size,
        latent_size=frame_size // configs.vae_factor,
        family=configs.family,
        frame_shape=list(frame_shape),
        tokens=configs.max_tokens,
        vae_setting=str(setting),
        vae_mode=run_mode,
        vae_chunk=run_chunk,
        utilisation=utilisation,
        parameters={**prior.parameters, "motion": parts.motion_parameters},
        unet_call=prior.unet_call,
        flops_per_step=per_step,
        flops_by_mode=by_mode,
        flops_per_animation=flops_per_animation,
        prompt_encoding=prior.prompt_encoding,
        memory=memory,
        gpus=gpus,
        seconds={name: info["seconds"] for name, info in gpus.items()},
        cpu_seconds_per_step=per_step["total"] / CPU_MEASURED_FLOPS_PER_SECOND,
        method=config.method,
        generation=generation,
        regularizers=list(parts.regularizers),
    )


def _free_memory(config: RunConfig, device: torch.device | str | None, free_memory: int | None, resident: int) -> int | None:
    """Bytes the run's device will have for activations, for ``vae_chunk="auto"`` (None: unknown)."""
    if free_memory is not None:
        return max(0, int(free_memory))
    from ..device import resolve_device

    try:
        target = resolve_device(device if device is not None else config.device)
    except ConfigError:
        return None
    free = available_memory(target)
    return None if free is None else max(0, free - resident)

