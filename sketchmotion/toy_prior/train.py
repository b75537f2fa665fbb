"""Train the toy text-to-video prior: ``python -m sketchmotion.testing train-toy-prior OUT``.

Reads top to bottom (nanoGPT style):

1. synthetic clips (:mod:`.data`): drawings of every style and random strokes moving in the
   vocabulary's twelve ways, 8 frames at 64 px, local motions weighted ``local_weight``;
2. the VAE (``AutoencoderKL``, 4 blocks: 64 px -> 8x8x4 latents) on single frames, ink-weighted
   MSE + a small KL; its ``scaling_factor`` set to 1 / std of the latents; the clips encoded once
   (posterior mean and std); then the decoder alone refined (:func:`refine_decoder`). A run with
   ``init`` (a trained toy folder, e.g. the shipped one) skips this stage and keeps that VAE: it
   fine-tunes the UNet and text encoder, the tokenizer grown by the new words (their embeddings
   drawn with std 1, the old ones kept);
3. the UNet (``UNet3DConditionModel``) and the text encoder (``CLIPTextModel`` on the word-level
   tokenizer) trained together on the noise-prediction loss (:func:`denoising_loss`): ModelScope's
   DDPM schedule, 10 % of prompts dropped to "", half of the timesteps from SDS's range; warm-up
   then cosine over ``steps``;
4. every ``eval_every`` steps the denoising-classification check (:func:`.check.classify_by_prompt`)
   on held-out drawings of every style, and the model folder written (atomically) in the
   ModelScope layout; every ``checkpoint_every`` steps the run's state (:mod:`.state`).

Everything is seeded. ``minutes`` (or ``until_step``) stops a run early with its state saved;
``resume`` continues it exactly: the same weights as a run that never stopped.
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

from ..errors import ConfigError, InputError
from ..geometry.deformations import LOCAL_KINDS
from ..io import atomic_dir
from ..pretrained.toy import DEFAULTS_FILE, model_defaults
from .check import classify_by_prompt, encode_clips
from .data import HELD_OUT, coverage_to_frames, load_shapes, make_clips
from .state import config_json, extend_token_embeddings, load_state, save_state, state_dir
from .vocabulary import MAX_TOKENS, MOTIONS, PROMPTS, build_tokenizer, save_tokenizer, word_level_vocab


@dataclass
class TrainConfig:
    """Every knob of a toy-prior training run (written into the model folder and its checkpoint)."""

    seed: int = 0
    num_frames: int = 8
    size: int = 64
    train_clips: int = 10000
    eval_clips: int = 96
    local_weight: float = 2.0
    """Weight of each local motion (sway, wave, flap, bounce) against 1 for each whole-drawing one
    in the clip mix (2.0: half of the clips are local)."""
    shadow_fraction: float = 0.0
    """Fraction of the training clips that are the rigid part of a sway, wave or flap alone, under
    the empty prompt (:func:`.data.make_clips`; 0: none)."""
    local_amplitude_floor: float = 1.0
    """Local motions' magnitudes times a factor drawn from [floor, 1] (1.0: the full ranges only;
    below 1 the clips run from barely moving to the full motion, see :func:`.data.sample_amount`)."""
    vae_steps: int = 400
    vae_batch: int = 16
    vae_lr: float = 2e-3
    decoder_steps: int = 3000
    decoder_batch: int = 32
    decoder_lr: float = 1e-3
    steps: int = 2400
    """Steps of the UNet stage: the learning-rate schedule's length."""
    minutes: float | None = None
    """Wall-clock budget of the UNet stage; the run stops there, resumable (None: no budget)."""
    batch: int = 24
    lr: float = 2e-3
    weight_decay: float = 0.01
    warmup: int = 100
    prompt_dropout: float = 0.1
    sds_t_range: tuple[int, int] = (200, 950)
    sds_t_fraction: float = 0.5
    eval_every: int = 300
    checkpoint_every: int = 50
    unet_channels: tuple[int, int] = (32, 64)
    text_width: int = 64
    init: str | None = None
    """A trained toy-layout folder to start from (VAE kept, UNet and text encoder fine-tuned)."""
    sources: list[str] = field(default_factory=list)


