"""The text-to-video prior as SDS and the generator see it: :class:`VideoPrior`, one per family.

What SDS needs of a model, and nothing more (shapes for a clip of ``F`` frames of ``H x W`` px):

* text conditioning: :meth:`VideoPrior.encode_prompts` (embeddings once per prompt);
* :meth:`VideoPrior.encode`: frames ``(F, 3, H, W)`` in [0, 1] -> latents, differentiable, in the
  prior's own layout (per frame ``(F, C, h, w)``, or the whole clip ``(1, C, f, h, w)`` for a
  causal video VAE); :meth:`~VideoPrior.to_video` gives the denoiser's ``(1, C, f, h, w)``;
* the noise process: :meth:`~VideoPrior.add_noise` at an integer timestep ``t`` in
  ``[0, num_train_timesteps)``, and the model's prediction turned into the SDS direction
  (:meth:`~VideoPrior.directions`, which also gives the weight ``w(t)``).

Two noise processes:

* **DDPM** (:class:`DiffusionVideoPrior`: ``modelscope``, ``animatediff``):
  ``z_t = sqrt(ᾱ_t) z + sqrt(1 - ᾱ_t) ε``; the prediction (ε, v or x0) is turned into ``ε̂``,
  classifier-free guidance ``ε̂ = ε_u + s (ε_c - ε_u)``, direction ``w(t) (ε̂ - ε)`` (LiveSketch).
* **Flow matching** (:class:`FlowVideoPrior`: ``wan``): ``τ = t / T``, ``z_τ = (1 - τ) z + τ ε``;
  the model predicts the velocity ``v ≈ ε - z``; guidance on v, ``v̂ = v_u + s (v_c - v_u)``;
  direction ``w(τ) (v̂ - (ε - z))``. The weight follows the equivalence of the ε and v targets
  under Gaussian paths (Zhou et al. 2025, "Score Distillation of Flow Matching Models",
  arXiv:2509.25127): since ``ε = z_τ + (1 - τ) v``, ``ε̂ - ε = (1 - τ)(v̂ - v)``, so
  ``w(τ) = (1 - τ) w_DDPM(ᾱ(τ))`` with the variance-preserving ``ᾱ(τ) = (1-τ)² / ((1-τ)² + τ²)``
  makes the flow direction exactly LiveSketch's SDS direction of the equivalent ε-model (and the
  same :data:`WEIGHTINGS` names mean the same thing for both processes).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Sequence

import torch
import torch.nn.functional as F

from ..errors import ConfigError, InputError

WEIGHTINGS = ("1-alpha_bar", "sqrt(1-alpha_bar)", "uniform")
"""``w(t)`` choices: ``1-alpha_bar`` = σ_t² (DreamFusion, LiveSketch); ``sqrt(1-alpha_bar)`` = σ_t
(weaker damping of low-noise steps); ``uniform`` = 1."""

PREDICTION_TYPES = ("epsilon", "v_prediction", "sample")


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


def frames_to_video_latents(latents: torch.Tensor) -> torch.Tensor:
    """``(F, C, h, w)`` per-frame latents -> ``(1, C, F, h, w)`` as ``UNet3DConditionModel`` takes them."""
    return latents.permute(1, 0, 2, 3).unsqueeze(0)


def video_latents_to_frames(latents: torch.Tensor) -> torch.Tensor:
    """``(1, C, F, h, w)`` -> ``(F, C, h, w)`` (inverse of :func:`frames_to_video_latents`)."""
    return latents.squeeze(0).permute(1, 0, 2, 3)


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




def flow_alpha_bar(tau: torch.Tensor) -> torch.Tensor:
    """The variance-preserving ``ᾱ`` of the flow path ``z_τ = (1 - τ) z + τ ε``: ``(1-τ)² / ((1-τ)² + τ²)``."""
    keep = (1.0 - tau).pow(2)
    return keep / (keep + tau.pow(2))


def flow_weight(tau: torch.Tensor, weighting: str = "1-alpha_bar") -> torch.Tensor:
    """``w(τ)`` of the flow direction ``w(τ)(v̂ - (ε - z))``: ``(1 - τ) w_DDPM(ᾱ(τ))`` (module docstring)."""
    return (1.0 - tau) * sds_weight(flow_alpha_bar(tau), weighting)


def letterbox_padding(height: int, width: int, out_height: int, out_width: int) -> tuple[int, int, int, int]:
    """``(left, right, top, bottom)`` px of white that give a ``height x width`` frame the aspect
    ``out_width / out_height`` (the longer side padded, never cropped); zeros when it already has it."""
    target = out_width / out_height
    if abs(width / height - target) < 1e-6:
        return (0, 0, 0, 0)
    if target > width / height:
        pad = round(height * target) - width
        return (pad // 2, pad - pad // 2, 0, 0)
    pad = round(width / target) - height
    return (0, 0, pad // 2, pad - pad // 2)


def letterbox(frames: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Frames ``(F, 3, S, S)`` centred on white so they have the aspect ``width / height``
    (:func:`letterbox_padding`); the caller resizes to ``(height, width)``. Identity when the aspect matches."""
    padding = letterbox_padding(frames.shape[-2], frames.shape[-1], height, width)
    return frames if not any(padding) else F.pad(frames, padding, value=1.0)


