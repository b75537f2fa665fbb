"""Train the toy text-to-video prior: ``python -m sketchmotion.testing train-toy-prior OUT``.

Reads top to bottom (nanoGPT style):

1. synthetic clips (:mod:`.data`): training sketches and random strokes, 8 frames at 64 px;
2. the VAE (``AutoencoderKL``, 4 blocks: 64 px -> 8x8x4 latents) on single frames, ink-weighted
   MSE + a small KL; its ``scaling_factor`` set to 1 / std of the latents;
3. the clips encoded once (posterior mean and std); then the decoder alone refined on them
   (:func:`refine_decoder`: the encoder is frozen, so the latents the UNet learns and SDS encodes
   do not change; only the clips ``--method video`` decodes get sharper);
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

from ..errors import ConfigError
from ..io import atomic_dir
from ..pretrained.toy import DEFAULTS_FILE, model_defaults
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
    decoder_steps: int = 3000
    decoder_batch: int = 32
    decoder_lr: float = 1e-3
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


@dataclass
class FinetuneConfig:
    """A fine-tune of a trained toy prior's UNet and text encoder (:func:`finetune_toy_prior`) on
    fresh clips, with the ``focus`` motions over-sampled: ``focus_fraction`` of every batch."""

    seed: int = 7
    clips: int = 6000
    """Fresh clips of the whole vocabulary (balanced)."""
    focus: tuple[str, ...] = ("rotate",)
    """Motion kinds (:class:`~.vocabulary.Motion` ``kind``) over-sampled."""
    focus_clips: int = 3000
    """Fresh clips of the focus motions alone."""
    focus_fraction: float = 0.5
    steps: int | None = None
    minutes: float = 35.0
    batch: int = 24
    lr: float = 5e-4
    weight_decay: float = 0.01
    warmup: int = 50
    prompt_dropout: float = 0.1
    sds_t_range: tuple[int, int] = (200, 950)
    sds_t_fraction: float = 0.5
    eval_clips: int = 64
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


def denoising_loss(unet, text_encoder, ids: torch.Tensor, alphas: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
                   labels: torch.Tensor, config, generator: torch.Generator) -> torch.Tensor:
    """The noise-prediction loss of one batch: latents drawn from the posteriors ``mean, std (B, F, C, h, w)``
    (scaled), each clip's prompt ``labels (B,)`` (``config.prompt_dropout`` of them dropped to "",
    the last row of ``ids``), timesteps uniform on [0, 1000) or, for ``config.sds_t_fraction`` of the
    clips, on SDS's ``config.sds_t_range``; ModelScope's DDPM forward process (``alphas`` = its
    ``alphas_cumprod``)."""
    batch = labels.shape[0]
    latents = (mean + std * torch.randn(mean.shape, generator=generator)).permute(0, 2, 1, 3, 4)  # (B, C, F, h, w)
    prompt = labels.clone()
    prompt[torch.rand(batch, generator=generator) < config.prompt_dropout] = len(PROMPTS)
    t_all = torch.randint(0, 1000, (batch,), generator=generator)
    t_sds = torch.randint(*config.sds_t_range, (batch,), generator=generator)
    t = torch.where(torch.rand(batch, generator=generator) < config.sds_t_fraction, t_sds, t_all)
    noise = torch.randn(latents.shape, generator=generator)
    a = alphas[t].view(-1, 1, 1, 1, 1)
    noisy = a.sqrt() * latents + (1 - a).sqrt() * noise
    return F.mse_loss(unet(noisy, t, encoder_hidden_states=text_encoder(ids[prompt])[0]).sample, noise)


def _decoder_loss(vae, coverage: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
    """Ink-weighted MSE (as :func:`train_vae`'s) of ``vae.decode(latents)`` against ``coverage (N, H, W)`` uint8."""
    ink = coverage.float() / 255.0
    target = coverage_to_frames(coverage) * 2 - 1
    weight = 1.0 + 20.0 * F.max_pool2d(ink[:, None], 3, 1, 1)
    return (weight * (vae.decode(latents).sample - target) ** 2).mean()


@torch.no_grad()
def reconstruction_error(vae, coverage: torch.Tensor, batch: int = 256) -> float:
    """Mean ink-weighted MSE of the VAE's reconstruction (decoder of the posterior mean) of every
    frame of ``coverage (N, F, H, W)`` uint8 clips, on the training loss's scale (0 = exact)."""
    frames = coverage.reshape(-1, *coverage.shape[-2:])
    total = 0.0
    for begin in range(0, frames.shape[0], batch):
        chunk = frames[begin:begin + batch]
        latents = vae.encode(coverage_to_frames(chunk) * 2 - 1).latent_dist.mean
        total += float(_decoder_loss(vae, chunk, latents)) * chunk.shape[0]
    return total / frames.shape[0]


def _clips_on_one_thread(shapes, count: int, **kwargs) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`~.data.make_clips` on one torch thread (the rasterizer's small per-clip calls are
    fastest, ~10x, there), the caller's thread count restored after."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return make_clips(shapes, count, **kwargs)
    finally:
        torch.set_num_threads(threads)


def refine_decoder(vae, coverage: torch.Tensor, *, steps: int, batch: int, lr: float, generator: torch.Generator, log) -> None:
    """Train the decoder (and ``post_quant_conv``) of ``vae`` alone on frames of ``coverage (N, F, H, W)``
    uint8: posterior samples of the frozen encoder in, the ink-weighted MSE out; AdamW, warm-up
    then cosine. The encoder's weights are not touched, so every latent (the UNet's training data,
    what SDS encodes) stays bit for bit the same; the toy's 400 joint VAE steps leave a decoder that
    draws blobs, and this is what ``--method video`` sees of a sampled clip."""
    frames = coverage.reshape(-1, *coverage.shape[-2:])
    params = list(vae.decoder.parameters()) + list(vae.post_quant_conv.parameters())
    trained = {id(p) for p in params}
    frozen = [p for p in vae.parameters() if id(p) not in trained]
    for p in frozen:
        p.requires_grad_(False)
    optimizer = torch.optim.AdamW(params, lr=lr)
    vae.train()
    try:
        for step in range(steps):
            for group in optimizer.param_groups:
                group["lr"] = lr * min(1.0, (step + 1) / 50) * 0.5 * (1 + math.cos(math.pi * step / steps))
            chunk = frames[torch.randint(frames.shape[0], (batch,), generator=generator)]
            with torch.no_grad():
                latents = vae.encode(coverage_to_frames(chunk) * 2 - 1).latent_dist.sample(generator=generator)
            loss = _decoder_loss(vae, chunk, latents)
            loss.backward()
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)
            if step % 250 == 0 or step == steps - 1:
                log(f"decoder step {step}: loss {loss.item():.4f}")
    finally:
        for p in frozen:
            p.requires_grad_(True)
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
3x fewer frames. Chosen from bench/toy_prior.py (docs/toy-prior.md)."""


def train_toy_prior(out: str | Path, config: TrainConfig, log: Callable[[str], None] = _log_default) -> Path:
    """Train the toy prior and write it to ``out`` (see module docstring). Returns the folder."""
    out = Path(out)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    folders = [Path(p) for p in config.sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    log(f"sketches: {len(shapes)} for training, {len(held_out)} held out ({', '.join(s.name for s in held_out)})")

    start = time.time()
    coverage, labels = _clips_on_one_thread(shapes, config.train_clips, num_frames=config.num_frames, size=config.size,
                                            generator=generator)
    eval_coverage, eval_labels = _clips_on_one_thread(held_out or shapes, config.eval_clips, num_frames=config.num_frames,
                                                      size=config.size, generator=generator, random_fraction=0.0)
    log(f"clips: {len(labels)} training, {len(eval_labels)} held out, in {time.time() - start:.0f} s")

    vae, unet, text_encoder, scheduler = build_models(config)
    start = time.time()
    train_vae(vae, coverage, config, generator, log)
    latents_mean, latents_std = encode_clips(vae, coverage)
    vae.register_to_config(scaling_factor=float(1.0 / latents_mean.std()))
    scale = vae.config.scaling_factor
    latents_mean, latents_std = latents_mean * scale, latents_std * scale
    eval_latents = encode_clips(vae, eval_coverage)[0] * scale
    before = reconstruction_error(vae, eval_coverage)
    refine_decoder(vae, coverage, steps=config.decoder_steps, batch=config.decoder_batch, lr=config.decoder_lr,
                   generator=generator, log=log)
    decoder = dict(steps=config.decoder_steps, heldout_error_before=round(before, 4),
                   heldout_error_after=round(reconstruction_error(vae, eval_coverage), 4))
    log(f"vae: {time.time() - start:.0f} s, scaling_factor {scale:.3f}, held-out reconstruction error "
        f"{decoder['heldout_error_before']} -> {decoder['heldout_error_after']} after the decoder's refinement")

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
        # batch of clips, then the loss (prompts, timesteps, noise drawn inside), backward, clip, step
        index = torch.randint(labels.shape[0], (config.batch,), generator=generator)
        loss = denoising_loss(unet, text_encoder, ids, alphas, latents_mean[index], latents_std[index], labels[index], config, generator)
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
            report = dict(steps=step, minutes=round((time.time() - start) / 60, 1), heldout_accuracy=accuracy, decoder=decoder)
            log(f"step {step}: held-out denoising-classification accuracy {accuracy:.3f}")
            save_model(out, vae, unet, text_encoder, scheduler, config, report)
    unet.eval(), text_encoder.eval()
    accuracy = classify_clips(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels, seed=config.seed)
    report = dict(steps=step, minutes=round((time.time() - start) / 60, 1), heldout_accuracy=accuracy, decoder=decoder)
    log(f"done: {step} steps, held-out accuracy {accuracy:.3f}")
    return save_model(out, vae, unet, text_encoder, scheduler, config, report)


def _source_record(source: Path) -> tuple[dict, int, int]:
    """The :data:`DEFAULTS_FILE` record of a toy-layout folder (bounded and checked:
    :func:`~sketchmotion.pretrained.toy.model_defaults`) and its clip's ``(num_frames, size)``."""
    record = model_defaults(source)
    if "num_frames" not in record or "size" not in record:
        raise ConfigError(f"{source / DEFAULTS_FILE} must give num_frames and size (a folder of train-toy-prior)")
    return record, record["num_frames"], record["size"]


