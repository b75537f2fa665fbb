"""Score Distillation Sampling through a ModelScope-style text-to-video model, as LiveSketch does it.

One step (see :meth:`SDSGuidance.guide`), for frames ``(F, 3, H, W)`` in [0, 1] over white
(see :mod:`sketchmotion.conventions`):

1. the same random augmentation for every frame: a perspective distortion and a resized square
   crop (one homography, white fill), output at the model's frame size;
2. ``2x - 1`` and VAE encoding; latents ``z = (mean + std * n) * scaling_factor``;
3. one timestep ``t ~ U[t_min, t_max)`` shared by all frames, independent noise ``ε`` per frame,
   ``z_t = sqrt(ᾱ_t) z + sqrt(1 - ᾱ_t) ε``;
4. the UNet on ``(2, C, F, h, w)`` (unconditional and conditional in one batch), classifier-free
   guidance ``ε̂ = ε_u + s (ε_c - ε_u)``;
5. the SDS gradient ``g = w(t) (ε̂ - ε)`` on the latents, with ``w(t) = 1 - ᾱ_t`` by default.

Several guidance scales from one step (:meth:`SDSGuidance.guide_scales`): ``ε_u`` and ``ε_c`` come
from ONE UNet call, so LiveSketch's local (30) and global (40) gradients cost one UNet call and
one encode, plus one vector-Jacobian product of the encoder per scale.

Memory (``vae_chunk``): by default the encoder's graph is kept from the encode through the UNet
call and the backward runs on it (no extra forward) when it fits in the device's free memory;
otherwise the frames are encoded without gradient and re-encoded ``k`` frames at a time WITH
gradient (same posterior noise), ``g`` is pushed through each chunk and freed, which yields
``dL/d(augmented frames)`` exactly as one big graph would (the real VAE needs ~0.85 GB per frame in
fp32 in one graph). The returned loss is the surrogate ``Σ augmented * grad`` (whose gradient
w.r.t. the frames is exactly the SDS gradient) shifted so its VALUE is the monitoring term
``sds``; a non-finite UNet output therefore shows in the value.

All random draws (augmentation, timestep, posterior noise, noise) come from one
:class:`SDSDraws`, drawn from the caller's ``torch.Generator`` in a fixed order.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
from dataclasses import dataclass
from typing import Any, Sequence

import torch
import torch.nn.functional as F

from ..errors import ConfigError, InputError
from ..pretrained import DEFAULT_TEXT_TO_VIDEO, TextToVideoComponents, load_text_to_video
from .base import GuidanceResult

WEIGHTINGS = ("1-alpha_bar", "sqrt(1-alpha_bar)", "uniform")
"""``w(t)`` choices: ``1-alpha_bar`` = σ_t² (DreamFusion, LiveSketch); ``sqrt(1-alpha_bar)`` = σ_t
(weaker damping of low-noise steps); ``uniform`` = 1."""

PREDICTION_TYPES = ("epsilon", "v_prediction", "sample")
VAE_CHUNK_MODES = ("auto", "all")
"""The named values of :attr:`GuidanceConfig.vae_chunk` (besides a chunk size)."""
AUTOCASTS = ("auto", "bfloat16", "float16", "off")
"""Values of :attr:`GuidanceConfig.unet_autocast`."""
COMPILE_MODES = (None, "default", "reduce-overhead", "max-autotune")
"""Values of :attr:`GuidanceConfig.compile_mode`."""


@dataclass
class GuidanceConfig:
    """Settings of the SDS guidance (LiveSketch defaults). Every field is checked at construction."""

    guidance_scale: float = 30.0
    """Classifier-free guidance scale when the caller passes none (LiveSketch: 30 local, 40 global)."""
    t_min: int = 50
    """Smallest timestep drawn (inclusive)."""
    t_max: int = 950
    """Largest timestep drawn (exclusive): ``t ~ U[t_min, t_max)``, integers."""
    weighting: str = "1-alpha_bar"
    """``w(t)``: one of :data:`WEIGHTINGS`."""
    augment: bool = True
    """Apply the random perspective + resized crop (same for all frames of a step)."""
    perspective: float = 0.5
    """Perspective distortion scale (0 = none): each corner moves inward by up to this fraction of
    half the frame side (torchvision's ``RandomPerspective(distortion_scale)``, p = 1)."""
    crop_scale: tuple[float, float] = (0.4, 1.0)
    """Area fraction range of the random crop."""
    crop_ratio: tuple[float, float] = (1.0, 1.0)
    """Aspect ratio range (width / height) of the random crop; LiveSketch crops squares."""
    render_size: int | None = None
    """Side (px) of the frames given to the VAE; None = the model's native size (UNet
    ``sample_size`` x VAE factor: 256 for ModelScope)."""
    vae_chunk: int | str = "auto"
    """How the VAE encoder's graph for the backward pass is held (memory vs. FLOPs):

    * ``"all"``: ONE graph: the frames are encoded once with gradient, the graph is kept through
      the UNet call and every vector-Jacobian product runs on it (no extra forward);
    * an int ``k``: encode all frames without gradient, then re-encode ``k`` frames at a time with
      gradient for the backward (one extra encoder forward per step, one chunk's activations);
    * ``"auto"``: one graph when its activations fit in ``memory_fraction`` of the device's free
      memory (counted on the meta device, :func:`sketchmotion.cost.memory.encoder_graph_bytes`),
      else the largest chunk that fits; an out-of-memory error in the one-graph pass falls back to
      chunks for the rest of the run."""
    memory_fraction: float = 0.8
    """Share of the device's free memory ``vae_chunk="auto"`` may plan to use for the VAE graph."""
    encode_chunk: int | None = None
    """Frames encoded at once in the no-gradient pass (None = all)."""
    posterior: str = "sample"
    """``sample``: latents are a draw from the VAE posterior (LiveSketch); ``mean``: its mean."""
    keep_text_encoder: bool = False
    """Keep the text encoder after the prompt embeddings are computed (default: release it)."""
    unet_autocast: str = "auto"
    """Mixed precision of the UNet call: ``bfloat16`` / ``float16`` run it under ``torch.autocast``;
    ``off`` in the weights' dtype; ``auto`` = bfloat16 autocast on CUDA (when supported) for float32
    weights, else off (half-precision weights already run in half precision)."""
    channels_last: bool | None = None
    """Store the 4-D conv weights of the UNet and VAE channels-last (faster convolutions on CUDA
    tensor cores); None = on CUDA only."""
    compile: bool = False
    """``torch.compile`` the UNet and the VAE encoder (a one-time compile, then faster steps)."""
    compile_mode: str | None = None
    """``torch.compile`` mode (None, ``default``, ``reduce-overhead``, ``max-autotune``)."""
    compile_backend: str = "inductor"
    """``torch.compile`` backend (``inductor``; ``eager`` / ``aot_eager`` only exercise the path)."""

    def __post_init__(self) -> None:
        self.crop_scale = tuple(float(v) for v in self.crop_scale)  # type: ignore[assignment]
        self.crop_ratio = tuple(float(v) for v in self.crop_ratio)  # type: ignore[assignment]
        self.validate()

    def validate(self, num_train_timesteps: int | None = None) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        top = num_train_timesteps if num_train_timesteps is not None else 10**9
        checks = [
            (math.isfinite(self.guidance_scale) and self.guidance_scale >= 0, "guidance_scale must be >= 0"),
            (0 <= self.t_min < self.t_max, f"need 0 <= t_min < t_max (got {self.t_min}, {self.t_max})"),
            (self.t_max <= top, f"t_max {self.t_max} exceeds the model's {top} training timesteps"),
            (self.weighting in WEIGHTINGS, f"weighting must be one of {', '.join(WEIGHTINGS)}"),
            (0 <= self.perspective < 1, "perspective must be in [0, 1)"),
            (len(self.crop_scale) == 2 and 0 < self.crop_scale[0] <= self.crop_scale[1] <= 1,
             "crop_scale must be (low, high) with 0 < low <= high <= 1"),
            (len(self.crop_ratio) == 2 and 0 < self.crop_ratio[0] <= self.crop_ratio[1], "crop_ratio must be (low, high) > 0"),
            (self.render_size is None or self.render_size >= 8, "render_size must be >= 8 (or None)"),
            (self.vae_chunk in VAE_CHUNK_MODES or (isinstance(self.vae_chunk, int) and not isinstance(self.vae_chunk, bool)
                                                   and self.vae_chunk >= 1), "vae_chunk must be 'auto', 'all' or an int >= 1"),
            (0 < self.memory_fraction <= 1, "memory_fraction must be in (0, 1]"),
            (self.unet_autocast in AUTOCASTS, f"unet_autocast must be one of {', '.join(AUTOCASTS)}"),
            (self.compile_mode in COMPILE_MODES, f"compile_mode must be one of {', '.join(str(m) for m in COMPILE_MODES)}"),
            (self.encode_chunk is None or self.encode_chunk >= 1, "encode_chunk must be >= 1 (or None)"),
            (self.posterior in ("sample", "mean"), "posterior must be 'sample' or 'mean'"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"guidance: {message}")


# ----------------------------------------------------------------------------------------------
# Pure functions


def sds_weight(alpha_bar: torch.Tensor, weighting: str = "1-alpha_bar") -> torch.Tensor:
    """``w(t)`` from ``alpha_bar = ᾱ_t`` (any shape, float); see :data:`WEIGHTINGS`."""
    if weighting == "1-alpha_bar":
        return 1.0 - alpha_bar
    if weighting == "sqrt(1-alpha_bar)":
        return (1.0 - alpha_bar).sqrt()
    if weighting == "uniform":
        return torch.ones_like(alpha_bar)
    raise ConfigError(f"guidance: weighting must be one of {', '.join(WEIGHTINGS)}")


def add_noise(latents: torch.Tensor, noise: torch.Tensor, alpha_bar: torch.Tensor) -> torch.Tensor:
    """``z_t = sqrt(ᾱ) z + sqrt(1 - ᾱ) ε`` (DDPM forward process); ``alpha_bar`` broadcasts."""
    return alpha_bar.sqrt() * latents + (1.0 - alpha_bar).sqrt() * noise


def epsilon_from_prediction(
    prediction: torch.Tensor, noisy: torch.Tensor, alpha_bar: torch.Tensor, prediction_type: str = "epsilon"
) -> torch.Tensor:
    """The noise estimate ``ε̂`` from a model output of ``prediction_type`` (see :data:`PREDICTION_TYPES`)."""
    if prediction_type == "epsilon":
        return prediction
    if prediction_type == "v_prediction":  # v = sqrt(ᾱ) ε - sqrt(1-ᾱ) z  =>  ε = sqrt(ᾱ) v + sqrt(1-ᾱ) z_t
        return alpha_bar.sqrt() * prediction + (1.0 - alpha_bar).sqrt() * noisy
    if prediction_type == "sample":
        return (noisy - alpha_bar.sqrt() * prediction) / (1.0 - alpha_bar).sqrt()
    raise ConfigError(f"unsupported scheduler prediction_type {prediction_type!r}")


def classifier_free_guidance(eps_uncond: torch.Tensor, eps_cond: torch.Tensor, scale: float) -> torch.Tensor:
    """``ε̂ = ε_u + s (ε_c - ε_u)``."""
    return eps_uncond + scale * (eps_cond - eps_uncond)


def sds_gradient(eps_hat: torch.Tensor, noise: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``w(t) (ε̂ - ε)`` in float32, non-finite entries set to 0 (LiveSketch does the same)."""
    grad = weight.float() * (eps_hat.float() - noise.float())
    return torch.nan_to_num(grad, nan=0.0, posinf=0.0, neginf=0.0)


def latent_surrogate(latents: torch.Tensor, gradient: torch.Tensor) -> torch.Tensor:
    """Scalar ``Σ latents * gradient`` whose gradient w.r.t. ``latents`` is exactly ``gradient``.

    Any tensor works in place of ``latents``: :meth:`SDSGuidance.guide` passes the augmented frames
    with the SDS gradient pulled back to them."""
    return (latents * gradient.detach()).sum()


def frames_to_video_latents(latents: torch.Tensor) -> torch.Tensor:
    """``(F, C, h, w)`` per-frame latents -> ``(1, C, F, h, w)`` as ``UNet3DConditionModel`` takes them."""
    return latents.permute(1, 0, 2, 3).unsqueeze(0)


def video_latents_to_frames(latents: torch.Tensor) -> torch.Tensor:
    """``(1, C, F, h, w)`` -> ``(F, C, h, w)`` (inverse of :func:`frames_to_video_latents`)."""
    return latents.squeeze(0).permute(1, 0, 2, 3)


def _rand(shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
    """``U[0, 1)`` float32 on the generator's device (CPU without one)."""
    device = generator.device if generator is not None else torch.device("cpu")
    return torch.rand(shape, generator=generator, device=device)


def _randn(shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
    device = generator.device if generator is not None else torch.device("cpu")
    return torch.randn(shape, generator=generator, device=device)


def _translation(dx: float, dy: float) -> torch.Tensor:
    return torch.tensor([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def sample_augmentation(
    height: int,
    width: int,
    size: int,
    *,
    perspective: float = 0.5,
    crop_scale: tuple[float, float] = (0.4, 1.0),
    crop_ratio: tuple[float, float] = (1.0, 1.0),
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Draw one random perspective distortion followed by a resized crop, as a ``(3, 3)`` homography.

    The matrix maps input pixels of a ``height x width`` frame to pixels of the ``size x size``
    output in kornia's convention (pixel centres at integers), for
    :func:`kornia.geometry.transform.warp_perspective`. Perspective: each corner moves inward by
    ``U[0, perspective * side / 2)`` along x and y. Crop: area fraction ``U[crop_scale]``, log
    aspect ratio ``U[log crop_ratio]``, position uniform inside the (distorted) frame, then
    resized to ``size``. Draws 12 uniforms from ``generator``. Returns float32 (CPU).
    """
    from kornia.geometry.transform import get_perspective_transform

    draws = _rand((12,), generator).double().cpu()
    corners = torch.tensor([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]], dtype=torch.float64)
    inward = torch.tensor([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]], dtype=torch.float64)
    reach = torch.tensor([perspective * width / 2, perspective * height / 2], dtype=torch.float64)
    moved = corners + inward * draws[:8].view(4, 2) * reach
    # Pixel-edge coordinates here (the frame spans [0, W] x [0, H]); converted below.
    persp = get_perspective_transform(corners[None], moved[None])[0].double()

    area = (crop_scale[0] + (crop_scale[1] - crop_scale[0]) * draws[8]) * width * height
    log_lo, log_hi = math.log(crop_ratio[0]), math.log(crop_ratio[1])
    ratio = torch.exp(log_lo + (log_hi - log_lo) * draws[9])
    crop_w = torch.clamp((area * ratio).sqrt(), max=width)
    crop_h = torch.clamp((area / ratio).sqrt(), max=height)
    x0 = (width - crop_w) * draws[10]
    y0 = (height - crop_h) * draws[11]
    scale_x, scale_y = float(size / crop_w), float(size / crop_h)
    crop = torch.tensor(
        [[scale_x, 0.0, -float(x0) * scale_x], [0.0, scale_y, -float(y0) * scale_y], [0.0, 0.0, 1.0]],
        dtype=torch.float64,
    )
    # Edge coordinates e relate to kornia's centre coordinates c by e = c + 0.5.
    matrix = _translation(-0.5, -0.5) @ crop @ persp @ _translation(0.5, 0.5)
    return (matrix / matrix[2, 2]).float()


def augment_frames(frames: torch.Tensor, matrix: torch.Tensor, size: int) -> torch.Tensor:
    """Warp every frame ``(F, 3, H, W)`` by the same homography ``matrix (3, 3)`` to ``(F, 3, size, size)``.

    Bilinear, white outside the frame; differentiable w.r.t. ``frames``.
    """
    from kornia.geometry.transform import warp_perspective

    count = frames.shape[0]
    batch = matrix.to(device=frames.device, dtype=frames.dtype).expand(count, 3, 3)
    white = torch.ones(frames.shape[1], device=frames.device, dtype=frames.dtype)
    return warp_perspective(frames, batch, (size, size), padding_mode="fill", fill_value=white, align_corners=True)


def resize_frames(frames: torch.Tensor, size: int) -> torch.Tensor:
    """``(F, 3, H, W)`` -> ``(F, 3, size, size)`` (bilinear, antialiased when shrinking); identity if equal."""
    if frames.shape[-2:] == (size, size):
        return frames
    return F.interpolate(frames, size=(size, size), mode="bilinear", align_corners=False, antialias=True)


def vae_scale_factor(vae: Any) -> int:
    """Pixels per latent cell of an ``AutoencoderKL``: 2^(number of blocks - 1) (8 for ModelScope)."""
    return 2 ** (len(vae.config.block_out_channels) - 1)


def native_frame_size(unet: Any, vae: Any) -> int | None:
    """The frame side (px) the UNet was built for: ``sample_size`` x VAE factor (None if unknown)."""
    sample = getattr(unet.config, "sample_size", None)
    if isinstance(sample, (list, tuple)):
        sample = sample[0]
    return int(sample) * vae_scale_factor(vae) if sample else None


def unet_autocast_dtype(setting: str, device: torch.device, weight_dtype: torch.dtype) -> torch.dtype | None:
    """The ``torch.autocast`` dtype of the UNet call for :attr:`GuidanceConfig.unet_autocast` (None = no autocast).

    ``auto``: bfloat16 on CUDA devices that support it when the weights are float32 (half-precision
    weights already compute in half precision; autocasting them would copy every weight per call).
    """
    if setting == "off":
        return None
    if setting == "bfloat16":
        return torch.bfloat16
    if setting == "float16":
        return torch.float16
    if setting != "auto":
        raise ConfigError(f"guidance: unet_autocast must be one of {', '.join(AUTOCASTS)}")
    if device.type == "cuda" and weight_dtype == torch.float32 and torch.cuda.is_bf16_supported():
        return torch.bfloat16
    return None


def use_sdpa_attention(module: Any) -> int:
    """Give every attention layer of a diffusers ``module`` PyTorch's fused
    ``scaled_dot_product_attention`` (``AttnProcessor2_0``) where it has the plain processor.

    Returns how many layers were switched (0 when they already use SDPA, diffusers' default, or
    the module has no attention processors). Custom processors are left alone.
    """
    processors = getattr(module, "attn_processors", None)
    if not processors:
        return 0
    from diffusers.models.attention_processor import AttnProcessor, AttnProcessor2_0

    plain = {name for name, processor in processors.items() if type(processor) is AttnProcessor}
    if not plain:
        return 0
    module.set_attn_processor({name: AttnProcessor2_0() if name in plain else processor for name, processor in processors.items()})
    return len(plain)


def prepare_for_speed(
    unet: Any, vae: Any, *, channels_last: bool = False, compile: bool = False, compile_mode: str | None = None,
    compile_backend: str = "inductor",
) -> None:
    """The accelerator paths of the frozen prior, applied in place: SDPA attention, channels-last conv
    weights (only 4-D parameters are converted; the UNet's temporal Conv3d keep theirs) and
    ``nn.Module.compile`` of the UNet and the VAE encoder (the modules keep their structure and
    state-dict keys). Idempotent: components shared by several runs are prepared once."""
    for module in (unet, vae):
        use_sdpa_attention(module)
        if channels_last:  # Module.to(memory_format=...) refuses the UNet's 5-D temporal convolutions
            for param in module.parameters():
                if param.dim() == 4:
                    param.data = param.data.contiguous(memory_format=torch.channels_last)
    if compile:
        kwargs = {"backend": compile_backend, **({"mode": compile_mode} if compile_mode else {})}
        for module in (unet, vae.encoder):
            if getattr(module, "_compiled_call_impl", None) is None:
                module.compile(**kwargs)


@torch.no_grad()
def encode_prompts(text_encoder: Any, tokenizer: Any, prompts: list[str], device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """CLIP text embeddings ``(len(prompts), L, D)`` (last hidden state, padded to ``model_max_length``)."""
    tokens = tokenizer(
        prompts, padding="max_length", max_length=tokenizer.model_max_length, truncation=True, return_tensors="pt"
    )
    kwargs = {}
    if getattr(text_encoder.config, "use_attention_mask", False):
        kwargs["attention_mask"] = tokens.attention_mask.to(device)
    encoder_device = next(text_encoder.parameters()).device
    hidden = text_encoder(tokens.input_ids.to(encoder_device), **kwargs)[0]
    return hidden.to(device=device, dtype=dtype)


# ----------------------------------------------------------------------------------------------
# The guidance component


@dataclass
class SDSDraws:
    """Every random quantity of one SDS step.

    ``augmentation``: ``(3, 3)`` homography or None; ``timestep``: ``(1,)`` long;
    ``posterior_noise``: ``(F, C, h, w)`` or None (posterior mean); ``noise``: ``(1, C, F, h, w)``.
    """

    augmentation: torch.Tensor | None
    timestep: torch.Tensor
    posterior_noise: torch.Tensor | None
    noise: torch.Tensor


class SDSGuidance:
    """SDS guidance from already-loaded text-to-video components (see module docstring).

    ``guidance(frames (F, 3, H, W) in [0, 1], step, *, guidance_scale=None, generator=None)``
    returns a :class:`GuidanceResult` whose ``loss`` has exactly the SDS gradient w.r.t. ``frames``
    and whose value equals ``terms["sds"]`` (mean ``(ε̂ - ε)²``); ``terms["t"]`` is the timestep
    and ``terms["sds_grad"]`` the RMS of ``w(t)(ε̂ - ε)``.

    The prompt embeddings are computed once; the text encoder is then released
    (``components.text_encoder`` is set to None) unless ``config.keep_text_encoder``.
    """

    def __init__(
        self,
        components: TextToVideoComponents,
        prompt: str,
        negative_prompt: str = "",
        config: GuidanceConfig | None = None,
    ) -> None:
        self.config = config if config is not None else GuidanceConfig()
        if components.text_encoder is None:
            raise ConfigError("the text encoder of these components was already released; load them again")
        self.unet = components.unet
        self.vae = components.vae
        self.scheduler = components.scheduler
        self.prompt = prompt
        self.negative_prompt = negative_prompt
        self.device = next(self.unet.parameters()).device
        self.dtype = next(self.unet.parameters()).dtype
        num_train = int(self.scheduler.config.num_train_timesteps)
        self.config.validate(num_train)
        self.prediction_type = getattr(self.scheduler.config, "prediction_type", "epsilon")
        if self.prediction_type not in PREDICTION_TYPES:
            raise ConfigError(f"unsupported scheduler prediction_type {self.prediction_type!r}")
        self.alphas_cumprod = self.scheduler.alphas_cumprod.to(device=self.device, dtype=torch.float32)
        self.scaling_factor = float(self.vae.config.scaling_factor)
        self.shift_factor = float(getattr(self.vae.config, "shift_factor", None) or 0.0)
        self.latent_channels = int(self.vae.config.latent_channels)
        self.latent_factor = vae_scale_factor(self.vae)
        self.frame_size = self.config.render_size or native_frame_size(self.unet, self.vae)
        self.model = components.describe()
        # [unconditional, conditional]: the order of the classifier-free guidance batch.
        self.text_embeddings = encode_prompts(
            components.text_encoder, components.tokenizer, [negative_prompt, prompt], self.device, self.dtype
        )
        if not self.config.keep_text_encoder:
            components.text_encoder = None
            gc.collect()
            if self.device.type == "cuda":
                torch.cuda.empty_cache()
        # ---- the fast paths of an accelerator (each also runs on a CPU)
        self._chunk_plan: dict[tuple[int, int], int | None] = {}
        self.notes: list[str] = []
        """Things the guidance changed on its own during the run (an out-of-memory fallback)."""
        self.autocast_dtype = unet_autocast_dtype(self.config.unet_autocast, self.device, self.dtype)
        self.channels_last = self.config.channels_last if self.config.channels_last is not None else self.device.type == "cuda"
        prepare_for_speed(
            self.unet, self.vae, channels_last=self.channels_last, compile=self.config.compile,
            compile_mode=self.config.compile_mode, compile_backend=self.config.compile_backend,
        )

    @classmethod
    def from_pretrained(
        cls,
        model: str | os.PathLike = DEFAULT_TEXT_TO_VIDEO,
        prompt: str = "",
        device: str | torch.device = "auto",
        dtype: str | torch.dtype | None = None,
        revision: str | None = None,
        config: GuidanceConfig | None = None,
        *,
        negative_prompt: str = "",
        variant: str | None = "auto",
        local_files_only: bool | None = None,
    ) -> "SDSGuidance":
        """Load the components through :func:`~sketchmotion.pretrained.load_text_to_video` and build the guidance."""
        components = load_text_to_video(
            model, device, dtype, revision, variant=variant, local_files_only=local_files_only
        )
        return cls(components, prompt, negative_prompt=negative_prompt, config=config)

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary for run folders: model ids/versions, prompts, frame size, config."""
        return {
            **self.model,
            "prompt": self.prompt,
            "negative_prompt": self.negative_prompt,
            "frame_size": self.frame_size,
            "prediction_type": self.prediction_type,
            "config": dataclasses.asdict(self.config),
        }

    # ---- random draws

    def _size_for(self, frames: torch.Tensor) -> int:
        if self.frame_size is not None:
            return int(self.frame_size)
        if frames.shape[-1] != frames.shape[-2]:
            raise InputError(f"frames must be square without a render_size, got {tuple(frames.shape[-2:])}")
        return int(frames.shape[-1])

    def sample_draws(self, frames: torch.Tensor, generator: torch.Generator | None = None) -> SDSDraws:
        """Draw augmentation, timestep, posterior noise and noise for ``frames (F, 3, H, W)``, in that order."""
        count, _, height, width = frames.shape
        size = self._size_for(frames)
        cfg = self.config
        augmentation = None
        if cfg.augment:
            augmentation = sample_augmentation(
                height, width, size, perspective=cfg.perspective, crop_scale=cfg.crop_scale,
                crop_ratio=cfg.crop_ratio, generator=generator,
            )
        device = generator.device if generator is not None else torch.device("cpu")
        timestep = torch.randint(cfg.t_min, cfg.t_max, (1,), generator=generator, device=device).cpu()
        latent = size // self.latent_factor
        shape = (count, self.latent_channels, latent, latent)
        posterior = _randn(shape, generator).cpu() if cfg.posterior == "sample" else None
        noise = _randn((1, self.latent_channels, count, latent, latent), generator).cpu()
        return SDSDraws(augmentation, timestep, posterior, noise)

    # ---- pieces of a step

    def prepare_frames(self, frames: torch.Tensor, draws: SDSDraws) -> torch.Tensor:
        """Augment (or only resize) ``frames`` to ``(F, 3, S, S)`` float32, differentiably."""
        size = self._size_for(frames)
        frames = frames.to(device=self.device, dtype=torch.float32)
        if draws.augmentation is not None:
            return augment_frames(frames, draws.augmentation, size)
        return resize_frames(frames, size)

    def encode(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> torch.Tensor:
        """Scaled latents ``(n, C, h, w)`` float32 of frames ``(n, 3, S, S)`` in [0, 1].

        ``(mean + std * posterior_noise - shift) * scaling_factor`` (the mean without noise);
        differentiable when gradients are enabled.
        """
        pixels = (frames * 2.0 - 1.0).to(self.vae.dtype)
        if self.channels_last:
            pixels = pixels.contiguous(memory_format=torch.channels_last)
        dist = self.vae.encode(pixels).latent_dist
        latents = dist.mean.float()
        if posterior_noise is not None:
            latents = latents + dist.std.float() * posterior_noise.to(latents.device)
        return (latents - self.shift_factor) * self.scaling_factor

    @torch.no_grad()
    def predict_noise_branches(self, noisy: torch.Tensor, timestep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(ε_u, ε_c)``, each ``(1, C, F, h, w)`` float32: the unconditional and conditional noise
        estimates of ONE UNet call on the batch ``[noisy, noisy]`` at ``timestep (1,)``.

        Every guidance scale is formed from this pair (:func:`classifier_free_guidance`). The call
        runs under ``torch.autocast`` when :attr:`autocast_dtype` is set.
        """
        doubled = torch.cat([noisy, noisy])
        t = timestep.to(self.device)
        with torch.autocast(self.device.type, dtype=self.autocast_dtype or torch.float32, enabled=self.autocast_dtype is not None):
            out = self.unet(doubled.to(self.dtype), t, encoder_hidden_states=self.text_embeddings).sample
        alpha_bar = self.alphas_cumprod[t].view(-1, 1, 1, 1, 1)
        eps = epsilon_from_prediction(out.float(), doubled.float(), alpha_bar, self.prediction_type)
        eps_uncond, eps_cond = eps.chunk(2)
        return eps_uncond, eps_cond

    @torch.no_grad()
    def predict_noise(self, noisy: torch.Tensor, timestep: torch.Tensor, guidance_scale: float) -> torch.Tensor:
        """Guided noise estimate ``ε̂ (1, C, F, h, w)`` float32 for noisy latents at ``timestep (1,)``."""
        eps_uncond, eps_cond = self.predict_noise_branches(noisy, timestep)
        return classifier_free_guidance(eps_uncond, eps_cond, guidance_scale)

    @torch.no_grad()
    def latent_gradient(
        self, latents: torch.Tensor, timestep: torch.Tensor, noise: torch.Tensor, guidance_scale: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(w(t)(ε̂ - ε), ε̂)``, both ``(1, C, F, h, w)`` float32, for video latents ``(1, C, F, h, w)``."""
        (gradient, eps_hat), = self.latent_gradients(latents, timestep, noise, [guidance_scale])
        return gradient, eps_hat

    @torch.no_grad()
    def latent_gradients(
        self, latents: torch.Tensor, timestep: torch.Tensor, noise: torch.Tensor, guidance_scales: Sequence[float]
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(w(t)(ε̂_s - ε), ε̂_s) for s in guidance_scales]`` from ONE UNet call (shapes as
        :meth:`latent_gradient`)."""
        noise = noise.to(self.device)
        alpha_bar = self.alphas_cumprod[timestep.to(self.device)].view(-1, 1, 1, 1, 1)
        noisy = add_noise(latents.float(), noise, alpha_bar)
        eps_uncond, eps_cond = self.predict_noise_branches(noisy, timestep)
        weight = sds_weight(alpha_bar, self.config.weighting)
        pairs = []
        for scale in guidance_scales:
            eps_hat = classifier_free_guidance(eps_uncond, eps_cond, float(scale))
            pairs.append((sds_gradient(eps_hat, noise, weight), eps_hat))
        return pairs

    def _encode_no_grad(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> torch.Tensor:
        chunk = self.config.encode_chunk or frames.shape[0]
        with torch.no_grad():
            # Chunks of frames only bound memory; each frame is encoded independently.
            return torch.cat([
                self.encode(frames[start:start + chunk], None if posterior_noise is None else posterior_noise[start:start + chunk])
                for start in range(0, frames.shape[0], chunk)
            ])

    def _encoder_graph(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(leaf, latents)``: frames ``(n, 3, S, S)`` as a fresh leaf and their latents WITH the graph."""
        leaf = frames.detach().requires_grad_(True)
        with torch.enable_grad():
            return leaf, self.encode(leaf, posterior_noise)

    def frame_gradients(
        self,
        frames: torch.Tensor,
        posterior_noise: torch.Tensor | None,
        latent_gradients: Sequence[torch.Tensor],
        chunk: int | None,
        graph: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> list[torch.Tensor]:
        """``[d(Σ encode(frames) * g) / d frames for g in latent_gradients]``, each ``(F, 3, S, S)``.

        ``frames``: ``(F, 3, S, S)`` (detached); each ``g``: ``(F, C, h, w)``. All gradients are
        vector-Jacobian products of ONE encoder graph: ``graph`` (from the one-graph encode) when
        given, else the frames are re-encoded ``chunk`` at a time with gradient and each chunk's
        graph is freed before the next is built, so memory holds one chunk's activations.
        """
        count = len(latent_gradients)
        if graph is not None:
            leaf, latents = graph
            return [
                torch.autograd.grad(latents, leaf, grad_outputs=g.to(latents.dtype), retain_graph=index < count - 1)[0]
                for index, g in enumerate(latent_gradients)
            ]
        grads = [torch.empty_like(frames) for _ in range(count)]
        chunk = chunk or frames.shape[0]
        # A loop over chunks (not over single frames): it is what bounds the VAE's backward memory.
        for start in range(0, frames.shape[0], chunk):
            stop = min(start + chunk, frames.shape[0])
            leaf, latents = self._encoder_graph(frames[start:stop], None if posterior_noise is None else posterior_noise[start:stop])
            for index, g in enumerate(latent_gradients):
                grads[index][start:stop] = torch.autograd.grad(
                    latents, leaf, grad_outputs=g[start:stop].to(latents.dtype), retain_graph=index < count - 1
                )[0]
        return grads

    def frame_gradient(
        self, frames: torch.Tensor, posterior_noise: torch.Tensor | None, latent_gradient: torch.Tensor
    ) -> torch.Tensor:
        """:meth:`frame_gradients` of one latent gradient, re-encoding in chunks of ``vae_chunk``
        (all frames at once unless it is an int)."""
        chunk = self.config.vae_chunk if isinstance(self.config.vae_chunk, int) else None
        return self.frame_gradients(frames, posterior_noise, [latent_gradient], chunk)[0]

    # ---- memory plan of the encoder graph

    def vae_chunk_for(self, num_frames: int, size: int) -> int | None:
        """The encoder-graph plan for ``num_frames`` frames of ``size`` px: None = one graph, else
        the frames per re-encoded chunk (see :attr:`GuidanceConfig.vae_chunk`)."""
        setting = self.config.vae_chunk
        if setting == "all":
            return None
        if not isinstance(setting, str):
            return int(setting)
        key = (num_frames, size)
        if key not in self._chunk_plan:
            from ..cost.memory import available_memory, choose_vae_chunk, encoder_graph_bytes

            available = available_memory(self.device)
            if available is None:
                self._chunk_plan[key] = None
            else:
                per_frame = encoder_graph_bytes(self.vae, 1, size, self.vae.dtype)
                self._chunk_plan[key] = choose_vae_chunk(num_frames, per_frame, available, self.config.memory_fraction)
        return self._chunk_plan[key]

    def _chunks_after_out_of_memory(self, num_frames: int, size: int) -> int:
        """After the one-graph pass ran out of memory: plan chunks from the memory now free (min 1)."""
        gc.collect()
        if self.device.type == "cuda":
            torch.cuda.empty_cache()
        from ..cost.memory import available_memory, choose_vae_chunk, encoder_graph_bytes

        available = available_memory(self.device) or 0
        per_frame = encoder_graph_bytes(self.vae, 1, size, self.vae.dtype)
        chunk = choose_vae_chunk(num_frames, per_frame, available, self.config.memory_fraction)
        chunk = max(1, min(num_frames - 1, chunk if chunk is not None else num_frames // 2))
        self._chunk_plan[(num_frames, size)] = chunk
        self.notes.append(f"the VAE graph of {num_frames} frames did not fit in memory; re-encoding {chunk} at a time")
        return chunk

    # ---- a step

    def guide(self, frames: torch.Tensor, draws: SDSDraws, guidance_scale: float | None = None) -> GuidanceResult:
        """One SDS step with given random ``draws`` (see :meth:`sample_draws`)."""
        scale = self.config.guidance_scale if guidance_scale is None else float(guidance_scale)
        return self.guide_scales(frames, draws, [scale])[0]

    def guide_scales(self, frames: torch.Tensor, draws: SDSDraws, guidance_scales: Sequence[float]) -> list[GuidanceResult]:
        """One SDS step at several guidance scales: ONE augmentation, encode and guided UNet call;
        then one vector-Jacobian product of the encoder graph per scale.

        Returns one :class:`GuidanceResult` per scale, each exactly what :meth:`guide` returns at
        that scale with the same ``draws`` (LiveSketch's local pass at 30 and global pass at 40
        from a single UNet call: the ``fused`` passes of the optimiser).
        """
        if frames.dim() != 4 or frames.shape[1] != 3 or frames.shape[0] < 1:
            raise InputError(f"frames must be (F, 3, H, W) with F >= 1, got {tuple(frames.shape)}")
        if not guidance_scales:
            raise ConfigError("guide_scales needs at least one guidance scale")
        augmented = self.prepare_frames(frames, draws)
        wants_grad = augmented.requires_grad and torch.is_grad_enabled()
        count, size = augmented.shape[0], augmented.shape[-1]
        chunk = self.vae_chunk_for(count, size) if wants_grad else None
        if wants_grad and chunk is None:
            try:
                return self._step(augmented, draws, guidance_scales, wants_grad, chunk=None)
            except torch.OutOfMemoryError:
                pass  # leave the handler first, so the failed attempt's tensors can be freed
            chunk = self._chunks_after_out_of_memory(count, size)
        return self._step(augmented, draws, guidance_scales, wants_grad, chunk)

    def _step(
        self, augmented: torch.Tensor, draws: SDSDraws, guidance_scales: Sequence[float], wants_grad: bool, chunk: int | None
    ) -> list[GuidanceResult]:
        pixels = augmented.detach()
        posterior = None if draws.posterior_noise is None else draws.posterior_noise.to(self.device)
        graph = self._encoder_graph(pixels, posterior) if wants_grad and chunk is None else None
        latents = graph[1].detach() if graph is not None else self._encode_no_grad(pixels, posterior)
        pairs = self.latent_gradients(frames_to_video_latents(latents), draws.timestep, draws.noise, guidance_scales)
        noise = draws.noise.to(self.device)
        residuals, all_terms = [], []
        for gradient, eps_hat in pairs:
            residual = (eps_hat - noise).pow(2).mean()
            residuals.append(residual)
            all_terms.append({
                "sds": float(residual),
                "t": float(draws.timestep[0]),
                "sds_grad": float(gradient.pow(2).mean().sqrt()),
            })
        if not wants_grad:
            return [GuidanceResult(loss=residual.detach(), terms=terms) for residual, terms in zip(residuals, all_terms)]
        pixel_grads = self.frame_gradients(
            pixels, posterior, [video_latents_to_frames(gradient) for gradient, _ in pairs], chunk, graph=graph
        )
        del graph
        results = []
        for pixel_grad, residual, terms in zip(pixel_grads, residuals, all_terms):
            surrogate = latent_surrogate(augmented, pixel_grad)
            # Value = the monitoring residual; gradient = exactly the SDS gradient w.r.t. the frames.
            results.append(GuidanceResult(loss=surrogate - surrogate.detach() + residual.detach(), terms=terms))
        return results

    def at_scales(
        self, frames: torch.Tensor, step: int, guidance_scales: Sequence[float], *, generator: torch.Generator | None = None
    ) -> list[GuidanceResult]:
        """:meth:`guide_scales` with draws from ``generator`` (one set of draws for every scale)."""
        return self.guide_scales(frames, self.sample_draws(frames, generator), guidance_scales)

    def __call__(
        self,
        frames: torch.Tensor,
        step: int,
        *,
        guidance_scale: float | None = None,
        generator: torch.Generator | None = None,
    ) -> GuidanceResult:
        """SDS on ``frames (F, 3, H, W)`` in [0, 1]; ``step`` is unused by plain SDS (kept for schedules)."""
        return self.guide(frames, self.sample_draws(frames, generator), guidance_scale)
