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

The augmentation (step 1) lives in :mod:`.augment` and the accelerator paths (autocast, SDPA
attention, channels-last, ``torch.compile``) in :mod:`.speed`; their functions are re-exported here.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
from dataclasses import dataclass
from typing import Any, Sequence

import torch

from .. import names as _names
from ..errors import ConfigError, InputError
from ..pretrained import DEFAULT_TEXT_TO_VIDEO, TextToVideoComponents, load_text_to_video
from .augment import (  # the step's augmentation lives in .augment; re-exported here for SDS's callers
    _rand,
    _randn,
    _translation,
    augment_frames,
    resize_frames,
    sample_augmentation,
)
from .base import GuidanceResult
from .prior import (  # the model's math lives with the prior; re-exported here for SDS's callers
    PREDICTION_TYPES,
    WEIGHTINGS,
    VideoPrior,
    add_noise,
    classifier_free_guidance,
    encode_prompts,
    epsilon_from_prediction,
    frames_to_video_latents,
    letterbox,
    letterbox_padding,
    native_frame_size,
    sds_gradient,
    sds_weight,
    vae_scale_factor,
    video_latents_to_frames,
    video_prior,
)
from .speed import prepare_for_speed, unet_autocast_dtype, use_sdpa_attention  # the accelerator paths; re-exported

VAE_CHUNK_MODES = _names.VAE_CHUNK_MODES
"""The named values of :attr:`GuidanceConfig.vae_chunk` (besides a chunk size)."""
AUTOCASTS = _names.AUTOCASTS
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
    render_size: int | tuple[int, int] | None = None
    """Frames given to the VAE: a side (px), ``(height, width)``, or None = the model's native size
    (ModelScope: UNet ``sample_size`` x VAE factor = 256; ZeroScope 576w: 320 x 576; Wan 2.1: 480 x 832).
    A non-square size letter-boxes the square sketch on white (:func:`~.prior.letterbox`)."""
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
        if isinstance(self.render_size, (list, tuple)):
            self.render_size = tuple(int(v) for v in self.render_size)  # type: ignore[assignment]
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
            (self.render_size is None or (isinstance(self.render_size, int) and self.render_size >= 8)
             or (isinstance(self.render_size, tuple) and len(self.render_size) == 2 and min(self.render_size) >= 8),
             "render_size must be >= 8, (height, width) of sides >= 8, or None"),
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


