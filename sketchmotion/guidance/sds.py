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

Memory: the frames are encoded without gradient for step 2; for the backward pass they are
re-encoded ``vae_chunk`` frames at a time WITH gradient (same posterior noise), ``g`` is pushed
through each chunk and freed, which yields ``dL/d(augmented frames)`` exactly as one big graph
would (the real VAE needs ~0.85 GB per frame in one graph). The returned loss is the surrogate
``Σ augmented * grad`` (whose gradient w.r.t. the frames is exactly the SDS gradient) shifted so
its VALUE is the monitoring term ``sds``; a non-finite UNet output therefore shows in the value.

All random draws (augmentation, timestep, posterior noise, noise) come from one
:class:`SDSDraws`, drawn from the caller's ``torch.Generator`` in a fixed order.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from ..errors import ConfigError, InputError
from ..pretrained import DEFAULT_TEXT_TO_VIDEO, TextToVideoComponents, load_text_to_video
from .base import GuidanceResult

WEIGHTINGS = ("1-alpha_bar", "sqrt(1-alpha_bar)", "uniform")
"""``w(t)`` choices: ``1-alpha_bar`` = σ_t² (DreamFusion, LiveSketch); ``sqrt(1-alpha_bar)`` = σ_t
(weaker damping of low-noise steps); ``uniform`` = 1."""

PREDICTION_TYPES = ("epsilon", "v_prediction", "sample")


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
    vae_chunk: int = 4
    """Frames re-encoded with gradient at once for the backward pass (memory vs. speed)."""
    encode_chunk: int | None = None
    """Frames encoded at once in the no-gradient pass (None = all)."""
    posterior: str = "sample"
    """``sample``: latents are a draw from the VAE posterior (LiveSketch); ``mean``: its mean."""
    keep_text_encoder: bool = False
    """Keep the text encoder after the prompt embeddings are computed (default: release it)."""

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
            (self.vae_chunk >= 1, "vae_chunk must be >= 1"),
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
        dist = self.vae.encode((frames * 2.0 - 1.0).to(self.vae.dtype)).latent_dist
        latents = dist.mean.float()
        if posterior_noise is not None:
            latents = latents + dist.std.float() * posterior_noise.to(latents.device)
        return (latents - self.shift_factor) * self.scaling_factor

    @torch.no_grad()
    def predict_noise(self, noisy: torch.Tensor, timestep: torch.Tensor, guidance_scale: float) -> torch.Tensor:
        """Guided noise estimate ``ε̂ (1, C, F, h, w)`` float32 for noisy latents at ``timestep (1,)``."""
        model_in = torch.cat([noisy, noisy]).to(self.dtype)
        t = timestep.to(self.device)
        out = self.unet(model_in, t, encoder_hidden_states=self.text_embeddings).sample.float()
        alpha_bar = self.alphas_cumprod[t].view(-1, 1, 1, 1, 1)
        eps = epsilon_from_prediction(out, torch.cat([noisy, noisy]), alpha_bar, self.prediction_type)
        eps_uncond, eps_cond = eps.chunk(2)
        return classifier_free_guidance(eps_uncond, eps_cond, guidance_scale)

    @torch.no_grad()
    def latent_gradient(
        self, latents: torch.Tensor, timestep: torch.Tensor, noise: torch.Tensor, guidance_scale: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(w(t)(ε̂ - ε), ε̂)``, both ``(1, C, F, h, w)`` float32, for video latents ``(1, C, F, h, w)``."""
        noise = noise.to(self.device)
        alpha_bar = self.alphas_cumprod[timestep.to(self.device)].view(-1, 1, 1, 1, 1)
        noisy = add_noise(latents.float(), noise, alpha_bar)
        eps_hat = self.predict_noise(noisy, timestep, guidance_scale)
        weight = sds_weight(alpha_bar, self.config.weighting)
        return sds_gradient(eps_hat, noise, weight), eps_hat

    def _encode_no_grad(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> torch.Tensor:
        chunk = self.config.encode_chunk or frames.shape[0]
        with torch.no_grad():
            # Chunks of frames only bound memory; each frame is encoded independently.
            return torch.cat([
                self.encode(frames[start:start + chunk], None if posterior_noise is None else posterior_noise[start:start + chunk])
                for start in range(0, frames.shape[0], chunk)
            ])

    def frame_gradient(
        self, frames: torch.Tensor, posterior_noise: torch.Tensor | None, latent_gradient: torch.Tensor
    ) -> torch.Tensor:
        """``d(Σ encode(frames) * latent_gradient) / d frames``, re-encoding ``vae_chunk`` frames at a time.

        ``frames``: ``(F, 3, S, S)`` (detached), ``latent_gradient``: ``(F, C, h, w)``. Each chunk's
        graph is freed before the next is built, so memory holds one chunk's activations.
        """
        grad = torch.empty_like(frames)
        chunk = self.config.vae_chunk
        # A loop over chunks (not over single frames): it is what bounds the VAE's backward memory.
        for start in range(0, frames.shape[0], chunk):
            stop = min(start + chunk, frames.shape[0])
            leaf = frames[start:stop].detach().requires_grad_(True)
            with torch.enable_grad():
                latents = self.encode(leaf, None if posterior_noise is None else posterior_noise[start:stop])
                torch.autograd.backward(latents, grad_tensors=latent_gradient[start:stop].to(latents.dtype))
            grad[start:stop] = leaf.grad
        return grad

    # ---- a step

    def guide(self, frames: torch.Tensor, draws: SDSDraws, guidance_scale: float | None = None) -> GuidanceResult:
        """One SDS step with given random ``draws`` (see :meth:`sample_draws`)."""
        if frames.dim() != 4 or frames.shape[1] != 3 or frames.shape[0] < 1:
            raise InputError(f"frames must be (F, 3, H, W) with F >= 1, got {tuple(frames.shape)}")
        scale = self.config.guidance_scale if guidance_scale is None else float(guidance_scale)
        augmented = self.prepare_frames(frames, draws)
        pixels = augmented.detach()
        posterior = None if draws.posterior_noise is None else draws.posterior_noise.to(self.device)
        latents = self._encode_no_grad(pixels, posterior)
        gradient, eps_hat = self.latent_gradient(frames_to_video_latents(latents), draws.timestep, draws.noise, scale)
        residual = (eps_hat - draws.noise.to(self.device)).pow(2).mean()
        terms = {
            "sds": float(residual),
            "t": float(draws.timestep[0]),
            "sds_grad": float(gradient.pow(2).mean().sqrt()),
        }
        if not (augmented.requires_grad and torch.is_grad_enabled()):
            return GuidanceResult(loss=residual.detach(), terms=terms)
        pixel_grad = self.frame_gradient(pixels, posterior, video_latents_to_frames(gradient))
        surrogate = latent_surrogate(augmented, pixel_grad)
        # Value = the monitoring residual; gradient = exactly the SDS gradient w.r.t. the frames.
        loss = surrogate - surrogate.detach() + residual.detach()
        return GuidanceResult(loss=loss, terms=terms)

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
