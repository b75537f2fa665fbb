"""Generate, then fit: sample ONE clip from the text-to-video prior, conditioned on the still sketch.

SDEdit (Meng et al. 2022) on video latents: the still clip (the sketch's rest pose in every frame,
``(F, 3, S, S)`` in [0, 1] over white) is encoded by the VAE (posterior mean), noised to
``strength`` of the scheduler's schedule, then denoised with classifier-free guidance in
``steps`` steps of a diffusers scheduler (DDIM or DPM-Solver++, built from the model's own
scheduler config; a flow-matching prior uses the flow Euler sampler or UniPC with flow sigmas)
and decoded. With ``anchor_first`` (the default) the first frame is the sketch itself: after
every step the first latent frame is replaced by the still frame's latents noised to the next
step's level (the replacement method of conditional sampling, Ho et al. 2022, "Video Diffusion
Models", §3.1), so the clip starts at the drawing and its later frames are sampled as the
continuation of it that the prompt asks for. Every family goes through its :class:`~.prior.VideoPrior` (encode, denoiser call,
decode); a non-square model gets the sketch letter-boxed and the clip comes back as its centre square. Cost: ``strength × steps`` guided UNet calls and one encode and
decode, no VAE backward; the optimiser then fits the strokes to the clip with target-video
guidance (``animate --method video``).

Like :mod:`.sds`, this stage receives frames as tensors and never imports the rasterizer.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import ConfigError, InputError
from ..pretrained import TextToVideoComponents
from .prior import classifier_free_guidance, letterbox, unletterbox, video_prior
from .augment import resize_frames

SAMPLERS = ("ddim", "dpm")
"""Values of :attr:`GenerationConfig.sampler`: diffusers' ``DDIMScheduler`` or ``DPMSolverMultistepScheduler``
(flow-matching priors: ``FlowMatchEulerDiscreteScheduler`` (the deterministic first-order sampler, as
DDIM is for DDPM) or ``UniPCMultistepScheduler`` with flow sigmas, Wan's own)."""


@dataclass
class GenerationConfig:
    """How ``--method video`` samples its clip."""

    strength: float = 0.8
    """SDEdit strength: the share of the schedule the still clip's latents are noised to (1 = pure
    noise, the sketch only through the text; 0 = the still clip back)."""
    steps: int = 25
    """Denoising steps of the whole schedule; ``round(strength × steps)`` of them run."""
    guidance_scale: float = 9.0
    """Classifier-free guidance scale of the sampler (ModelScope's pipeline default is 9)."""
    sampler: str = "ddim"
    """One of :data:`SAMPLERS`."""
    anchor_first: bool = True
    """Keep the first frame at the still sketch (module docstring); False: every frame is sampled."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        checks = [
            (0.0 < self.strength <= 1.0, "strength must be in (0, 1]"),
            (self.steps >= 1, "sample steps must be >= 1"),
            (self.guidance_scale >= 0, "the sampler's guidance scale must be >= 0"),
            (self.sampler in SAMPLERS, f"sampler must be one of {', '.join(SAMPLERS)}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"generation: {message}")


class VideoGenerator:
    """Samples a clip from already-loaded text-to-video components of any family (module docstring).

    ``generator.sample(still (F, 3, S, S) in [0, 1], torch.Generator) -> (F, 3, m, m)`` float32 in
    [0, 1] on the CPU; ``m`` = the model's frame side (the shorter one of a non-square model,
    :attr:`frame_shape`).
    """

    def __init__(
        self, components: TextToVideoComponents, prompt: str, negative_prompt: str = "", config: GenerationConfig | None = None,
        text_embeddings: torch.Tensor | None = None,
    ) -> None:
        """``text_embeddings``: the ``(2, L, D)`` embeddings of ``[negative_prompt, prompt]`` when
        already known (:mod:`.prompt_cache`); the components then need no text encoder."""
        if components.text_encoder is None and text_embeddings is None:
            raise ConfigError("the text encoder of these components was already released; load them again")
        self.config = config if config is not None else GenerationConfig()
        self.config.validate()
        self.prior = video_prior(components)
        self.unet, self.vae = components.unet, components.vae
        self.device, self.dtype = self.prior.device, self.prior.dtype
        self.scheduler = self._scheduler(components.scheduler)
        self.frame_shape = self.prior.native_size
        """``(height, width)`` px of the sampled frames (None = the still clip's own)."""
        self.frame_size = None if self.frame_shape is None else min(self.frame_shape)
        self.prompt = prompt
        # [unconditional, conditional], as in SDS
        if text_embeddings is not None:
            self.text_embeddings = text_embeddings.to(device=self.device, dtype=self.dtype)
        else:
            self.text_embeddings = self.prior.encode_prompts(components.text_encoder, components.tokenizer, [negative_prompt, prompt])

    def _scheduler(self, scheduler):
        import diffusers

        if self.prior.flow:
            if self.config.sampler == "ddim":
                shift = float(getattr(scheduler.config, "flow_shift", None) or getattr(scheduler.config, "shift", 1.0) or 1.0)
                return diffusers.FlowMatchEulerDiscreteScheduler(num_train_timesteps=self.prior.num_train_timesteps, shift=shift)
            if type(scheduler).__name__ == "UniPCMultistepScheduler":
                return diffusers.UniPCMultistepScheduler.from_config(scheduler.config)
            return diffusers.UniPCMultistepScheduler(
                num_train_timesteps=self.prior.num_train_timesteps, prediction_type="flow_prediction", use_flow_sigmas=True,
                flow_shift=float(getattr(scheduler.config, "shift", 1.0) or 1.0),
            )
        kind = diffusers.DDIMScheduler if self.config.sampler == "ddim" else diffusers.DPMSolverMultistepScheduler
        return kind.from_config(scheduler.config)

    @property
    def unet_calls(self) -> int:
        """Guided denoiser calls (batch 2) of one :meth:`sample`."""
        return max(1, round(self.config.strength * self.config.steps))

    def _noised(self, latents: torch.Tensor, noise: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        scheduler = self.scheduler
        if hasattr(scheduler, "scale_noise"):  # flow Euler: z_σ = (1 - σ) z + σ ε
            return scheduler.scale_noise(latents, timestep, noise)
        return scheduler.add_noise(latents, noise, timestep)

    @torch.no_grad()
    def sample(self, still: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """One clip ``(F, 3, m, m)`` float32 in [0, 1] (CPU) from the still clip ``still (F, 3, S, S)`` in [0, 1].

        Every random draw (the noise of the start latents and any sampler noise) comes from
        ``generator`` (CPU), so a seed gives the same clip.
        """
        if still.dim() != 4 or still.shape[1] != 3:
            raise InputError(f"the still clip must be (F, 3, S, S), got {tuple(still.shape)}")
        cfg = self.config
        prior = self.prior
        prior.check_frames(still.shape[0])
        height, width = self.frame_shape or tuple(still.shape[-2:])
        prior.check_size(height, width)
        pixels = resize_frames(letterbox(still.to(self.device, torch.float32), height, width),
                               height if height == width else (height, width))
        video = prior.to_video(prior.encode(pixels, None))  # (1, C, f, h, w), the posterior mean

        scheduler = self.scheduler
        scheduler.set_timesteps(cfg.steps, device=self.device)
        calls = self.unet_calls
        timesteps = scheduler.timesteps[len(scheduler.timesteps) - calls:]
        noise = torch.randn(video.shape, generator=generator, dtype=torch.float32).to(self.device)
        if hasattr(scheduler, "set_begin_index"):
            scheduler.set_begin_index(len(scheduler.timesteps) - calls)
        x = self._noised(video, noise, timesteps[:1])
        for index, t in enumerate(timesteps):
            out = prior.call_denoiser(torch.cat([x, x]), t.reshape(1), self.text_embeddings).float()
            uncond, cond = out.chunk(2)
            guided = classifier_free_guidance(uncond, cond, cfg.guidance_scale)
            x = scheduler.step(guided, t, x, generator=generator).prev_sample
            if cfg.anchor_first:  # the first latent frame back at the still sketch, at the next step's noise level
                following = timesteps[index + 1:index + 2]
                first = video[:, :, :1] if len(following) == 0 else self._noised(video[:, :, :1], noise[:, :, :1], following)
                x = torch.cat([first.to(x.dtype), x[:, :, 1:]], dim=2)
        frames = prior.decode(x)  # (F, 3, H, W)
        return unletterbox(frames).cpu()