def latent_surrogate(latents: torch.Tensor, gradient: torch.Tensor) -> torch.Tensor:
    """Scalar ``Σ latents * gradient`` whose gradient w.r.t. ``latents`` is exactly ``gradient``.

    Any tensor works in place of ``latents``: :meth:`SDSGuidance.guide` passes the augmented frames
    with the SDS gradient pulled back to them."""
    return (latents * gradient.detach()).sum()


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
    ``text_embeddings``: the ``(2, L, D)`` embeddings of ``[negative_prompt, prompt]`` when already
    known (:meth:`from_pretrained` keeps them on disk, :mod:`.prompt_cache`); the components then
    need no text encoder.
    """

    def __init__(
        self,
        components: TextToVideoComponents,
        prompt: str,
        negative_prompt: str = "",
        config: GuidanceConfig | None = None,
        text_embeddings: torch.Tensor | None = None,
    ) -> None:
        self.config = config if config is not None else GuidanceConfig()
        if components.text_encoder is None and text_embeddings is None:
            raise ConfigError("the text encoder of these components was already released; load them again")
        self.unet = components.unet
        self.vae = components.vae
        self.scheduler = components.scheduler
        self.prompt = prompt
        self.negative_prompt = negative_prompt
        self.prior: VideoPrior = video_prior(components)
        """The model's text path, encoder and noise process (:mod:`.prior`)."""
        self.device, self.dtype = self.prior.device, self.prior.dtype
        self.config.validate(self.prior.num_train_timesteps)
        self.prediction_type = self.prior.prediction_type
        self.alphas_cumprod = getattr(self.prior, "alphas_cumprod", None)
        self.latent_channels = self.prior.latent_channels
        self.latent_factor = self.prior.spatial_factor
        if self.config.vae_chunk not in VAE_CHUNK_MODES and not self.prior.frame_independent:
            raise ConfigError(f"guidance: the {self.prior.family} VAE encodes the clip as a whole; --vae-chunk must be auto or all")
        size = self.config.render_size or self.prior.native_size
        self.frame_shape: tuple[int, int] | None = None if size is None else ((size, size) if isinstance(size, int) else tuple(size))
        """``(height, width)`` px of the frames given to the VAE (None = the rendered frames' own)."""
        self.frame_size = None if self.frame_shape is None else (
            self.frame_shape[0] if self.frame_shape[0] == self.frame_shape[1] else self.frame_shape)
        if self.frame_shape is not None:
            self.prior.check_size(*self.frame_shape)
        self.model = components.describe()
        # [unconditional, conditional]: the order of the classifier-free guidance batch.
        if text_embeddings is not None:
            self.text_embeddings = text_embeddings.to(device=self.device, dtype=self.dtype)
        else:
            self.text_embeddings = self.prior.encode_prompts(components.text_encoder, components.tokenizer, [negative_prompt, prompt])
        if not self.config.keep_text_encoder and components.text_encoder is not None:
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
        family: str | None = None,
    ) -> "SDSGuidance":
        """Load the components through :func:`~sketchmotion.pretrained.load_text_to_video` (``family``:
        None = detected) and build the guidance.

        The prompt embeddings are kept on disk (:mod:`.prompt_cache`): when this model, its text
        files, the prompts, the device type and dtype were seen before, the text encoder and
        tokenizer are not loaded (unless ``config.keep_text_encoder``) and the kept embeddings,
        bit for bit those the encoder made, are used.
        """
        from ..pretrained.text_to_video import resolve_text_to_video
        from .prompt_cache import load_embeddings, prompt_key, save_embeddings

        source, family, torch_device, torch_dtype = resolve_text_to_video(model, device, dtype, revision, local_files_only, family)
        keep = config is not None and config.keep_text_encoder
        key = None if keep else prompt_key(source, family, [negative_prompt, prompt], torch_device, torch_dtype)
        cached = load_embeddings(key, 2, torch_dtype)
        components = load_text_to_video(source, torch_device, torch_dtype, variant=variant, text=cached is None)
        guidance = cls(components, prompt, negative_prompt=negative_prompt, config=config, text_embeddings=cached)
        if cached is None:
            save_embeddings(key, guidance.text_embeddings)
        return guidance

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary for run folders: model ids/versions, prompts, frame size, config."""
        return {
            **self.model,
            "prompt": self.prompt,
            "negative_prompt": self.negative_prompt,
            "frame_size": self.frame_size,
            "prediction_type": self.prediction_type,
            "prior": self.prior.describe(),
            "config": dataclasses.asdict(self.config),
        }

    # ---- random draws

    def _shape_for(self, frames: torch.Tensor) -> tuple[int, int]:
        """``(height, width)`` of the frames given to the VAE."""
        if self.frame_shape is not None:
            return self.frame_shape
        if frames.shape[-1] != frames.shape[-2]:
            raise InputError(f"frames must be square without a render_size, got {tuple(frames.shape[-2:])}")
        side = int(frames.shape[-1])
        self.prior.check_size(side, side)
        return side, side

    def sample_draws(self, frames: torch.Tensor, generator: torch.Generator | None = None) -> SDSDraws:
        """Draw augmentation, timestep, posterior noise and noise for ``frames (F, 3, H, W)``, in that order."""
        count = frames.shape[0]
        self.prior.check_frames(count)
        out_h, out_w = self._shape_for(frames)
        height, width = self._letterboxed_shape(frames)
        cfg = self.config
        augmentation = None
        if cfg.augment:
            augmentation = sample_augmentation(
                height, width, out_h if out_h == out_w else (out_h, out_w), perspective=cfg.perspective,
                crop_scale=cfg.crop_scale, crop_ratio=cfg.crop_ratio, generator=generator,
            )
        device = generator.device if generator is not None else torch.device("cpu")
        timestep = torch.randint(cfg.t_min, cfg.t_max, (1,), generator=generator, device=device).cpu()
        shape = self.prior.posterior_shape(count, out_h, out_w)
        posterior = _randn(shape, generator).cpu() if cfg.posterior == "sample" else None
        noise = _randn(self.prior.noise_shape(count, out_h, out_w), generator).cpu()
        return SDSDraws(augmentation, timestep, posterior, noise)

    def _letterboxed_shape(self, frames: torch.Tensor) -> tuple[int, int]:
        """``(height, width)`` of ``frames`` once letter-boxed to the model's aspect (:func:`~.prior.letterbox`)."""
        left, right, top, bottom = letterbox_padding(frames.shape[-2], frames.shape[-1], *self._shape_for(frames))
        return frames.shape[-2] + top + bottom, frames.shape[-1] + left + right

    # ---- pieces of a step

    def prepare_frames(self, frames: torch.Tensor, draws: SDSDraws) -> torch.Tensor:
        """Letter-box to the model's aspect, then augment (or only resize) ``frames`` to
        ``(F, 3, H, W)`` float32 at the model's frame size, differentiably."""
        out_h, out_w = self._shape_for(frames)
        frames = letterbox(frames.to(device=self.device, dtype=torch.float32), out_h, out_w)
        size = out_h if out_h == out_w else (out_h, out_w)
        if draws.augmentation is not None:
            return augment_frames(frames, draws.augmentation, size)
        return resize_frames(frames, size)

    def encode(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> torch.Tensor:
        """Latents float32 of frames ``(n, 3, H, W)`` in [0, 1] in the prior's layout: ``(n, C, h, w)``
        for a per-frame VAE, ``(1, C, f, h, w)`` for a video VAE (:meth:`.prior.VideoPrior.encode`);
        differentiable when gradients are enabled."""
        return self.prior.encode(frames, posterior_noise, channels_last=self.channels_last)

    @torch.no_grad()
    def predict_noise_branches(self, noisy: torch.Tensor, timestep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(unconditional, conditional)``, each ``(1, C, f, h, w)`` float32: the noise estimates
        ``(ε_u, ε_c)`` (DDPM priors) or velocities ``(v_u, v_c)`` (flow priors) of ONE denoiser call
        on the batch ``[noisy, noisy]`` at ``timestep (1,)``.

        Every guidance scale is formed from this pair (:func:`classifier_free_guidance`). The call
        runs under ``torch.autocast`` when :attr:`autocast_dtype` is set.
        """
        return self.prior.predict_branches(noisy, timestep, self.text_embeddings, self.autocast_dtype)

    @torch.no_grad()
    def predict_noise(self, noisy: torch.Tensor, timestep: torch.Tensor, guidance_scale: float) -> torch.Tensor:
        """Guided estimate ``ε̂`` (or ``v̂`` of a flow prior) ``(1, C, f, h, w)`` float32 at ``timestep (1,)``."""
        eps_uncond, eps_cond = self.predict_noise_branches(noisy, timestep)
        return classifier_free_guidance(eps_uncond, eps_cond, guidance_scale)

    @torch.no_grad()
    def latent_gradient(
        self, latents: torch.Tensor, timestep: torch.Tensor, noise: torch.Tensor, guidance_scale: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(w(t)(ε̂ - ε), ε̂ - ε)``, both ``(1, C, f, h, w)`` float32, for video latents ``(1, C, f, h, w)``
        (a flow prior: ``(w(τ)(v̂ - (ε - z)), v̂ - (ε - z))``)."""
        (gradient, eps_hat), = self.latent_gradients(latents, timestep, noise, [guidance_scale])
        return gradient, eps_hat

    @torch.no_grad()
    def latent_gradients(
        self, latents: torch.Tensor, timestep: torch.Tensor, noise: torch.Tensor, guidance_scales: Sequence[float]
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(w(t)(ε̂_s - ε), ε̂_s - ε) for s in guidance_scales]`` from ONE denoiser call (shapes and
        the flow prior's direction as :meth:`latent_gradient`)."""
        noise = noise.to(self.device)
        latents = latents.float().to(self.device)
        noisy = self.prior.add_noise(latents, noise, timestep)
        branches = self.predict_noise_branches(noisy, timestep)
        return self.prior.directions(latents, noise, timestep, branches, guidance_scales, self.config.weighting)

    def _encode_no_grad(self, frames: torch.Tensor, posterior_noise: torch.Tensor | None) -> torch.Tensor:
        chunk = (self.config.encode_chunk if self.prior.frame_independent else None) or frames.shape[0]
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
        if setting == "all" or not self.prior.frame_independent:  # a video VAE's graph is one piece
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
                if not self.prior.frame_independent:
                    raise
                # else leave the handler first, so the failed attempt's tensors can be freed
            chunk = self._chunks_after_out_of_memory(count, size)
        return self._step(augmented, draws, guidance_scales, wants_grad, chunk)

    def _step(
        self, augmented: torch.Tensor, draws: SDSDraws, guidance_scales: Sequence[float], wants_grad: bool, chunk: int | None
    ) -> list[GuidanceResult]:
        pixels = augmented.detach()
        posterior = None if draws.posterior_noise is None else draws.posterior_noise.to(self.device)
        graph = self._encoder_graph(pixels, posterior) if wants_grad and chunk is None else None
        latents = graph[1].detach() if graph is not None else self._encode_no_grad(pixels, posterior)
        pairs = self.latent_gradients(self.prior.to_video(latents), draws.timestep, draws.noise, guidance_scales)
        residuals, all_terms = [], []
        for gradient, difference in pairs:
            residual = difference.pow(2).mean()
            residuals.append(residual)
            all_terms.append({
                "sds": float(residual),
                "t": float(draws.timestep[0]),
                "sds_grad": float(gradient.pow(2).mean().sqrt()),
            })
        if not wants_grad:
            return [GuidanceResult(loss=residual.detach(), terms=terms) for residual, terms in zip(residuals, all_terms)]
        pixel_grads = self.frame_gradients(
            pixels, posterior, [self.prior.from_video(gradient) for gradient, _ in pairs], chunk, graph=graph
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