def check_config(config: TrainConfig) -> None:
    """Refuse data options out of range (before anything is written).

    Raises:
        InputError: ``local_amplitude_floor`` outside (0, 1] or ``shadow_fraction`` outside [0, 1).
    """
    if not 0.0 < config.local_amplitude_floor <= 1.0:
        raise InputError(f"--local-amplitude-floor must be in (0, 1], got {config.local_amplitude_floor:g}")
    if not 0.0 <= config.shadow_fraction < 1.0:
        raise InputError(f"--shadow-fraction must be in [0, 1), got {config.shadow_fraction:g}")


_RUN_ONLY = ("minutes",)
"""Config fields a resumed run may change (they bound this sitting, not the result)."""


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


def save_model(folder: Path, vae, unet, text_encoder, scheduler, config: TrainConfig, report: dict,
               base: dict | None = None) -> Path:
    """Write the ModelScope layout (``model_index.json``, ``unet/``, ``vae/``, ``text_encoder/``,
    ``tokenizer/``, ``scheduler/``) plus :data:`DEFAULTS_FILE`, atomically. ``base``: the training
    record of the folder a fine-tune started from (kept under ``training.base``)."""
    from diffusers import __version__ as diffusers_version

    from ..pretrained import quiet_progress_bars

    with quiet_progress_bars(), atomic_dir(folder) as tmp:
        for name, model in (("unet", unet), ("vae", vae), ("text_encoder", text_encoder)):
            model.save_pretrained(tmp / name)
            config_path = tmp / name / "config.json"
            data = json.loads(config_path.read_text())
            if data.pop("_name_or_path", None) is not None:  # a path of this machine, for a loaded model
                config_path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        save_tokenizer(tmp / "tokenizer")
        scheduler.save_pretrained(tmp / "scheduler")
        index = {
            "_class_name": "TextToVideoSDPipeline", "_diffusers_version": diffusers_version,
            "scheduler": ["diffusers", "DDPMScheduler"], "text_encoder": ["transformers", "CLIPTextModel"],
            "tokenizer": ["transformers", "CLIPTokenizer"], "unet": ["diffusers", "UNet3DConditionModel"],
            "vae": ["diffusers", "AutoencoderKL"],
        }
        (tmp / "model_index.json").write_text(json.dumps(index, indent=2) + "\n")
        training = dict(config=portable_config(config), **report)
        if base:
            training["base"] = base
        record = dict(TOY_DEFAULTS, num_frames=config.num_frames, size=config.size, vocabulary=list(PROMPTS),
                      held_out={style: list(names) for style, names in HELD_OUT.items()}, training=training)
        (tmp / DEFAULTS_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return folder


def portable_path(path: str) -> str:
    """``path`` relative to this checkout (``examples``, ``../shared/sketches/...``) where it lies in
    or beside it, else unchanged: a trained model's record names no path of the machine that trained it."""
    root = Path(__file__).resolve().parents[2]
    resolved = Path(path).resolve()
    for base, prefix in ((root, ""), (root.parent, "../")):
        if resolved.is_relative_to(base):
            return prefix + resolved.relative_to(base).as_posix()
    return path


def portable_config(config: TrainConfig) -> dict:
    """``asdict(config)`` with the folders (``sources``, ``init``) made :func:`portable_path`."""
    data = asdict(config)
    data["sources"] = [portable_path(p) for p in data["sources"]]
    if data["init"] is not None:
        data["init"] = portable_path(data["init"])
    return data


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


def _motion_weights(config: TrainConfig) -> list[float]:
    return [config.local_weight if motion.kind in LOCAL_KINDS else 1.0 for motion in MOTIONS]


def _prepare_data(config: TrainConfig, vae, generator: torch.Generator, log) -> dict:
    """The data stage (clips, and for a fresh run the VAE and its decoder's refinement): a dict of
    the encoded clips, ``vae`` weights when trained here, and the generator's state after it."""
    folders = [Path(p) for p in config.sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    log(f"drawings: {len(shapes)} for training, {len(held_out)} held out ({', '.join(s.name for s in held_out)})")
    start = time.time()
    clip = dict(num_frames=config.num_frames, size=config.size, generator=generator)
    coverage, labels = _clips_on_one_thread(shapes, config.train_clips, weights=_motion_weights(config),
                                            local_floor=config.local_amplitude_floor, shadow_fraction=config.shadow_fraction, **clip)
    eval_coverage, eval_labels = _clips_on_one_thread(held_out or shapes, config.eval_clips, random_fraction=0.0, **clip)
    log(f"clips: {len(labels)} training, {len(eval_labels)} held out, in {time.time() - start:.0f} s")
    data: dict = {}
    if config.init is None:
        start = time.time()
        train_vae(vae, coverage, config, generator, log)
        latents_mean = encode_clips(vae, coverage)[0]
        vae.register_to_config(scaling_factor=float(1.0 / latents_mean.std()))
        before = reconstruction_error(vae, eval_coverage)
        refine_decoder(vae, coverage, steps=config.decoder_steps, batch=config.decoder_batch, lr=config.decoder_lr,
                       generator=generator, log=log)
        data["decoder"] = dict(steps=config.decoder_steps, heldout_error_before=round(before, 4),
                               heldout_error_after=round(reconstruction_error(vae, eval_coverage), 4))
        data["vae"] = {name: value.clone() for name, value in vae.state_dict().items()}
        data["scaling_factor"] = float(vae.config.scaling_factor)
        log(f"vae: {time.time() - start:.0f} s, scaling_factor {vae.config.scaling_factor:.3f}, held-out reconstruction "
            f"error {data['decoder']['heldout_error_before']} -> {data['decoder']['heldout_error_after']} after the refinement")
    scale = vae.config.scaling_factor
    mean, std = encode_clips(vae, coverage)
    data.update(mean=mean * scale, std=std * scale, labels=labels, eval_latents=encode_clips(vae, eval_coverage)[0] * scale,
                eval_labels=eval_labels, generator=generator.get_state())
    return data


def _models(config: TrainConfig):
    """``(vae, unet, text_encoder, scheduler, base record)``: fresh (seeded) or loaded from ``config.init``
    with the text encoder's embeddings grown to the vocabulary."""
    torch.manual_seed(config.seed)
    if config.init is None:
        return (*build_models(config), None)
    from ..pretrained import load_text_to_video

    init = Path(config.init)
    components = load_text_to_video(init, device="cpu")
    record = json.loads((init / DEFAULTS_FILE).read_text())
    if (int(record["num_frames"]), int(record["size"])) != (config.num_frames, config.size):
        raise InputError(f"{init} was trained on {record['num_frames']} frames of {record['size']} px, not "
                         f"{config.num_frames} of {config.size}")
    extend_token_embeddings(components.text_encoder, len(word_level_vocab()[0]))
    return components.vae, components.unet, components.text_encoder, components.scheduler, record.get("training")


def saved_config(out: str | Path) -> TrainConfig:
    """The config of the run whose state is beside ``out`` (what ``--resume`` continues).

    Raises:
        InputError: there is no run to resume there.
    """
    path = state_dir(out) / "data.pt"
    if not path.is_file():
        raise InputError(f"nothing to resume: {path.parent} holds no run (start it without --resume)")
    saved = json.loads(load_state(path)["config"])
    return TrainConfig(**{name: tuple(value) if isinstance(value, list) and name != "sources" else value
                          for name, value in saved.items()})


def _check_resumable(saved: str, config: TrainConfig) -> None:
    """Refuse to resume a run under other settings (only :data:`_RUN_ONLY` fields may differ)."""
    old, new = json.loads(saved), json.loads(config_json(config))
    default = json.loads(config_json(TrainConfig()))  # a field added since the run started has its default there
    changed = [name for name in new if name not in _RUN_ONLY and old.get(name, default[name]) != new[name]]
    if changed:
        raise InputError(f"the run was started with other settings ({', '.join(changed)}); resume it with the same ones")


def train_toy_prior(out: str | Path, config: TrainConfig, log: Callable[[str], None] = _log_default, *,
                    resume: bool = False, until_step: int | None = None) -> Path:
    """Train the toy prior and write it to ``out`` (see module docstring). Returns the folder.

    The run's state lives in :func:`~.state.state_dir` ``(out)``. ``resume``: continue the run
    found there exactly (its data, weights, optimiser and RNG states; ``config`` must equal the
    run's but for ``minutes``). ``until_step``: stop after that step (as ``config.minutes`` does),
    the state saved, the model folder written.
    """
    check_config(config)
    out = Path(out)
    state = state_dir(out)
    checkpoint = None
    if resume:
        if not (state / "data.pt").is_file():
            raise InputError(f"nothing to resume: {state} holds no run (start it without --resume)")
        data = load_state(state / "data.pt")
        _check_resumable(data["config"], config)
        if (state / "checkpoint.pt").is_file():
            checkpoint = load_state(state / "checkpoint.pt")
            _check_resumable(checkpoint["config"], config)
    vae, unet, text_encoder, scheduler, base = _models(config)
    generator = torch.Generator().manual_seed(config.seed)
    if not resume:
        data = dict(_prepare_data(config, vae, generator, log), config=config_json(config))
        save_state(state / "data.pt", data)
    if "vae" in data:
        vae.load_state_dict(data["vae"])
        vae.register_to_config(scaling_factor=data["scaling_factor"])
    vae.eval()
    decoder = data.get("decoder") or {}
    mean, std, labels = data["mean"], data["std"], data["labels"]
    eval_latents, eval_labels = data["eval_latents"], data["eval_labels"]

    tokenizer = build_tokenizer()
    ids = tokenizer(list(PROMPTS) + [""], padding="max_length", max_length=MAX_TOKENS, return_tensors="pt").input_ids
    alphas = scheduler.alphas_cumprod.float()
    params = list(unet.parameters()) + list(text_encoder.parameters())
    for p in params:
        p.requires_grad_(True)
    optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    step, report = 0, {}
    generator.set_state(data["generator"])
    if checkpoint is not None:
        unet.load_state_dict(checkpoint["unet"])
        text_encoder.load_state_dict(checkpoint["text_encoder"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        generator.set_state(checkpoint["generator"])
        torch.set_rng_state(checkpoint["torch_rng"])
        step, report = int(checkpoint["step"]), json.loads(checkpoint["report"])
        log(f"resumed at step {step} of {config.steps}")
    earlier = float(report.get("minutes", 0.0))

    def evaluate() -> dict:
        unet.eval(), text_encoder.eval()
        accuracy, per_prompt = classify_by_prompt(unet, text_encoder, tokenizer, scheduler, eval_latents, eval_labels,
                                                  seed=config.seed)
        unet.train(), text_encoder.train()
        log(f"step {step}: held-out denoising-classification accuracy {accuracy:.3f} ("
            + ", ".join(f"{prompt} {value:.2f}" for prompt, value in per_prompt.items()) + ")")
        return dict(heldout_accuracy=accuracy, heldout_accuracy_per_prompt=per_prompt)

    def save_checkpoint() -> None:
        save_state(state / "checkpoint.pt", dict(
            step=step, unet=unet.state_dict(), text_encoder=text_encoder.state_dict(), optimizer=optimizer.state_dict(),
            generator=generator.get_state(), torch_rng=torch.get_rng_state(), config=config_json(config),
            report=json.dumps(dict(report, minutes=minutes()))))

    def minutes() -> float:
        return round(earlier + (time.time() - start) / 60, 1)

    deadline = None if config.minutes is None else time.time() + 60.0 * config.minutes
    start, start_step = time.time(), step
    stop = config.steps if until_step is None else min(config.steps, until_step)
    unet.train(), text_encoder.train()
    while step < stop and (deadline is None or time.time() < deadline):
        lr = config.lr * min(1.0, (step + 1) / config.warmup) * 0.5 * (1 + math.cos(math.pi * step / config.steps))
        for group in optimizer.param_groups:
            group["lr"] = lr
        index = torch.randint(labels.shape[0], (config.batch,), generator=generator)
        loss = denoising_loss(unet, text_encoder, ids, alphas, mean[index], std[index], labels[index], config, generator)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        if step % 50 == 0:
            log(f"step {step}: loss {loss.item():.4f} lr {lr:.2e} ({(time.time() - start) / (step - start_step):.2f} s/step)")
        if step % config.eval_every == 0 and step < config.steps:
            report = dict(steps=step, minutes=minutes(), decoder=decoder, **evaluate())
            save_model(out, vae, unet, text_encoder, scheduler, config, report, base)
        if step % config.checkpoint_every == 0:
            save_checkpoint()
    unet.eval(), text_encoder.eval()
    report = dict(steps=step, minutes=minutes(), decoder=decoder, **evaluate())
    save_checkpoint()
    if step < config.steps:
        log(f"stopped at step {step} of {config.steps}; continue with --resume")
    else:
        log(f"done: {step} steps, held-out accuracy {report['heldout_accuracy']:.3f}")
    return save_model(out, vae, unet, text_encoder, scheduler, config, report, base)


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
