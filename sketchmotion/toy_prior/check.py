"""Has the prior learned its prompts? The denoising-classification check.

For a clip of known motion, each vocabulary prompt predicts the noise of the same noisy latents
(same timesteps, same noise); the prompt with the lowest conditional noise error is the prior's
guess of the motion. A prior that ignores its text guesses at chance (1 / 8); SDS results
through a prior that fails this check mean nothing.
"""

from __future__ import annotations

import torch

from .data import coverage_to_frames
from ..guidance.sds import encode_prompts
from .vocabulary import PROMPTS

CHECK_TIMESTEPS = (300, 500, 700, 850)
"""Timesteps the check averages over (inside SDS's range, where the text decides the most)."""


@torch.no_grad()
def encode_clips(vae, coverage: torch.Tensor, batch: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """VAE posterior ``(mean, std)``, each ``(N, F, C, h, w)``, of ``coverage (N, F, H, W)`` uint8 clips
    (unscaled: multiply by ``vae.config.scaling_factor``)."""
    num, frames = coverage.shape[:2]
    flat = coverage.reshape(num * frames, *coverage.shape[2:])
    means, stds = [], []
    for begin in range(0, flat.shape[0], batch):
        dist = vae.encode(coverage_to_frames(flat[begin:begin + batch]) * 2 - 1).latent_dist
        means.append(dist.mean)
        stds.append(dist.std)
    mean, std = torch.cat(means), torch.cat(stds)
    return mean.reshape(num, frames, *mean.shape[1:]), std.reshape(num, frames, *std.shape[1:])


@torch.no_grad()
def prompt_errors(unet, text_encoder, tokenizer, alphas_cumprod, latents: torch.Tensor, *, seed: int = 0,
                  timesteps=CHECK_TIMESTEPS, prompts=PROMPTS) -> torch.Tensor:
    """Conditional noise MSE ``(N, len(prompts))`` of scaled clip latents ``(N, F, C, h, w)``,
    averaged over ``timesteps`` with one seeded noise draw per (clip, timestep) shared by all prompts."""
    generator = torch.Generator().manual_seed(seed)
    device = next(unet.parameters()).device
    text = encode_prompts(text_encoder, tokenizer, list(prompts), device, next(unet.parameters()).dtype)  # as SDS does
    video = latents.permute(0, 2, 1, 3, 4).to(device)  # (N, C, F, h, w)
    errors = torch.zeros(video.shape[0], len(prompts))
    for t in timesteps:
        noise = torch.randn(video.shape, generator=generator).to(device)
        a = alphas_cumprod[t].to(device).float()
        noisy = a.sqrt() * video + (1 - a).sqrt() * noise
        for prompt_idx in range(len(prompts)):
            cond = text[prompt_idx : prompt_idx + 1].expand(video.shape[0], -1, -1)
            tt = torch.full((video.shape[0],), t, device=device)
            pred = unet(noisy, tt, encoder_hidden_states=cond).sample
            errors[:, prompt_idx] += ((pred - noise) ** 2).mean(dim=(1, 2, 3, 4)).cpu() / len(timesteps)
    return errors


def classify_clips(unet, text_encoder, tokenizer, scheduler, latents: torch.Tensor, labels: torch.Tensor, *, seed: int = 0) -> float:
    """Fraction of clips whose lowest-error prompt is their own motion (see module docstring)."""
    return classify_by_prompt(unet, text_encoder, tokenizer, scheduler, latents, labels, seed=seed)[0]


def classify_by_prompt(unet, text_encoder, tokenizer, scheduler, latents: torch.Tensor, labels: torch.Tensor, *,
                       seed: int = 0, prompts=PROMPTS) -> tuple[float, dict[str, float]]:
    """``(accuracy, {prompt: accuracy over its clips})`` of the check on ``latents (N, F, C, h, w)``
    with ``labels (N,)`` indexing ``prompts`` (a prompt without clips is left out)."""
    errors = prompt_errors(unet, text_encoder, tokenizer, scheduler.alphas_cumprod, latents, seed=seed, prompts=prompts)
    right = (errors.argmin(dim=1) == labels).float()
    per_prompt = {prompt: float(right[labels == index].mean()) for index, prompt in enumerate(prompts) if (labels == index).any()}
    return float(right.mean()), per_prompt
