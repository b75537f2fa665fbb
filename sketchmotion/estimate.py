"""What a run costs before it starts: FLOPs per part of one step, memory, seconds on named GPUs.

:func:`estimate_run` counts ONE optimisation step of a :class:`~sketchmotion.optim.RunConfig` part
by part with :func:`sketchmotion.cost.count_flops`:

* the text-to-video prior on the **meta device** (twins built from the model's configs, no
  weights, no download): the guided UNet call (batch 2 for classifier-free guidance, ``F``
  frames, latents of ``frame_size / vae factor``, the tokenizer's max tokens), the VAE encoder
  forward, and its backward w.r.t. the frames (``vae_vjp`` = forward+backward − forward);
* on the run's **real sketch**: the rasterizer forward and backward (real CPU tensors: its culling
  depends on where the strokes are), the motion network forward and backward (built on the meta
  device: its work depends only on shapes), the regularisers LA and ARAP forward and backward
  (those whose λ > 0), these three with elementwise ops at one FLOP per output element.

Per step, by ``config.optim.passes`` (``chunked``: a no-grad encode of all frames, then
chunks re-encoded with gradient: one extra encoder forward per guidance call):

* ``two``: 2 x (unet_call + vae_fwd + vae_vjp [+ vae_fwd]) + 2 x (render, motion, regs fwd + bwd);
* ``single``: 1 x the same;
* ``fused``: unet_call + vae_fwd + 2 vae_vjp [+ vae_fwd] + render fwd + 2 render bwd + motion fwd +
  2 motion bwd + regs fwd + 2 regs bwd (one render and UNet call, two vector-Jacobian products);
* the ``paper`` regulariser schedule moves LA + ARAP out of the passes into the refinement stage:
  ``refine_steps`` x (regs fwd + bwd) plus one motion forward per step (the refinement MLP itself,
  a few thousand FLOPs, is not counted).

Both VAE modes are estimated (FLOPs and peak memory), with the mode ``vae_chunk="auto"`` picks on
each named GPU. The model's configs come from the package for the default model
(:data:`MODELSCOPE_CONFIGS`), from the folder for ``--model PATH`` or ``toy``, and from the
Hugging Face cache for another hub id (:func:`model_configs`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch

from .cost import (
    CPU_MEASURED_FLOPS_PER_SECOND,
    DEFAULT_UTILISATION,
    GPUS,
    available_memory,
    choose_vae_chunk,
    count_flops,
    encoder_memory,
    seconds,
    track_memory,
)
from .bounded_io import read_json
from .errors import ConfigError, InputError, MissingDependencyError
from .limits import MAX_MODEL_CONFIG_BYTES
from .optim.config import RunConfig
from .pretrained.layouts import DEFAULT_TEXT_TO_VIDEO, RENAMED_HUB_IDS
from .pretrained.toy import TOY_MODEL, TOY_MODEL_DIR

__all__ = [
    "CHUNKED_FRAMES",
    "MODELSCOPE_CONFIGS",
    "PASS_KINDS",
    "ModelConfigs",
    "RunEstimate",
    "estimate_run",
    "format_bytes",
    "format_flops",
    "format_seconds",
    "model_configs",
]

MODELSCOPE_CONFIGS = Path(__file__).resolve().parent / "pretrained" / "configs" / "modelscope"
"""The configs of ``ali-vilab/text-to-video-ms-1.7b`` shipped with the package (unet, vae,
text_encoder, scheduler): its cost is known offline, before anything is downloaded."""
WAN_CONFIGS = Path(__file__).resolve().parent / "pretrained" / "configs" / "wan2.1-t2v-1.3b"
"""The configs of ``Wan-AI/Wan2.1-T2V-1.3B-Diffusers`` shipped with the package (transformer, vae, text_encoder)."""
SHIPPED_CONFIGS = {
    DEFAULT_TEXT_TO_VIDEO: MODELSCOPE_CONFIGS,
    "cerspense/zeroscope_v2_576w": MODELSCOPE_CONFIGS,  # ModelScope's architecture, fine-tuned at 576 x 320
    "cerspense/zeroscope_v2_XL": MODELSCOPE_CONFIGS,
    "Wan-AI/Wan2.1-T2V-1.3B-Diffusers": WAN_CONFIGS,
}
"""Hub ids whose configs ship with sketchmotion (their native frame sizes: :data:`~sketchmotion.pretrained.families.KNOWN_MODELS`)."""

PASS_KINDS = ("two", "single", "fused")
"""The values of ``optim.passes`` the estimate knows how to compose (see the module docstring)."""

CHUNKED_FRAMES = 4
"""Frames per re-encoded chunk shown for the chunked VAE mode when the run does not fix one."""

_WEIGHT_PARTS = ("unet", "vae", "text_encoder")
_PRIOR_PARTS = ("unet", "vae_encode", "vae_backward")
_SKETCH_PARTS = ("render", "motion", "regularizers")
_STATE_BYTES_PER_PARAMETER = 16
"""float32 motion-network state per parameter: the value, its gradient and Adam's two moments."""


