"""Generate, then fit: sample ONE clip from the text-to-video prior, conditioned on the still sketch.

SDEdit (Meng et al. 2022) on video latents: the still clip (the sketch's rest pose in every frame,
``(F, 3, S, S)`` in [0, 1] over white) is encoded by the VAE (posterior mean), noised to
``strength`` of the scheduler's schedule, then denoised with classifier-free guidance in
``steps`` steps of a diffusers scheduler (DDIM or DPM-Solver++, built from the model's own
scheduler config) and decoded. Cost: ``strength × steps`` guided UNet calls and one encode and
decode, no VAE backward; the optimiser then fits the strokes to the clip with target-video
guidance (``animate --method video``).

Like :mod:`.sds`, this stage receives frames as tensors and never imports the rasterizer.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import ConfigError, InputError
from ..pretrained import TextToVideoComponents
from .sds import classifier_free_guidance, encode_prompts, frames_to_video_latents, native_frame_size, video_latents_to_frames

SAMPLERS = ("ddim", "dpm")
"""Values of :attr:`GenerationConfig.sampler`: diffusers' ``DDIMScheduler`` or ``DPMSolverMultistepScheduler``."""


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
    """Samples a clip from already-loaded text-to-video components (see module docstring).

    ``generator.sample(still (F, 3, S, S) in [0, 1], torch.Generator) -> (F, 3, S, S)`` float32 in
    [0, 1] on the CPU, ``S`` = the model's frame size (:attr:`frame_size`).
    """

    def __init__(
        self, components: TextToVideoComponents, prompt: str, negative_prompt: str = "", config: GenerationConfig | None = None
    ) -> None:
        if components.text_encoder is None:
            raise ConfigError("the text encoder of these components was already released; load them again")
        self.config = config if config is not None else GenerationConfig()
        self.config.validate()
        self.unet, self.vae = components.unet, components.vae
        self.device = next(self.unet.parameters()).device
        self.dtype = next(self.unet.parameters()).dtype
        self.scheduler = self._scheduler(components.scheduler)
        self.frame_size = native_frame_size(self.unet, self.vae)
        self.prompt = prompt
        # [unconditional, conditional], as in SDS
        self.text_embeddings = encode_prompts(
            components.text_encoder, components.tokenizer, [negative_prompt, prompt], self.device, self.dtype
        )

    def _scheduler(self, scheduler):
        from diffusers import DDIMScheduler, DPMSolverMultistepScheduler

        kind = DDIMScheduler if self.config.sampler == "ddim" else DPMSolverMultistepScheduler
        return kind.from_config(scheduler.config)

    @property
    def unet_calls(self) -> int:
        """Guided UNet calls (batch 2) of one :meth:`sample`."""
        return max(1, round(self.config.strength * self.config.steps))

    @torch.no_grad()
    def sample(self, still: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """One clip ``(F, 3, S, S)`` float32 in [0, 1] (CPU) from the still clip ``still (F, 3, S, S)`` in [0, 1].

        Every random draw (the noise of the start latents and any sampler noise) comes from
        ``generator`` (CPU), so a seed gives the same clip.
        """
        if still.dim() != 4 or still.shape[1] != 3:
            raise InputError(f"the still clip must be (F, 3, S, S), got {tuple(still.shape)}")
        cfg = self.config
        vae = self.vae
        scaling = float(vae.config.scaling_factor)
        shift = float(getattr(vae.config, "shift_factor", None) or 0.0)
        pixels = (still.to(self.device, torch.float32) * 2.0 - 1.0).to(vae.dtype)
        latents = (vae.encode(pixels).latent_dist.mean.float() - shift) * scaling  # (F, C, h, w)
        video = frames_to_video_latents(latents)  # (1, C, F, h, w)

        scheduler = self.scheduler
        scheduler.set_timesteps(cfg.steps, device=self.device)
        calls = self.unet_calls
        timesteps = scheduler.timesteps[len(scheduler.timesteps) - calls:]
        noise = torch.randn(video.shape, generator=generator, dtype=torch.float32).to(self.device)
        x = scheduler.add_noise(video, noise, timesteps[:1])
        for t in timesteps:
            model_in = torch.cat([x, x]).to(self.dtype)
            out = self.unet(model_in, t, encoder_hidden_states=self.text_embeddings).sample.float()
            eps_uncond, eps_cond = out.chunk(2)
            guided = classifier_free_guidance(eps_uncond, eps_cond, cfg.guidance_scale)
            x = scheduler.step(guided, t, x, generator=generator).prev_sample
        frames = video_latents_to_frames(x) / scaling + shift
        decoded = vae.decode(frames.to(vae.dtype)).sample.float()
        return ((decoded + 1.0) / 2.0).clamp(0.0, 1.0).cpu()
