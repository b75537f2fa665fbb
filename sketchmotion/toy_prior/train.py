"""Train the toy text-to-video prior: ``python -m sketchmotion.testing train-toy-prior OUT``.

Reads top to bottom (nanoGPT style):

1. synthetic clips (:mod:`.data`): training sketches and random strokes, 8 frames at 64 px;
2. the VAE (``AutoencoderKL``, 4 blocks: 64 px -> 8x8x4 latents) on single frames, ink-weighted
   MSE + a small KL; its ``scaling_factor`` set to 1 / std of the latents;
3. the clips encoded once (posterior mean and std);
4. the UNet (``UNet3DConditionModel``) and the text encoder (``CLIPTextModel`` on the word-level
   tokenizer, token embeddings initialised with std 1 so that prompts differ from step 0)
   trained together on the noise-prediction loss: ModelScope's DDPM schedule, 10 % of prompts
   dropped to "" (classifier-free guidance), half of the timesteps drawn from SDS's range;
5. every ``eval_every`` steps the denoising-classification check (:func:`.check.classify_clips`)
   on held-out sketches, and the model folder written (atomically) in the ModelScope layout.

Everything is seeded; ``--steps`` fixes the run exactly, ``--minutes`` bounds it by time.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F

from ..io import atomic_dir
from ..pretrained.toy import DEFAULTS_FILE
from .check import classify_clips, encode_clips
from .data import HELD_OUT, coverage_to_frames, load_shapes, make_clips
from .vocabulary import MAX_TOKENS, MOTIONS, PROMPTS, build_tokenizer, save_tokenizer, word_level_vocab



@dataclass
class TrainConfig:
    """Every knob of a toy-prior training run (written into the model folder)."""

    seed: int = 0
    num_frames: int = 8
    size: int = 64
    train_clips: int = 10000
    eval_clips: int = 64
    vae_steps: int = 400
    vae_batch: int = 16
    vae_lr: float = 2e-3
    steps: int | None = None
    minutes: float = 75.0
    batch: int = 24
    lr: float = 2e-3
    weight_decay: float = 0.01
    warmup: int = 100
    prompt_dropout: float = 0.1
    sds_t_range: tuple[int, int] = (200, 950)
    sds_t_fraction: float = 0.5
    eval_every: int = 300
    unet_channels: tuple[int, int] = (32, 64)
    text_width: int = 64
    sources: list[str] = field(default_factory=list)


def _log_default(message: str) -> None:
    print(message, flush=True)


def build_models(config: TrainConfig):
    """Freshly initialised ``(vae, unet, text_encoder, scheduler)`` of the toy prior (seeded by the caller)."""
    from diffusers import AutoencoderKL, DDPMScheduler, UNet3DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    vae = AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=4, sample_size=config.size,
        down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4,
        block_out_channels=(8, 16, 32, 32), layers_per_block=1, norm_num_groups=8,
    )
    unet = UNet3DConditionModel(
        sample_size=config.size // 8, in_channels=4, out_channels=4,
        down_block_types=("CrossAttnDownBlock3D", "DownBlock3D"), up_block_types=("UpBlock3D", "CrossAttnUpBlock3D"),
        block_out_channels=config.unet_channels, layers_per_block=1, norm_num_groups=8,
        cross_attention_dim=config.text_width, attention_head_dim=4,
    )
    vocab, _ = word_level_vocab()
    text_encoder = CLIPTextModel(CLIPTextConfig(
        vocab_size=len(vocab), hidden_size=config.text_width, intermediate_size=2 * config.text_width,
        num_hidden_layers=2, num_attention_heads=4, max_position_embeddings=MAX_TOKENS,
        bos_token_id=0, eos_token_id=1, pad_token_id=1,
    ))
    # CLIP's token-embedding init (std 0.02) makes two-word prompts nearly identical (FACTS).
    torch.nn.init.normal_(text_encoder.get_input_embeddings().weight, std=1.0)
    scheduler = DDPMScheduler(
        num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
        clip_sample=False, prediction_type="epsilon",
    )
    return vae, unet, text_encoder, scheduler


def train_vae(vae, coverage: torch.Tensor, config: TrainConfig, generator: torch.Generator, log) -> None:
    """Fit the VAE on single frames of ``coverage (N, F, H, W)`` uint8: ink-weighted MSE + 1e-6 KL."""
    frames = coverage.reshape(-1, *coverage.shape[-2:])
    optimizer = torch.optim.AdamW(vae.parameters(), lr=config.vae_lr)
    vae.train()
    for step in range(config.vae_steps):
        index = torch.randint(frames.shape[0], (config.vae_batch,), generator=generator)
        ink = frames[index].float() / 255.0
        target = coverage_to_frames(frames[index]) * 2 - 1
        posterior = vae.encode(target).latent_dist
        recon = vae.decode(posterior.sample(generator=generator)).sample
        weight = 1.0 + 20.0 * F.max_pool2d(ink[:, None], 3, 1, 1)  # ink and its border matter most
        loss = (weight * (recon - target) ** 2).mean() + 1e-6 * posterior.kl().mean()
        loss.backward()
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        if step % 100 == 0 or step == config.vae_steps - 1:
            log(f"vae step {step}: loss {loss.item():.4f}")
    vae.eval()


def save_model(folder: Path, vae, unet, text_encoder, scheduler, config: TrainConfig, report: dict) -> Path:
    """Write the ModelScope layout (``model_index.json``, ``unet/``, ``vae/``, ``text_encoder/``,
    ``tokenizer/``, ``scheduler/``) plus :data:`DEFAULTS_FILE`, atomically."""
    from diffusers import __version__ as diffusers_version

    with atomic_dir(folder) as tmp:
        unet.save_pretrained(tmp / "unet")
        vae.save_pretrained(tmp / "vae")
        text_encoder.save_pretrained(tmp / "text_encoder")
        save_tokenizer(tmp / "tokenizer")
        scheduler.save_pretrained(tmp / "scheduler")
        index = {
            "_class_name": "TextToVideoSDPipeline", "_diffusers_version": diffusers_version,
            "scheduler": ["diffusers", "DDPMScheduler"], "text_encoder": ["transformers", "CLIPTextModel"],
            "tokenizer": ["transformers", "CLIPTokenizer"], "unet": ["diffusers", "UNet3DConditionModel"],
            "vae": ["diffusers", "AutoencoderKL"],
        }
        (tmp / "model_index.json").write_text(json.dumps(index, indent=2) + "\n")
        record = dict(TOY_DEFAULTS, num_frames=config.num_frames, size=config.size,
                      vocabulary=list(PROMPTS), held_out=list(HELD_OUT),
                      training=dict(config=asdict(config), **report))
        (tmp / DEFAULTS_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return folder


TOY_DEFAULTS = {
    "optim": {"steps": 80, "passes": "single", "lr_global": 0.01, "lr_delay_steps": 10,
              "guidance_scale_local": 30.0, "guidance_scale_global": 30.0},
    "guidance": {"guidance_scale": 30.0, "augment": False, "t_min": 200, "t_max": 900},
    "motion": {"scale_weight": 0.3, "rotation_weight": 0.05},
    "loss_weight_scale": 0.0625,
}
"""Run settings the toy prior needs (written into its folder; ``animate --model toy`` applies them
where the user set nothing): 8 frames at 64 px, 80 single-pass steps, the global path at the
target-guidance rate (LiveSketch's 1e-4 moves the affine a fraction of a pixel in 80 steps), no
augmentation (the prior never saw a crop), t in [200, 900), LiveSketch's scale and rotation
weights raised 6x / 5x so a spin or a size change is as cheap per step as a translation, and the
preset's LA / ARAP weights times 1/16: the paper's λ balance ModelScope's SDS gradient summed over
4 x 24 x 32 x 32 latents, the toy's sums over 4 x 8 x 8 x 8 (48x fewer) against regularisers over
3x fewer frames. Chosen from bench/toy_prior.py (README, "The toy prior")."""


def train_toy_prior(out: str | Path, config: TrainConfig, log: Callable[[str], None] = _log_default) -> Path:
    """Train the toy prior and write it to ``out`` (see module docstring). Returns the folder."""
    out = Path(out)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    folders = [Path(p) for p in config.sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    log(f"sketches: {len(shapes)} for training, {len(held_out)} held out ({', '.join(s.name for s in held_out)})")

    start = time.time()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the rasterizer's small per-clip calls are fastest (10x) on one thread
    coverage, labels = make_clips(shapes, config.train_clips, num_frames=config.num_frames, size=config.size, generator=generator)
    eval_coverage, eval_labels = make_clips(held_out or shapes, config.eval_clips, num_frames=config.num_frames,
                                            size=config.size, generator=generator, random_fraction=0.0)
    torch.set_num_threads(threads)
    log(f"clips: {len(labels)} training, {len(eval_labels)} held out, in {time.time() - start:.0f} s")

    vae, unet, text_encoder, scheduler = build_models(config)
    start = time.time()
    train_vae(vae, coverage, config, generator, log)
    latents_mean, latents_std = encode_clips(vae, coverage)
    vae.register_to_config(scaling_factor=float(1.0 / latents_mean.std()))
    scale = vae.config.scaling_factor
    latents_mean, latents_std = latents_mean * scale, latents_std * scale
    eval_latents = encode_clips(vae, eval_coverage)[0] * scale
    log(f"vae: {time.time() - start:.0f} s, scaling_factor {scale:.3f}")

    tokenizer = build_tokenizer()
    ids = tokenizer(list(PROMPTS) + [""], padding="max_length", max_length=MAX_TOKENS, return_tensors="pt").input_ids
    alphas = scheduler.alphas_cumprod.float()
    params = list(unet.parameters()) + list(text_encoder.parameters())
    optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    budget = config.steps if config.steps is not None else None
    deadline = time.time() + 60.0 * config.minutes
    report: dict = {}
    step, start = 0, time.time()
    unet.train(), text_encoder.train()
    while (step < budget) if budget is not None else (time.time() < deadline):
        # schedule: warm-up, then cosine over the step budget (or the time budget)
        progress = step / budget if budget is not None else (time.time() - start) / (60.0 * config.minutes)
        lr = config.lr * min(1.0, (step + 1) / config.warmup) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
        for group in optimizer.param_groups:
            group["lr"] = lr
        # batch: clips, prompts (some dropped), timesteps, noise
        index = torch.randint(labels.shape[0], (config.batch,), generator=generator)
        latents = latents_mean[index] + latents_std[index] * torch.randn(latents_mean[index].shape, generator=generator)
        latents = latents.permute(0, 2, 1, 3, 4)  # (B, C, F, h, w)
        prompt = labels[index].clone()
        prompt[torch.rand(config.batch, generator=generator) < config.prompt_dropout] = len(PROMPTS)
        t_all = torch.randint(0, 1000, (config.batch,), generator=generator)
        t_sds = torch.randint(*config.sds_t_range, (config.batch,), generator=generator)
        t = torch.where(torch.rand(config.batch, generator=generator) < config.sds_t_fraction, t_sds, t_all)
        noise = torch.randn(latents.shape, generator=generator)
        a = alphas[t].view(-1, 1, 1, 1, 1)
        noisy = a.sqrt() * latents + (1 - a).sqrt() * noise
        # forward, loss, backward, clip, step
        text = text_encoder(ids[prompt])[0]
        loss = F.mse_loss(unet(noisy, t, encoder_hidden_states=text).sample, noise)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        if step % 50 == 0:
            log(f"step {step}: loss {loss.item():.4f} lr {lr:.2e} ({(time.time() - start) / step:.2f} s/step)")
        if step % config.eval_every == 0:
            unet.eval(), text_encoder.eval()
            accuracy = classify_clips(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels, seed=config.seed)
            unet.train(), text_encoder.train()
            report = dict(steps=step, minutes=round((time.time() - start) / 60, 1), heldout_accuracy=accuracy)
            log(f"step {step}: held-out denoising-classification accuracy {accuracy:.3f}")
            save_model(out, vae, unet, text_encoder, scheduler, config, report)
    unet.eval(), text_encoder.eval()
    accuracy = classify_clips(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels, seed=config.seed)
    report = dict(steps=step, minutes=round((time.time() - start) / 60, 1), heldout_accuracy=accuracy)
    log(f"done: {step} steps, held-out accuracy {accuracy:.3f}")
    return save_model(out, vae, unet, text_encoder, scheduler, config, report)