def refine_toy_decoder(source: str | Path, out: str | Path, *, sources: list[str], steps: int = 3000, clips: int = 2000,
                       batch: int = 32, lr: float = 1e-3, seed: int = 1, log: Callable[[str], None] = _log_default) -> Path:
    """Refine the decoder of an already-trained toy-layout folder ``source`` (:func:`refine_decoder`
    on ``clips`` fresh clips of the training recipe) and write the folder to ``out`` (may equal
    ``source``; written atomically). Only ``vae/`` changes; the UNet, text encoder and every latent
    stay as they were. The record (:data:`DEFAULTS_FILE`) gets ``training.decoder``: steps, seed and
    the held-out reconstruction error before and after. Returns the folder."""
    from diffusers import AutoencoderKL

    source, out = Path(source), Path(out)
    record, num_frames, size = _source_record(source)
    generator = torch.Generator().manual_seed(seed)
    folders = [Path(p) for p in sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    clip = dict(num_frames=num_frames, size=size, generator=generator)
    coverage, _ = _clips_on_one_thread(shapes, clips, **clip)
    eval_coverage, _ = _clips_on_one_thread(held_out or shapes, 64, random_fraction=0.0, **clip)
    vae = AutoencoderKL.from_pretrained(source / "vae", use_safetensors=True)  # never a pickle
    before = reconstruction_error(vae, eval_coverage)
    log(f"{len(coverage)} clips; held-out reconstruction error {before:.4f}")
    refine_decoder(vae, coverage, steps=steps, batch=batch, lr=lr, generator=generator, log=log)
    after = reconstruction_error(vae, eval_coverage)
    log(f"held-out reconstruction error {before:.4f} -> {after:.4f}")
    record.setdefault("training", {})["decoder"] = dict(steps=steps, clips=clips, seed=seed, heldout_error_before=round(before, 4),
                                                        heldout_error_after=round(after, 4))
    return _write_derived(source, out, {"vae": vae}, record)


def finetune_toy_prior(source: str | Path, out: str | Path, config: FinetuneConfig,
                       log: Callable[[str], None] = _log_default) -> Path:
    """Fine-tune the UNet and text encoder of the trained toy-layout folder ``source`` and write the
    folder to ``out`` (may equal ``source``; atomically). The loop is :func:`train_toy_prior`'s on
    fresh clips: warm-up then cosine over ``config.steps`` (or ``config.minutes``), AdamW, the same
    :func:`denoising_loss`; ``config.focus_fraction`` of every batch comes from clips of the
    ``config.focus`` motions. Why: the shipped run's spins were learned as a classifier (its
    prediction for "clockwise" and "counterclockwise" differed by ~1 %, against ~15 % for left and
    right), enough for SDS's gradient sign but not to sample a spin (``--method video``). The VAE
    is untouched, so every latent stays the same. The record (:data:`DEFAULTS_FILE`) gets
    ``training.finetune``: the config, steps, minutes and the held-out denoising-classification
    accuracy before and after. Returns the folder."""
    from ..pretrained import load_text_to_video

    source, out = Path(source), Path(out)
    record, num_frames, size = _source_record(source)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    folders = [Path(p) for p in config.sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    focus = [motion for motion in MOTIONS if motion.kind in config.focus]
    clip = dict(num_frames=num_frames, size=size, generator=generator)
    coverage, labels = _clips_on_one_thread(shapes, config.clips, **clip)
    focus_coverage, focus_labels = _clips_on_one_thread(shapes, config.focus_clips, motions=focus, **clip)
    focus_labels = torch.tensor([MOTIONS.index(focus[int(label)]) for label in focus_labels])
    eval_coverage, eval_labels = _clips_on_one_thread(held_out or shapes, config.eval_clips, random_fraction=0.0, **clip)
    components = load_text_to_video(source, device="cpu")
    vae, unet, text_encoder, tokenizer, scheduler = (components.vae, components.unet, components.text_encoder,
                                                     components.tokenizer, components.scheduler)
    scale = vae.config.scaling_factor
    (mean, std), (focus_mean, focus_std) = encode_clips(vae, coverage), encode_clips(vae, focus_coverage)
    mean, std, labels = torch.cat([mean, focus_mean]) * scale, torch.cat([std, focus_std]) * scale, torch.cat([labels, focus_labels])
    eval_latents = encode_clips(vae, eval_coverage)[0] * scale
    unet.eval(), text_encoder.eval()
    before = classify_clips(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels, seed=config.seed)
    log(f"{len(labels)} clips ({config.focus_clips} of {', '.join(config.focus)}); held-out accuracy {before:.3f}")

    ids = tokenizer(list(PROMPTS) + [""], padding="max_length", max_length=MAX_TOKENS, return_tensors="pt").input_ids
    alphas = scheduler.alphas_cumprod.float()
    params = list(unet.parameters()) + list(text_encoder.parameters())
    for p in params:
        p.requires_grad_(True)
    optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    budget, deadline = config.steps, time.time() + 60.0 * config.minutes
    focused = int(round(config.batch * config.focus_fraction))
    step, start = 0, time.time()
    unet.train(), text_encoder.train()
    while (step < budget) if budget is not None else (time.time() < deadline):
        progress = step / budget if budget is not None else (time.time() - start) / (60.0 * config.minutes)
        lr = config.lr * min(1.0, (step + 1) / config.warmup) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
        for group in optimizer.param_groups:
            group["lr"] = lr
        index = torch.cat([torch.randint(len(coverage), (config.batch - focused,), generator=generator),
                           len(coverage) + torch.randint(len(focus_coverage), (focused,), generator=generator)])
        loss = denoising_loss(unet, text_encoder, ids, alphas, mean[index], std[index], labels[index], config, generator)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        if step % 50 == 0:
            log(f"step {step}: loss {loss.item():.4f} lr {lr:.2e} ({(time.time() - start) / step:.2f} s/step)")
    unet.eval(), text_encoder.eval()
    after = classify_clips(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels, seed=config.seed)
    log(f"done: {step} steps, held-out accuracy {before:.3f} -> {after:.3f}")
    record.setdefault("training", {})["finetune"] = dict(config=asdict(config), steps=step, minutes=round((time.time() - start) / 60, 1),
                                                         heldout_accuracy_before=before, heldout_accuracy_after=after)
    return _write_derived(source, out, {"unet": unet, "text_encoder": text_encoder}, record)


def _write_derived(source: Path, out: Path, models: dict, record: dict) -> Path:
    """Write ``out`` (atomically; may be ``source``): ``source``'s folder with each ``models`` part
    (``{"vae": model}``) saved anew, without ``_name_or_path`` (the folder it was loaded from, a path
    of this machine) in its config, and ``record`` as :data:`DEFAULTS_FILE`."""
    import shutil

    with atomic_dir(out) as tmp:
        for item in source.iterdir():
            if item.name not in models:
                (shutil.copytree if item.is_dir() else shutil.copy2)(item, tmp / item.name)
        for name, model in models.items():
            model.save_pretrained(tmp / name)
            config_path = tmp / name / "config.json"
            data = json.loads(config_path.read_text())
            if data.pop("_name_or_path", None) is not None:
                config_path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        (tmp / DEFAULTS_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return out