# ----------------------------------------------------------------------------------------------
# The model's configs


@dataclass(frozen=True)
class ModelConfigs:
    """The configs of a text-to-video model's parts, read without weights.

    ``unet``, ``vae``, ``text_encoder``: the parts' ``config.json`` as dicts (``unet``: the
    denoiser, a UNet or Wan's transformer); ``max_tokens``: the tokenizer's ``model_max_length``
    (else the text encoder's positions); ``source``: where they were read (for messages);
    ``family``: :data:`~sketchmotion.pretrained.families.FAMILIES`; ``native``: the model's own
    ``(height, width)`` when known (hub table, ``sketchmotion.json``).
    """

    model: str
    source: str
    unet: Mapping[str, Any]
    vae: Mapping[str, Any]
    text_encoder: Mapping[str, Any]
    max_tokens: int
    family: str = "modelscope"
    native: tuple[int, int] | None = None

    @property
    def vae_factor(self) -> int:
        """Pixels per latent cell: 2^(VAE blocks - 1) (8 for ModelScope), Wan's ``scale_factor_spatial`` (8)."""
        if self.family == "wan":
            return int(self.vae.get("scale_factor_spatial") or 8)
        return 2 ** (len(self.vae.get("block_out_channels", (64,))) - 1)

    @property
    def native_frame_shape(self) -> tuple[int, int] | None:
        """``(height, width)`` px of the model's frames: known, else the UNet's ``sample_size`` x the VAE factor."""
        if self.native:
            return self.native
        sample = self.unet.get("sample_size")
        if isinstance(sample, (list, tuple)):
            sample = sample[0]
        return (int(sample) * self.vae_factor,) * 2 if sample else None

    @property
    def native_frame_size(self) -> int | None:
        """The native frame side, px (256 for ModelScope; the height of a non-square model); None if unknown."""
        shape = self.native_frame_shape
        return shape[0] if shape else None


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"cannot estimate: {path} is missing (a text-to-video model folder has unet/, vae/ and text_encoder/ configs)")
    data = read_json(path, "model config", MAX_MODEL_CONFIG_BYTES, ConfigError)  # bounded, regular files only
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a JSON object")
    return data


def _max_tokens(folder: Path, text_encoder: Mapping[str, Any]) -> int:
    tokenizer = folder / "tokenizer" / "tokenizer_config.json"
    if tokenizer.is_file():
        length = _read_json(tokenizer).get("model_max_length")
        if isinstance(length, (int, float)) and 0 < length < 100_000:  # transformers' "no limit" is ~1e30
            return int(length)
    return int(text_encoder.get("max_position_embeddings", 77))


def _folder_configs(model: str, folder: Path, source: str, family: str | None = None) -> ModelConfigs:
    from .pretrained.families import DENOISER_PART, detect_family, native_clip
    from .pretrained.toy import model_defaults

    try:
        family = family or detect_family(folder) or "modelscope"
    except InputError as exc:
        raise ConfigError(f"cannot estimate {model}: {exc}") from None
    unet = _read_json(folder / DENOISER_PART[family] / "config.json")
    vae, text_encoder = _read_json(folder / "vae" / "config.json"), _read_json(folder / "text_encoder" / "config.json")
    native = None
    known = native_clip(model)
    recorded = model_defaults(folder)
    if known:
        native = (known[1], known[2])
    elif recorded.get("frame_size"):
        value = recorded["frame_size"]
        native = (int(value[0]), int(value[-1])) if isinstance(value, (list, tuple)) else (int(value),) * 2
    elif family == "wan" and recorded.get("size"):
        native = (int(recorded["size"]),) * 2
    max_tokens = _max_tokens(folder, text_encoder)
    if family == "wan":
        max_tokens = min(max_tokens, 512)
    return ModelConfigs(model, source, unet, vae, text_encoder, max_tokens, family, native)