def unletterbox(frames: torch.Tensor) -> torch.Tensor:
    """The centred square ``(F, 3, m, m)`` (``m`` = the shorter side) of letter-boxed frames ``(F, 3, H, W)``."""
    height, width = frames.shape[-2:]
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    return frames[..., top:top + side, left:left + side]


def _config_size(value: Any) -> tuple[int, int] | None:
    if value is None:
        return None
    if isinstance(value, (list, tuple)):
        return int(value[0]), int(value[-1])
    return int(value), int(value)


class VideoPrior(ABC):
    """A loaded text-to-video model as SDS needs it (module docstring); built by :func:`video_prior`.

    Subclasses fix the noise process; this base holds the per-frame VAE (``AutoencoderKL``) and
    the CLIP text path that ModelScope and AnimateDiff share.
    """

    family = "modelscope"
    flow = False
    frame_independent = True
    """Whether each frame is encoded alone (so the encoder's graph may be re-built in chunks of frames)."""

    def __init__(self, components: Any) -> None:
        self.unet, self.vae, self.scheduler = components.unet, components.vae, components.scheduler
        self.device = next(self.unet.parameters()).device
        self.dtype = next(self.unet.parameters()).dtype
        self.num_train_timesteps = int(self.scheduler.config.num_train_timesteps)
        self.scaling_factor = float(getattr(self.vae.config, "scaling_factor", None) or 1.0)
        self.shift_factor = float(getattr(self.vae.config, "shift_factor", None) or 0.0)
        vae_config = self.vae.config
        self.latent_channels = int(getattr(vae_config, "latent_channels", None) or vae_config.z_dim)
        self.spatial_factor = int(getattr(vae_config, "scale_factor_spatial", None) or vae_scale_factor(self.vae))
        self.temporal_factor = 1
        self.max_frames: int | None = None
        self.native_size = self._native_size(components)
        """``(height, width)`` px of the frames the model was trained on (None = unknown)."""

    def _native_size(self, components: Any) -> tuple[int, int] | None:
        from ..pretrained.families import native_clip

        known = native_clip(getattr(components, "model_id", ""))
        if known:
            return known[1], known[2]
        recorded = (getattr(components, "defaults", None) or {}).get("frame_size")
        if recorded:
            return _config_size(recorded)
        sample = _config_size(getattr(self.unet.config, "sample_size", None))
        if sample:
            return sample[0] * self.spatial_factor, sample[1] * self.spatial_factor
        size = (getattr(components, "defaults", None) or {}).get("size")
        return _config_size(size)

    # ---- text

    def encode_prompts(self, text_encoder: Any, tokenizer: Any, prompts: list[str]) -> torch.Tensor:
        """Text embeddings ``(len(prompts), L, D)`` in the denoiser's dtype, on its device."""
        return encode_prompts(text_encoder, tokenizer, prompts, self.device, self.dtype)

    # ---- frames and latents

    def check_frames(self, num_frames: int) -> None:
        """Raise a one-line :class:`InputError` naming the nearest valid counts when the model cannot take ``num_frames``."""
        from ..pretrained.families import check_frame_count

        check_frame_count(self.family, num_frames, self.max_frames)

    def check_size(self, height: int, width: int) -> None:
        """Raise :class:`InputError` when frames of ``height x width`` px do not map onto whole latents."""
        step = self.spatial_factor * self.patch
        if height % step or width % step:
            raise InputError(
                f"frames of {width}x{height} px: this {self.family} model needs sides that are multiples of {step} px"
            )

    patch = 1
    """Latent cells per token side of the denoiser (Wan's transformer patches 2 x 2)."""

    def latent_frames(self, num_frames: int) -> int:
        """Latent frames of a clip of ``num_frames`` frames."""
        return num_frames

    def posterior_shape(self, num_frames: int, height: int, width: int) -> tuple[int, ...]:
        """Shape of the VAE posterior noise of one encode (the layout of :meth:`encode`)."""
        return (num_frames, self.latent_channels, height // self.spatial_factor, width // self.spatial_factor)

    def noise_shape(self, num_frames: int, height: int, width: int) -> tuple[int, ...]:
        """Shape ``(1, C, f, h, w)`` of the diffusion noise of one step."""
        return (1, self.latent_channels, self.latent_frames(num_frames), height // self.spatial_factor,
                width // self.spatial_factor)

    def encode(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None, channels_last: bool = False) -> torch.Tensor:
        """Scaled latents ``(n, C, h, w)`` float32 of frames ``(n, 3, H, W)`` in [0, 1]:
        ``(mean + std * posterior_noise - shift) * scaling_factor`` (the mean without noise);
        differentiable when gradients are enabled."""
        pixels = (frames * 2.0 - 1.0).to(self.vae.dtype)
        if channels_last:
            pixels = pixels.contiguous(memory_format=torch.channels_last)
        dist = self.vae.encode(pixels).latent_dist
        latents = dist.mean.float()
        if posterior_noise is not None:
            latents = latents + dist.std.float() * posterior_noise.to(latents.device)
        return (latents - self.shift_factor) * self.scaling_factor

    def to_video(self, latents: torch.Tensor) -> torch.Tensor:
        """:meth:`encode`'s layout -> the denoiser's ``(1, C, f, h, w)``."""
        return frames_to_video_latents(latents)

    def from_video(self, latents: torch.Tensor) -> torch.Tensor:
        """``(1, C, f, h, w)`` -> :meth:`encode`'s layout (inverse of :meth:`to_video`)."""
        return video_latents_to_frames(latents)

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """Video latents ``(1, C, f, h, w)`` -> frames ``(F, 3, H, W)`` float32 in [0, 1]."""
        frames = video_latents_to_frames(latents) / self.scaling_factor + self.shift_factor
        decoded = self.vae.decode(frames.to(self.vae.dtype)).sample.float()
        return ((decoded + 1.0) / 2.0).clamp(0.0, 1.0)

    # ---- the noise process

    @abstractmethod
    def add_noise(self, latents: torch.Tensor, noise: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        """Noisy latents at the integer ``timestep (1,)`` (the family's noise process: DDPM or flow)."""

    def call_denoiser(self, noisy: torch.Tensor, timestep: torch.Tensor, embeddings: torch.Tensor) -> torch.Tensor:
        """The denoiser's raw output ``(B, C, f, h, w)`` on ``noisy (B, C, f, h, w)`` at ``timestep (1,)``."""
        return self.unet(noisy.to(self.dtype), timestep.to(self.device), encoder_hidden_states=embeddings).sample

    def predict_branches(
        self, noisy: torch.Tensor, timestep: torch.Tensor, embeddings: torch.Tensor, autocast_dtype: torch.dtype | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(unconditional, conditional)`` predictions, each ``(1, C, f, h, w)`` float32, in the
        parameterisation the direction uses (ε for DDPM, v for flow), from ONE denoiser call on the
        batch ``[noisy, noisy]`` with ``embeddings (2, L, D)`` ordered [negative, prompt]."""
        doubled = torch.cat([noisy, noisy])
        with torch.autocast(self.device.type, dtype=autocast_dtype or torch.float32, enabled=autocast_dtype is not None):
            out = self.call_denoiser(doubled, timestep, embeddings)
        return self.to_target_space(out.float(), doubled.float(), timestep).chunk(2)

    def to_target_space(self, out: torch.Tensor, noisy: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        """The raw output in the direction's parameterisation (identity unless overridden)."""
        return out

    @abstractmethod
    def directions(
        self, latents: torch.Tensor, noise: torch.Tensor, timestep: torch.Tensor, branches: tuple[torch.Tensor, torch.Tensor],
        guidance_scales: Sequence[float], weighting: str,
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(w · residual, residual) for s in guidance_scales]``: the SDS gradient on the video latents
        ``(1, C, f, h, w)`` float32 and the unweighted residual it is made of (per noise process)."""

    def describe(self) -> dict[str, Any]:
        """JSON-ready facts of the prior for run folders."""
        return {
            "family": self.family, "noise_process": "flow matching" if self.flow else "DDPM",
            "native_size": list(self.native_size) if self.native_size else None,
            "spatial_factor": self.spatial_factor, "temporal_factor": self.temporal_factor,
            "max_frames": self.max_frames,
        }


class DiffusionVideoPrior(VideoPrior):
    """DDPM priors: ModelScope / ZeroScope (``UNet3DConditionModel``) and AnimateDiff (``UNetMotionModel``)."""

    def __init__(self, components: Any) -> None:
        super().__init__(components)
        self.family = getattr(components, "family", "modelscope")
        self.prediction_type = getattr(self.scheduler.config, "prediction_type", "epsilon")
        if self.prediction_type not in PREDICTION_TYPES:
            raise ConfigError(f"unsupported scheduler prediction_type {self.prediction_type!r}")
        self.alphas_cumprod = self.scheduler.alphas_cumprod.to(device=self.device, dtype=torch.float32)
        if self.family == "animatediff":
            self.max_frames = int(getattr(self.unet.config, "motion_max_seq_length", 32) or 32)

    def call_denoiser(self, noisy, timestep, embeddings):
        if self.family == "animatediff":  # UNetMotionModel runs frames as a batch: one embedding per frame
            embeddings = embeddings.repeat_interleave(noisy.shape[2], dim=0)
        return super().call_denoiser(noisy, timestep, embeddings)

    def alpha_bar(self, timestep: torch.Tensor) -> torch.Tensor:
        """``ᾱ_t`` for ``timestep (1,)`` as ``(1, 1, 1, 1, 1)`` float32."""
        return self.alphas_cumprod[timestep.to(self.device)].view(-1, 1, 1, 1, 1)

    def add_noise(self, latents: torch.Tensor, noise: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        return add_noise(latents.float(), noise, self.alpha_bar(timestep))

    def to_target_space(self, out: torch.Tensor, noisy: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        return epsilon_from_prediction(out, noisy, self.alpha_bar(timestep), self.prediction_type)

    def directions(self, latents, noise, timestep, branches, guidance_scales, weighting):
        eps_uncond, eps_cond = branches
        weight = sds_weight(self.alpha_bar(timestep), weighting)
        pairs = []
        for scale in guidance_scales:
            eps_hat = classifier_free_guidance(eps_uncond, eps_cond, float(scale))
            pairs.append((sds_gradient(eps_hat, noise, weight), eps_hat - noise))
        return pairs


class FlowVideoPrior(VideoPrior):
    """Flow-matching priors: Wan 2.1 (``WanTransformer3DModel`` + causal ``AutoencoderKLWan`` + UMT5)."""

    family = "wan"
    flow = True
    frame_independent = False
    patch = 2

    def __init__(self, components: Any) -> None:
        super().__init__(components)
        vae = components.vae
        self.prediction_type = "flow"
        self.temporal_factor = int(getattr(vae.config, "scale_factor_temporal", None) or 4)
        self.patch = int(tuple(getattr(self.unet.config, "patch_size", (1, 2, 2)))[-1])
        mean = torch.tensor(vae.config.latents_mean, dtype=torch.float32).view(1, -1, 1, 1, 1)
        std = torch.tensor(vae.config.latents_std, dtype=torch.float32).view(1, -1, 1, 1, 1)
        self.latents_mean, self.latents_std = mean.to(self.device), std.to(self.device)
        self.max_sequence_length = 512

    def encode_prompts(self, text_encoder, tokenizer, prompts):
        """UMT5 embeddings ``(n, L, D)``: the tokens' hidden states, zeros past each prompt's end
        (as Wan's pipeline), ``L = min(512, tokenizer.model_max_length)``."""
        length = min(self.max_sequence_length, int(getattr(tokenizer, "model_max_length", 512) or 512))
        tokens = tokenizer(prompts, padding="max_length", max_length=length, truncation=True, add_special_tokens=True,
                           return_attention_mask=True, return_tensors="pt")
        encoder_device = next(text_encoder.parameters()).device
        with torch.no_grad():
            hidden = text_encoder(tokens.input_ids.to(encoder_device), tokens.attention_mask.to(encoder_device)).last_hidden_state
        mask = tokens.attention_mask.to(hidden.device).unsqueeze(-1).to(hidden.dtype)
        return (hidden * mask).to(device=self.device, dtype=self.dtype)

    def latent_frames(self, num_frames: int) -> int:
        return (num_frames - 1) // self.temporal_factor + 1

    def posterior_shape(self, num_frames, height, width):
        return self.noise_shape(num_frames, height, width)

    def encode(self, frames, posterior_noise, channels_last=False):
        """Normalised latents ``(1, C, f, h, w)`` float32 of the clip ``(F, 3, H, W)`` in [0, 1]:
        ``(mean + std * posterior_noise - latents_mean) / latents_std`` (Wan's per-channel statistics)."""
        pixels = (frames * 2.0 - 1.0).to(self.vae.dtype).permute(1, 0, 2, 3).unsqueeze(0)
        dist = self.vae.encode(pixels).latent_dist
        latents = dist.mean.float()
        if posterior_noise is not None:
            latents = latents + dist.std.float() * posterior_noise.to(latents.device)
        return (latents - self.latents_mean) / self.latents_std

    def to_video(self, latents):
        return latents

    def from_video(self, latents):
        return latents

    def decode(self, latents):
        raw = latents.float() * self.latents_std + self.latents_mean
        decoded = self.vae.decode(raw.to(self.vae.dtype)).sample.float()  # (1, 3, F, H, W)
        return ((decoded[0].permute(1, 0, 2, 3) + 1.0) / 2.0).clamp(0.0, 1.0)

    def tau(self, timestep: torch.Tensor) -> torch.Tensor:
        """``τ = t / T`` as ``(1, 1, 1, 1, 1)`` float32."""
        return (timestep.to(self.device).float() / self.num_train_timesteps).view(-1, 1, 1, 1, 1)

    def add_noise(self, latents, noise, timestep):
        tau = self.tau(timestep)
        return (1.0 - tau) * latents.float() + tau * noise

    def call_denoiser(self, noisy, timestep, embeddings):
        t = timestep.to(self.device).float().expand(noisy.shape[0])
        return self.unet(hidden_states=noisy.to(self.dtype), timestep=t, encoder_hidden_states=embeddings,
                         return_dict=False)[0]

    def directions(self, latents, noise, timestep, branches, guidance_scales, weighting):
        v_uncond, v_cond = branches
        weight = flow_weight(self.tau(timestep), weighting)
        velocity = noise.float() - latents.float()
        pairs = []
        for scale in guidance_scales:
            v_hat = classifier_free_guidance(v_uncond, v_cond, float(scale))
            pairs.append((sds_gradient(v_hat, velocity, weight), v_hat - velocity))
        return pairs


def video_prior(components: Any) -> VideoPrior:
    """The :class:`VideoPrior` of loaded :class:`~sketchmotion.pretrained.TextToVideoComponents` (by ``family``)."""
    family = getattr(components, "family", "modelscope")
    if family == "wan":
        return FlowVideoPrior(components)
    if family in ("modelscope", "animatediff"):
        return DiffusionVideoPrior(components)
    raise ConfigError(f"unknown prior family {family!r}")
