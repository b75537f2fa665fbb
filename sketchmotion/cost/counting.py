"""Counting one step's parts on the meta device: the prior's (weightless twins) and the sketch's.

* :func:`count_prior`: the text-to-video prior on the **meta device** (twins built from the
  model's configs, no weights, no download): the guided UNet call (batch 2 for classifier-free
  guidance, ``F`` frames, latents of ``frame_size / vae factor``, the tokenizer's max tokens), the
  VAE encoder forward, and its forward+backward w.r.t. the frames, the prompt encoding, the UNet
  call's activation peak and the parameters per part;
* :func:`count_sketch`: on the run's **real sketch**: the rasterizer forward and backward (real
  CPU tensors: its culling depends on where the strokes are), the motion network forward and
  backward (built on the meta device: its work depends only on shapes), the regularisers LA and
  ARAP forward and backward (those whose λ > 0), these three with elementwise ops at one FLOP per
  output element.

Both are kept on disk between runs (:mod:`.disk_cache`), so ``animate``'s estimate line costs a
file read after the first run of a model and drawing.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch

from ..errors import ConfigError, MissingDependencyError
from .disk_cache import remember
from .flops import count_flops
from .memory import track_memory
from .model_configs import ModelConfigs

if TYPE_CHECKING:
    from ..optim.config import RunConfig

__all__ = ["PriorCounts", "SketchCounts", "count_prior", "count_sketch", "parameter_count"]


def _diffusers():
    try:
        import diffusers
        import transformers
    except ImportError as exc:
        raise MissingDependencyError("diffusers and transformers are needed to estimate; reinstall sketchmotion") from exc
    return diffusers, transformers


def _meta_twin(build) -> torch.nn.Module:
    from ..pretrained import quiet_progress_bars

    with quiet_progress_bars(), torch.device("meta"):
        module = build()
    return module.eval().requires_grad_(False)


def parameter_count(module: torch.nn.Module) -> int:
    """The number of parameters of ``module`` (on any device, the meta device included)."""
    return sum(p.numel() for p in module.parameters())


@dataclass(frozen=True)
class PriorCounts:
    """The prior's counts (:func:`count_prior`): FLOPs of one guided UNet call, of the encoder's forward
    and forward+backward over all frames and of one prompt encoding; ``unet_transient``: bytes of
    the UNet call's activation peak; ``parameters``: per part (``unet``, ``vae``, ``vae_encoder``,
    ``text_encoder``)."""

    unet_call: int
    unet_transient: int
    vae_forward: int
    vae_forward_backward: int
    prompt_encoding: int
    parameters: dict[str, int]


def count_prior(configs: ModelConfigs, num_frames: int, frame_size: int | tuple[int, int], unet_dtype: torch.dtype,
                vae_dtype: torch.dtype) -> PriorCounts:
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


def _int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"not a count: {value!r}")
    return value


def _prior_from_json(data: Any) -> PriorCounts:
    """A :class:`PriorCounts` from the disk cache's JSON (every field a count; anything else raises)."""
    fields = {name: _int(data[name]) for name in ("unet_call", "unet_transient", "vae_forward", "vae_forward_backward", "prompt_encoding")}
    parameters = {str(part): _int(count) for part, count in dict(data["parameters"]).items()}
    return PriorCounts(**fields, parameters=parameters)


@functools.lru_cache(maxsize=16)
def _count_prior_cached(key: str, max_tokens: int, num_frames: int, shape: tuple[int, int], unet_dtype: torch.dtype,
                        vae_dtype: torch.dtype) -> PriorCounts:
    """:func:`_count_prior` kept per process and on disk (:mod:`.disk_cache`)."""
    disk_key = [key, max_tokens, num_frames, list(shape), str(unet_dtype), str(vae_dtype)]
    return remember("prior", disk_key, lambda: _count_prior(key, max_tokens, num_frames, shape, unet_dtype, vae_dtype),
                    dataclasses.asdict, _prior_from_json)


def _count_prior(key: str, max_tokens: int, num_frames: int, shape: tuple[int, int], unet_dtype: torch.dtype,
                 vae_dtype: torch.dtype) -> PriorCounts:
    family, unet_config, vae_config, text_config_dict = json.loads(key)
    configs = ModelConfigs("", "", unet_config, vae_config, text_config_dict, max_tokens, family)
    unet, vae, text_encoder, width = _build_prior_twins(configs)
    parameters = {
        "unet": parameter_count(unet),
        "vae": parameter_count(vae),
        "vae_encoder": parameter_count(vae.encoder) + (parameter_count(vae.quant_conv) if getattr(vae, "quant_conv", None) is not None else 0),
        "text_encoder": parameter_count(text_encoder),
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
    return PriorCounts(unet_call, unet_memory.peak, vae_forward, vae_forward_backward, prompt_encoding, parameters)


@dataclass(frozen=True)
class SketchCounts:
    """The sketch's counts (:func:`count_sketch`): FLOPs forward and backward of the rasterizer, the
    motion network and the regularisers over all frames; the network's parameters; the names of the
    regularisers counted (those whose λ > 0)."""

    render_forward: int
    render_backward: int
    motion_forward: int
    motion_backward: int
    regularizers_forward: int
    regularizers_backward: int
    motion_parameters: int
    regularizers: tuple[str, ...]


def _sketch_from_json(data: Any) -> SketchCounts:
    """A :class:`SketchCounts` from the disk cache's JSON (anything malformed raises)."""
    counts = {name: _int(data[name]) for name in ("render_forward", "render_backward", "motion_forward", "motion_backward",
                                                   "regularizers_forward", "regularizers_backward", "motion_parameters")}
    names = data["regularizers"]
    if not isinstance(names, list) or not all(isinstance(name, str) for name in names):
        raise ValueError("regularizers: not a list of names")
    return SketchCounts(**counts, regularizers=tuple(names))


def _sketch_key(config: RunConfig, sketch) -> list[Any]:
    """What :func:`count_sketch` depends on: the drawing's tensors (by digest) and the run's settings."""
    digest = hashlib.sha256()
    for tensor in (sketch.points, sketch.segments, sketch.segment_widths, sketch.segment_object):
        array = tensor.detach().cpu().contiguous()
        digest.update(str((array.dtype, tuple(array.shape))).encode())
        digest.update(array.numpy().tobytes())
    digest.update(repr(sketch.canvas_size).encode())
    optim = config.optim
    return [digest.hexdigest(), config.motion_kind, dataclasses.asdict(config.motion), dataclasses.asdict(config.losses),
            optim.num_frames, optim.render_size, optim.edge_start]


def count_sketch(config: RunConfig, sketch) -> SketchCounts:
    """Rasterizer, motion network and regularisers of ``sketch`` at the run's frames and size (kept on
    disk, :mod:`.disk_cache`: the same drawing and settings are counted once)."""
    return remember("sketch", _sketch_key(config, sketch), lambda: _count_sketch(config, sketch), dataclasses.asdict,
                    _sketch_from_json)


def _count_sketch(config: RunConfig, sketch) -> SketchCounts:
    from ..losses import ARAPLoss, LengthAreaLoss
    from ..motion import build_motion_model
    from ..render import coverage_to_rgb, rasterize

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
    return SketchCounts(render_forward, render_backward, motion_forward, motion_backward, regularizers_forward,
                         regularizers_backward, parameter_count(model), names)