def model_configs(model: str, revision: str | None = None) -> ModelConfigs:
    """The configs of ``model``: the shipped ones for the default model (and its old name),
    the toy prior's folder for ``toy``, a local folder's own, else the Hugging Face cache's copy
    (never the network).

    Raises:
        ConfigError: the configs are unknown offline (a hub id that is not cached), or a folder
            lacks ``unet/config.json``, ``vae/config.json`` or ``text_encoder/config.json``.
    """
    name = str(model).strip()
    canonical = RENAMED_HUB_IDS.get(name.lower(), name)
    if canonical in SHIPPED_CONFIGS:
        return _folder_configs(canonical, SHIPPED_CONFIGS[canonical], "configs shipped with sketchmotion")
    if name == TOY_MODEL:
        return _folder_configs(TOY_MODEL, TOY_MODEL_DIR, "the shipped toy prior")
    folder = Path(name).expanduser()
    if folder.is_dir():
        return _folder_configs(name, folder, f"folder {folder}")
    from .errors import ModelNotFoundError
    from .pretrained.source import resolve_model_source

    from .pretrained.families import FAMILY_LAYOUTS
    from .pretrained.text_to_video import choose_family

    try:
        source = resolve_model_source(name, revision, local_files_only=True, layout=FAMILY_LAYOUTS[choose_family(name)])
    except (ModelNotFoundError, MissingDependencyError) as exc:
        raise ConfigError(
            f"cannot estimate {name}: its configs are unknown offline ({exc}); pass --model PATH to a folder "
            "with its unet/, vae/ and text_encoder/ configs"
        ) from None
    return _folder_configs(name, source.path, f"the Hugging Face cache ({source.path})")


# ----------------------------------------------------------------------------------------------
# Counting the parts


def _diffusers():
    try:
        import diffusers
        import transformers
    except ImportError as exc:
        raise MissingDependencyError("diffusers and transformers are needed to estimate; reinstall sketchmotion") from exc
    return diffusers, transformers


def _meta_twin(build) -> torch.nn.Module:
    from .pretrained import quiet_progress_bars

    with quiet_progress_bars(), torch.device("meta"):
        module = build()
    return module.eval().requires_grad_(False)


def _parameters(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@dataclass(frozen=True)
class _PriorCounts:
    unet_call: int
    unet_transient: int
    vae_forward: int
    vae_forward_backward: int
    prompt_encoding: int
    parameters: dict[str, int]


def _count_prior(configs: ModelConfigs, num_frames: int, frame_size: int | tuple[int, int], unet_dtype: torch.dtype,
                 vae_dtype: torch.dtype) -> _PriorCounts:
    """The prior's parts on the meta device: FLOPs of the guided UNet call, the encoder forward and
    forward+backward, the prompt encoding, the UNet call's activation peak, parameters per part.

    Cached per process (a pure function of the configs and shapes): ``ablate`` and test suites
    estimate many runs of one model."""
    key = json.dumps([configs.family, configs.unet, configs.vae, configs.text_encoder], sort_keys=True, default=str)
    shape = (frame_size, frame_size) if isinstance(frame_size, int) else tuple(frame_size)
    try:
        counts = _count_prior_cached(key, configs.max_tokens, num_frames, shape, unet_dtype, vae_dtype)
    except ConfigError as exc:
        raise ConfigError(f"cannot estimate {configs.model} ({configs.source}): {exc}") from None
    return dataclasses.replace(counts, parameters=dict(counts.parameters))


def _build_prior_twins(configs: ModelConfigs):
    """Weightless meta-device twins ``(denoiser, vae, text_encoder, text_width)`` of the family's classes."""
    diffusers, transformers = _diffusers()
    family = configs.family
    try:
        if family == "wan":
            unet = _meta_twin(lambda: diffusers.WanTransformer3DModel.from_config(dict(configs.unet)))
            vae = _meta_twin(lambda: diffusers.AutoencoderKLWan.from_config(dict(configs.vae)))
            text_config = transformers.UMT5Config.from_dict(dict(configs.text_encoder))
            text_encoder = _meta_twin(lambda: transformers.UMT5EncoderModel(text_config))
            width = int(configs.unet.get("text_dim") or text_config.d_model)
        else:
            denoiser = diffusers.UNetMotionModel if family == "animatediff" else diffusers.UNet3DConditionModel
            unet = _meta_twin(lambda: denoiser.from_config(dict(configs.unet)))
            vae = _meta_twin(lambda: diffusers.AutoencoderKL.from_config(dict(configs.vae)))
            text_config = transformers.CLIPTextConfig.from_dict(dict(configs.text_encoder))
            text_encoder = _meta_twin(lambda: transformers.CLIPTextModel(text_config))
            width = int(configs.unet.get("cross_attention_dim") or text_config.hidden_size)
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ConfigError(f"the model's configs do not build the {family} family's denoiser / VAE / text encoder: {exc}") from None
    return unet, vae, text_encoder, width


@functools.lru_cache(maxsize=16)
def _count_prior_cached(key: str, max_tokens: int, num_frames: int, shape: tuple[int, int], unet_dtype: torch.dtype,
                        vae_dtype: torch.dtype) -> _PriorCounts:
    family, unet_config, vae_config, text_config_dict = json.loads(key)
    configs = ModelConfigs("", "", unet_config, vae_config, text_config_dict, max_tokens, family)
    unet, vae, text_encoder, width = _build_prior_twins(configs)
    parameters = {
        "unet": _parameters(unet),
        "vae": _parameters(vae),
        "vae_encoder": _parameters(vae.encoder) + (_parameters(vae.quant_conv) if getattr(vae, "quant_conv", None) is not None else 0),
        "text_encoder": _parameters(text_encoder),
    }
    torch.nn.Module.to(unet, unet_dtype)  # nn.Module.to: no diffusers casting rules for a weightless twin
    torch.nn.Module.to(vae, vae_dtype)

    height, frame_width = shape
    factor = configs.vae_factor
    latent_frames = (num_frames - 1) // 4 + 1 if family == "wan" else num_frames
    channels = int(configs.unet.get("in_channels", 4))
    noisy = torch.empty(2, channels, latent_frames, height // factor, frame_width // factor, device="meta", dtype=unet_dtype)
    text = torch.empty(2, configs.max_tokens, width, device="meta", dtype=unet_dtype)
    if family == "animatediff":  # one embedding per frame (the frames run as a batch)
        text = text.repeat_interleave(num_frames, dim=0)
    timestep = torch.full((1,), 500, device="meta", dtype=torch.long)

    def guided_call():
        if family == "wan":
            return unet(hidden_states=noisy, timestep=torch.full((2,), 500.0, device="meta", dtype=unet_dtype),
                        encoder_hidden_states=text, return_dict=False)[0]
        return unet(noisy, timestep, encoder_hidden_states=text).sample

    # memory with the fused attention kernels a GPU runs (track_memory: no attention matrix held);
    # a forward counts the same FLOPs either way
    with torch.no_grad(), track_memory() as unet_memory:
        _, unet_call = count_flops(guided_call)

    in_channels = int(configs.vae.get("in_channels", 3))
    if family == "wan":  # the causal VAE takes the clip (1, 3, F, H, W)
        pixels = torch.empty(1, in_channels, num_frames, height, frame_width, device="meta", dtype=vae_dtype)
    else:
        pixels = torch.empty(num_frames, in_channels, height, frame_width, device="meta", dtype=vae_dtype)
    with torch.no_grad():
        _, vae_forward = count_flops(lambda: vae.encode(pixels).latent_dist.mean)
    # the backward by torch's standard decomposition of attention (FACTS.md's numbers; the fused
    # kernel's backward also recomputes the scores)
    leaf = pixels.detach().requires_grad_(True)

    def forward_backward() -> None:
        with torch.enable_grad():
            dist = vae.encode(leaf).latent_dist
            latents = dist.mean.float() + dist.std.float() * torch.empty_like(dist.mean, dtype=torch.float32)
        # .backward, not autograd.grad: FlopCounterMode's module hooks refuse grad() of a leaf
        latents.backward(torch.empty_like(latents))

    _, vae_forward_backward = count_flops(forward_backward)
    tokens = torch.zeros(2, configs.max_tokens, device="meta", dtype=torch.long)
    with torch.no_grad():
        _, prompt_encoding = count_flops(lambda: text_encoder(tokens))
    return _PriorCounts(unet_call, unet_memory.peak, vae_forward, vae_forward_backward, prompt_encoding, parameters)


@dataclass(frozen=True)
class _SketchCounts:
    render_forward: int
    render_backward: int
    motion_forward: int
    motion_backward: int
    regularizers_forward: int
    regularizers_backward: int
    motion_parameters: int
    regularizers: tuple[str, ...]


def _count_sketch(config: RunConfig, sketch) -> _SketchCounts:
    """Rasterizer, motion network and regularisers of ``sketch`` at the run's frames and size."""
    from .losses import ARAPLoss, LengthAreaLoss
    from .motion import build_motion_model
    from .render import coverage_to_rgb, rasterize

    optim = config.optim
    num_frames, size = optim.num_frames, optim.render_size
    with torch.random.fork_rng(devices=[]), torch.device("meta"):
        model = build_motion_model(config.motion_kind, sketch, num_frames, config.motion)
    model = model.to("meta")
    out, motion_forward = count_flops(model, elementwise=True)
    _, motion_backward = count_flops(torch.autograd.backward, [out.points], [torch.ones_like(out.points)], elementwise=True)

    # The rasterizer's culling depends on where the strokes are: real tensors at the rest pose
    # (where a run starts; the network's first output is within ~0.1 px of it).
    rest = sketch.points.float()[None].expand(num_frames, -1, -1).contiguous()
    points = rest.clone().requires_grad_(True)
    segments, widths = sketch.segments, sketch.segment_widths.float()

    def render(pts: torch.Tensor) -> torch.Tensor:
        coverage = rasterize(pts, segments, widths, size, canvas_size=sketch.canvas_size, edge=optim.edge_start)
        return coverage_to_rgb(coverage)

    frames, render_forward = count_flops(render, points, elementwise=True)
    _, render_backward = count_flops(frames.backward, torch.ones_like(frames), elementwise=True)

    losses = config.losses
    regularizers: list[torch.nn.Module] = []
    if losses.lambda_length > 0 or losses.lambda_area > 0:
        regularizers.append(LengthAreaLoss(sketch, losses))
    if losses.lambda_arap > 0:
        regularizers.append(ARAPLoss(sketch, losses))
    regularizers_forward = regularizers_backward = 0
    if regularizers:
        reg_points = rest.clone().requires_grad_(True)
        affine = torch.eye(2, 3).expand(num_frames, 2, 3).contiguous().requires_grad_(True)

        def regularize() -> torch.Tensor:
            terms: dict[str, torch.Tensor] = {}
            for regularizer in regularizers:
                terms.update(regularizer(reg_points, affine))
            return sum(terms.values())

        total, regularizers_forward = count_flops(regularize, elementwise=True)
        _, regularizers_backward = count_flops(total.backward, elementwise=True)
    names = tuple(type(regularizer).__name__ for regularizer in regularizers)
    return _SketchCounts(render_forward, render_backward, motion_forward, motion_backward, regularizers_forward,
                         regularizers_backward, _parameters(model), names)


def _step_flops(prior: _PriorCounts, sketch: _SketchCounts, passes: str, chunked: bool, *,
               paper_schedule: bool = False, refine_steps: int = 1) -> dict[str, int]:
    """FLOPs of one step by part (``unet``, ``vae_encode``, ``vae_backward``, ``render``, ``motion``,
    ``regularizers``, ``total``) for ``passes`` in :data:`PASS_KINDS` (see the module docstring)."""
    if passes not in PASS_KINDS:
        raise ConfigError(f"passes must be one of {', '.join(PASS_KINDS)}, got {passes!r}")
    vjp = prior.vae_forward_backward - prior.vae_forward
    regs_forward = 0 if paper_schedule else sketch.regularizers_forward
    regs_backward = 0 if paper_schedule else sketch.regularizers_backward
    if passes == "fused":
        calls, vjps, backwards = 1, 2, 2
        forwards = 1
    else:
        calls = vjps = backwards = forwards = 2 if passes == "two" else 1
    parts = {
        "unet": calls * prior.unet_call,
        "vae_encode": calls * prior.vae_forward * (2 if chunked else 1),
        "vae_backward": vjps * vjp,
        "render": forwards * sketch.render_forward + backwards * sketch.render_backward,
        "motion": forwards * sketch.motion_forward + backwards * sketch.motion_backward,
        "regularizers": forwards * regs_forward + backwards * regs_backward,
    }
    if paper_schedule and sketch.regularizers:
        # the refinement stage: one no-grad network forward, then refine_steps x (regs fwd + bwd)
        parts["motion"] += sketch.motion_forward
        parts["regularizers"] = refine_steps * (sketch.regularizers_forward + sketch.regularizers_backward)
    parts["total"] = sum(parts.values())
    return parts


# ----------------------------------------------------------------------------------------------
# The estimate


@dataclass
class RunEstimate:
    """The cost of one run (see :func:`estimate_run`). FLOPs are counts, memory bytes, times seconds.

    ``flops_per_step``: by part for the run's VAE mode; ``flops_by_mode``: the same for both
    modes (``one_graph``, ``chunked``); ``memory``: weights per part in ``dtype`` (``resident`` =
    unet + vae: the text encoder is released after the prompt is encoded), the motion network's
    float32 state, and per mode the VAE graph, the UNet call's activations and the ``peak``
    (resident weights + motion state + the mode's activation peak); ``gpus``: per named GPU the
    mode ``vae_chunk`` gives there (``auto``: from its memory), the peak, whether it fits and
    the seconds per animation at ``utilisation``; ``seconds``: those seconds by GPU name.
    """

    model: str
    model_source: str
    dtype: str
    unet_dtype: str
    steps: int
    passes: str
    num_frames: int
    render_size: int
    frame_size: int
    latent_size: int
    tokens: int
    vae_setting: str
    vae_mode: str
    vae_chunk: int | None
    utilisation: float
    parameters: dict[str, int]
    unet_call: int
    flops_per_step: dict[str, int]
    flops_by_mode: dict[str, dict[str, int]]
    flops_per_animation: int
    prompt_encoding: int
    memory: dict[str, Any]
    gpus: dict[str, dict[str, Any]]
    seconds: dict[str, float]
    cpu_seconds_per_step: float
    regularizers: list[str] = field(default_factory=list)
    family: str = "modelscope"
    """The prior family counted (:data:`~sketchmotion.pretrained.families.FAMILIES`)."""
    frame_shape: list[int] = field(default_factory=list)
    """``[height, width]`` px of the frames given to the VAE (``frame_size`` is the height)."""
    method: str = "sds"
    generation: dict[str, int] = field(default_factory=dict)
    """``--method video``: the one-off sampling (``unet_calls``, ``unet``, ``vae_encode``, ``total``
    FLOPs; the VAE decode of the clip is not counted); ``flops_per_step`` is then the fit's step."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (keys as the attributes)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return json.dumps(self.to_dict(), indent=2)

    def one_line(self) -> str:
        """``estimate: 34.4 TFLOP/step, 34 PFLOP for 1000 steps; ~1.5 min on H100, ~4.6 min on A100
        (40 % util.); peak ~13 GB fp16`` (plain text, no markup)."""
        total = self.flops_per_step["total"]
        times = ", ".join(f"~{format_seconds(self.seconds[name])} on {name}" for name in ("H100", "A100") if name in self.seconds)
        return (
            f"estimate: {format_flops(total)}/step, {format_flops(self.flops_per_animation, digits=2)} for {self.steps} steps; "
            f"{times} ({self.utilisation * 100:g} % util.); peak ~{format_bytes(self.memory['peak'])} {_short_dtype(self.dtype)}"
        )

    def cpu_warning(self) -> str | None:
        """``on cpu this needs ~N min per step, ~D days for S steps; ...`` when a step would take
        more than a minute on a CPU like the project's (:data:`~sketchmotion.cost.CPU_MEASURED_FLOPS_PER_SECOND`), else None."""
        per_step = self.cpu_seconds_per_step
        if per_step <= 60:
            return None
        total = per_step * self.steps
        return (
            f"on cpu this needs ~{per_step / 60:.0f} min per step, ~{format_seconds(total)} for {self.steps} steps; "
            "use a GPU (--device cuda) or fewer steps"
        )


def _short_dtype(name: str) -> str:
    return {"float16": "fp16", "bfloat16": "bf16", "float32": "fp32"}.get(name, name)


def _run_dtype(config_dtype: str, dtype: str | torch.dtype | None) -> torch.dtype:
    """The weights' dtype estimated: ``auto`` is what a CUDA run uses (float16)."""
    from .device import resolve_dtype

    chosen = dtype if dtype is not None else config_dtype
    if chosen is None or (isinstance(chosen, str) and chosen.strip().lower() == "auto"):
        return torch.float16
    return resolve_dtype(chosen, "cuda")


def _unet_dtype(weights: torch.dtype, autocast: str | None) -> torch.dtype:
    """The UNet's compute dtype on CUDA for :attr:`GuidanceConfig.unet_autocast` (as
    :func:`~sketchmotion.guidance.sds.unet_autocast_dtype` decides it on a bfloat16-capable GPU):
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
    from .pretrained.families import check_frame_count

    try:
        check_frame_count(configs.family, optim.num_frames, configs.unet.get("motion_max_seq_length") if configs.family == "animatediff" else None)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    if sketch is None:
        from .svg.reader import load_sketch

        sketch = load_sketch(config.sketch, canvas_size=config.canvas_size, max_segment_length=config.max_segment_length, fit=config.fit)

    num_frames = optim.num_frames
    prior = _count_prior(configs, num_frames, frame_shape, unet_dtype, weights_dtype)
    parts = _count_sketch(config, sketch)
    paper = optim.regularizer_schedule == "paper"
    by_mode = {
        mode: _step_flops(prior, parts, optim.passes, mode == "chunked", paper_schedule=paper, refine_steps=optim.refine_steps)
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
        sketch_seconds = seconds(sum(flops[name] for name in _SKETCH_PARTS), gpu, torch.float32, utilisation)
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
        fit = _step_flops(prior, parts, "single", False, paper_schedule=paper, refine_steps=optim.refine_steps)
        per_step = {**fit, "unet": 0, "vae_encode": 0, "vae_backward": 0}
        per_step["total"] = sum(value for key, value in per_step.items() if key != "total")
        flops_per_animation = generation["total"] + per_step["total"] * optim.steps
        for name, info in gpus.items():
            fit_seconds = seconds(sum(per_step[part] for part in _SKETCH_PARTS), name, torch.float32, utilisation)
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
    from .device import resolve_device

    try:
        target = resolve_device(device if device is not None else config.device)
    except ConfigError:
        return None
    free = available_memory(target)
    return None if free is None else max(0, free - resident)


# ----------------------------------------------------------------------------------------------
# Formatting


def format_flops(flops: float, digits: int = 3) -> str:
    """``34.4 TFLOP``, ``12 GFLOP``, ``34 PFLOP``: ``digits`` significant digits, SI prefixes."""
    for prefix, scale in (("E", 1e18), ("P", 1e15), ("T", 1e12), ("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(flops) >= scale:
            return f"{_significant(flops / scale, digits)} {prefix}FLOP"
    return f"{_significant(flops, digits)} FLOP"


def format_seconds(value: float) -> str:
    """``0.4 s``, ``12 s``, ``1.5 min``, ``2.3 h``, ``14 days``."""
    if value < 60:
        return f"{_significant(value, 2)} s"
    if value < 3600:
        return f"{_significant(value / 60, 2)} min"
    if value < 86400 * 2:
        return f"{_significant(value / 3600, 2)} h"
    return f"{_significant(value / 86400, 2)} days"


def format_bytes(value: float) -> str:
    """``13 GB``, ``850 MB`` (decimal units, two significant digits)."""
    for prefix, scale in (("T", 1e12), ("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(value) >= scale:
            return f"{_significant(value / scale, 2)} {prefix}B"
    return f"{int(value)} B"


def _significant(value: float, digits: int) -> str:
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, digits - 1 - magnitude)
    return f"{round(value, decimals):.{decimals}f}"
