"""Train the toy judges: ``python -m sketchmotion.testing train-toy-clip OUT`` / ``train-toy-xclip OUT``.

Reads top to bottom (nanoGPT style), the same loop for both:

1. judged clips (:mod:`.data`) of the toy prior's training drawings and random ones, from the
   judge's own seed, and held-out clips of the prior's held-out drawings (its checks);
2. the network (:mod:`.models`), seeded;
3. steps of AdamW, warm-up then cosine over ``steps``, gradient clipping; the loss per judge:

   * **X-CLIP**: the video-text contrastive loss against the whole vocabulary: X-CLIP's own
     ``logits_per_video`` of each clip against every prompt, cross-entropy with its motion's (the
     batch's texts are the vocabulary, so every other prompt is a negative);
   * **CLIP**: an image-image contrastive loss (InfoNCE both ways) on ``get_image_features``: two
     frames of one clip (often its still frame 0 and a moved frame) are a positive pair, frames of
     other drawings in the batch the negatives (another clip of the same drawing is neither). Only
     the vocabulary's motions are shown; nothing in the loss mentions a distortion, so how the
     consistency answers to one is measured (:mod:`.check`), not trained;

4. every ``eval_every`` steps the held-out check (X-CLIP top-1 / CLIP AUC), the judge's folder
   written (atomically) and the checkpoint ``OUT.state/checkpoint.pt`` saved.

Everything is seeded (data, initialisation, batches). ``steps`` fixes the run; ``minutes`` only
bounds this sitting: the run stops at a checkpoint and ``--resume`` continues it exactly (the same
weights as an uninterrupted run). Checkpoints hold tensors, numbers and strings only and are read
with ``weights_only=True``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import torch
import torch.nn.functional as F

from ..errors import InputError
from ..io import atomic_path
from ..toy_prior.data import load_shapes
from ..toy_prior.train import portable_path
from ..toy_prior.vocabulary import MAX_TOKENS, PROMPTS
from .data import JudgeClips, judge_clips, normalised_pixels
from .models import JUDGE_SIZE, NORMALISATION, build_judge_tokenizer, build_toy_clip, build_toy_xclip, save_judge

MAX_CHECKPOINT_BYTES = 256 << 20
"""Largest checkpoint read back (256 MiB; a toy judge's is ~10 MB): a bigger file is not ours."""


@dataclass
class JudgeTrainConfig:
    """Every knob of a judge's training run (written into its folder's record)."""

    kind: str = "xclip"
    seed: int = 12
    steps: int = 3000
    minutes: float | None = None
    """Stop (at a checkpoint) after this many minutes of this sitting; ``--resume`` goes on. Not part of the run."""
    train_clips: int = 6000
    eval_clips: int = 96
    random_fraction: float = 0.3
    frame_counts: tuple[int, ...] = (8, 12, 16, 24)
    batch: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.05
    warmup: int = 100
    eval_every: int = 250
    width: int = 64
    layers: int = 3
    patch: int = 64
    projection: int = 64
    text_width: int = 32
    text_layers: int = 1
    text_frozen_steps: int = 0
    """X-CLIP: steps during which the text tower, its projection and the prompt generator stay at their
    initialisation (fixed, distinct prompt embeddings the video side learns to meet); after them they
    train at ``text_lr_scale`` times the rate."""
    text_lr_scale: float = 0.1
    sources: list[str] = field(default_factory=list)


def xclip_config(**overrides: Any) -> JudgeTrainConfig:
    """The toy X-CLIP's run: 16,000 clips; each frame one 64 px patch (a linear embedding of the whole
    frame: a from-scratch ViT with 16 px patches had not learned where a drawing is after 300 steps,
    the whole-frame embedding learns it at once); the text side fixed for its first 1,200 of 4,800 steps.
    Held-out zero-shot top-1 on 432 clips of the held-out drawings (three seeded sets of 144): 0.840
    with 8,000 clips and 2,400 steps, 0.868 with 8,000 and 4,800, 0.900 with 16,000 and 4,800 (shipped)."""
    base = JudgeTrainConfig(steps=4800, train_clips=16000, lr=1e-3, warmup=50, text_frozen_steps=1200)
    return replace(base, **overrides)


def clip_config(**overrides: Any) -> JudgeTrainConfig:
    """The toy CLIP's run: 8 px patches (a drawing's identity is in its details), the 8 frames of
    8-frame runs (frame 0, the still drawing, always among them), half the drawings random; its
    text tower is never trained."""
    base = JudgeTrainConfig(kind="clip", seed=11, steps=1500, train_clips=4000, random_fraction=0.5, frame_counts=(8,),
                            batch=48, patch=8, text_width=16)
    return replace(base, **overrides)


def _log_default(message: str) -> None:
    print(message, flush=True)


def build_judge(config: JudgeTrainConfig) -> Any:
    """The freshly initialised network of ``config.kind`` (seeded by the caller)."""
    if config.kind == "clip":
        model = build_toy_clip(width=config.width, layers=config.layers, patch=config.patch, projection=config.projection,
                               text_width=config.text_width)
        model.text_model.requires_grad_(False)  # never trained (see build_toy_clip)
        model.text_projection.requires_grad_(False)
        return model
    return build_toy_xclip(width=config.width, layers=config.layers, patch=config.patch, projection=config.projection,
                           text_width=config.text_width, text_layers=config.text_layers)


def _text_side(model: Any) -> list[torch.nn.Parameter]:
    """X-CLIP's text tower, text projection and prompt generator (see ``text_frozen_steps``)."""
    return [*model.text_model.parameters(), *model.text_projection.parameters(), *model.prompts_generator.parameters()]


# ----------------------------------------------------------------------------------------------
# Losses


def image_embeddings(model: Any, pixels: torch.Tensor) -> torch.Tensor:
    """L2-normalised CLIP image embeddings ``(N, D)`` of ``pixels (N, 3, H, W)`` (with gradient)."""
    output = model.get_image_features(pixel_values=pixels)
    features = output if isinstance(output, torch.Tensor) else output.pooler_output
    return F.normalize(features, dim=-1)


def clip_loss(model: Any, clips: JudgeClips, index: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Image-image InfoNCE of the batch ``index (B,)``: frames ``a`` and ``b != a`` of each clip (``a``
    the still frame 0 half of the time) are positives; pairs of one drawing off the diagonal are masked."""
    frames = clips.coverage.shape[1]
    batch = index.shape[0]
    first = torch.randint(frames, (batch,), generator=generator)
    first = torch.where(torch.rand(batch, generator=generator) < 0.5, torch.zeros_like(first), first)
    second = (first + 1 + torch.randint(frames - 1, (batch,), generator=generator)) % frames
    mean, std = NORMALISATION["clip"]
    rows = torch.arange(batch)
    pixels = normalised_pixels(torch.cat([clips.coverage[index, first], clips.coverage[index, second]]), mean, std)
    embedded = image_embeddings(model, pixels)
    logits = model.logit_scale.clamp(max=math.log(100.0)).exp() * embedded[:batch] @ embedded[batch:].T
    drawings = clips.drawings[index]
    same = (drawings[:, None] == drawings[None, :]) & ~torch.eye(batch, dtype=torch.bool)
    logits = logits.masked_fill(same, float("-inf"))
    return 0.5 * (F.cross_entropy(logits, rows) + F.cross_entropy(logits.T, rows))


class _Prompts:
    """The vocabulary tokenized once: ``input_ids`` and ``attention_mask`` ``(len(PROMPTS), MAX_TOKENS)``."""

    def __init__(self) -> None:
        tokens = build_judge_tokenizer()(list(PROMPTS), padding="max_length", max_length=MAX_TOKENS, return_tensors="pt")
        self.input_ids, self.attention_mask = tokens.input_ids, tokens.attention_mask


def xclip_logits(model: Any, prompts: _Prompts, coverage: torch.Tensor) -> torch.Tensor:
    """X-CLIP's ``logits_per_video (N, len(PROMPTS))`` of clips ``coverage (N, K, H, W)`` uint8."""
    mean, std = NORMALISATION["xclip"]
    output = model(input_ids=prompts.input_ids, attention_mask=prompts.attention_mask,
                   pixel_values=normalised_pixels(coverage, mean, std))
    return output.logits_per_video


def xclip_loss(model: Any, prompts: _Prompts, clips: JudgeClips, index: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of each clip's ``logits_per_video`` against the whole vocabulary, its motion the target."""
    return F.cross_entropy(xclip_logits(model, prompts, clips.coverage[index]), clips.labels[index])


# ----------------------------------------------------------------------------------------------
# Held-out checks during training (the tests measure the shipped weights through the processors)


@torch.no_grad()
def heldout_report(model: Any, config: JudgeTrainConfig, clips: JudgeClips, prompts: _Prompts | None) -> dict[str, float]:
    """X-CLIP: ``{"heldout_top1"}``, the fraction of held-out clips whose best prompt is their own;
    CLIP: ``{"heldout_auc"}``, the AUC of each clip's consistency (frame 0 against every frame) over
    the consistency of that frame 0 against the clips of other drawings."""
    from .check import roc_auc

    model.eval()
    try:
        if config.kind == "xclip":
            assert prompts is not None
            logits = torch.cat([xclip_logits(model, prompts, clips.coverage[begin:begin + 32]) for begin in range(0, len(clips), 32)])
            return {"heldout_top1": float((logits.argmax(1) == clips.labels).float().mean())}
        mean, std = NORMALISATION["clip"]
        frames = clips.coverage.shape[1]
        embedded = torch.cat([image_embeddings(model, normalised_pixels(clips.coverage[begin:begin + 16].flatten(0, 1), mean, std))
                              for begin in range(0, len(clips), 16)]).view(len(clips), frames, -1)
        consistency = torch.einsum("id,jfd->ijf", embedded[:, 0], embedded).mean(-1)  # (still of i, clip j)
        other = clips.drawings[:, None] != clips.drawings[None, :]
        return {"heldout_auc": roc_auc(consistency.diagonal(), consistency[other])}
    finally:
        model.train()


# ----------------------------------------------------------------------------------------------
# Checkpoints


def state_dir(out: str | Path) -> Path:
    """The folder beside the judge's folder ``out`` that holds its run's checkpoint: ``out.state``."""
    out = Path(out)
    return out.with_name(out.name + ".state")


def _run_key(config: JudgeTrainConfig) -> str:
    """The config as JSON without ``minutes`` (a sitting's bound, not part of the run)."""
    data = asdict(config)
    data.pop("minutes")
    return json.dumps(data, sort_keys=True)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """``torch.save`` of tensors, numbers and strings through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: Path, config: JudgeTrainConfig) -> dict[str, Any]:
    """Read a checkpoint of the run ``config`` describes (``weights_only=True``, size checked first).

    Raises:
        InputError: too large, unreadable, or made by another configuration.
    """
    size = path.stat().st_size
    if size > MAX_CHECKPOINT_BYTES:
        raise InputError(f"{path} is {size} bytes, more than a toy judge's checkpoint; not resuming")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError, RuntimeError, EOFError ... for a foreign or damaged file
        raise InputError(f"cannot read {path} as a toy judge's checkpoint: {exc}") from None
    if not isinstance(payload, dict) or "config" not in payload:
        raise InputError(f"{path} is not a toy judge's checkpoint")
    if payload["config"] != _run_key(config):
        raise InputError(f"{path} was made with another configuration; start over without --resume or use the same options")
    return payload


def portable_config(config: JudgeTrainConfig) -> dict[str, Any]:
    """``asdict(config)`` with ``sources`` made :func:`~sketchmotion.toy_prior.train.portable_path`
    (as the toy prior's record does)."""
    data = asdict(config)
    data["sources"] = [portable_path(p) for p in data["sources"]]
    return data


# ----------------------------------------------------------------------------------------------
# The run


def train_judge(out: str | Path, config: JudgeTrainConfig, *, resume: bool = False, until_step: int | None = None,
                log: Callable[[str], None] = _log_default) -> Path | None:
    """Train the judge ``config.kind`` into the folder ``out`` (see the module docstring).

    Returns the folder when the run has all its ``steps``, None when ``config.minutes`` or
    ``until_step`` (stop this sitting once that many steps are done) stopped it first: its
    checkpoint is saved, run again with ``resume=True``. Raises :class:`InputError` for a
    checkpoint of another run, or ``resume`` without one.
    """
    if config.kind not in NORMALISATION:
        raise InputError(f"unknown judge {config.kind!r}: use clip or xclip")
    out = Path(out)
    checkpoint_path = state_dir(out) / "checkpoint.pt"
    if resume and not checkpoint_path.is_file():
        raise InputError(f"nothing to resume: {checkpoint_path} does not exist")
    started = time.time()
    data_generator = torch.Generator().manual_seed(config.seed)
    folders = [Path(p) for p in config.sources]
    shapes, held_out = load_shapes(folders), load_shapes(folders, held_out=True)
    clips = judge_clips(shapes, config.train_clips, size=JUDGE_SIZE, generator=data_generator,
                        random_fraction=config.random_fraction, frame_counts=config.frame_counts)
    heldout = judge_clips(held_out or shapes, config.eval_clips, size=JUDGE_SIZE, generator=data_generator,
                          random_fraction=0.0, scene_fraction=0.0, frame_counts=config.frame_counts)
    log(f"{config.kind}: {len(shapes)} training drawings (+ random), {len(held_out)} held out "
        f"({', '.join(s.name for s in held_out)}); {len(clips)} clips + {len(heldout)} held-out in {time.time() - started:.0f} s")

    torch.manual_seed(config.seed)
    model = build_judge(config)
    params = [p for p in model.parameters() if p.requires_grad]
    text = _text_side(model) if config.kind == "xclip" else []
    text_ids = {id(p) for p in text}
    log(f"{config.kind}: {sum(p.numel() for p in model.parameters()) / 1e3:.0f} k parameters "
        f"({sum(p.numel() for p in params) / 1e3:.0f} k trained)")
    groups = [{"params": [p for p in params if id(p) not in text_ids], "scale": 1.0}]
    if text:
        groups.append({"params": text, "scale": config.text_lr_scale})
    optimizer = torch.optim.AdamW(groups, lr=config.lr, weight_decay=config.weight_decay)
    generator = torch.Generator().manual_seed(config.seed + 1)
    prompts = _Prompts() if config.kind == "xclip" else None
    step, report, history = 0, {}, []
    if resume:
        state = load_checkpoint(checkpoint_path, config)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        step, report, history = int(state["step"]), dict(state["report"]), list(state["history"])
        log(f"{config.kind}: resumed at step {step} of {config.steps}")

    def checkpoint() -> None:
        save_checkpoint(checkpoint_path, {
            "step": step, "model": model.state_dict(), "optimizer": optimizer.state_dict(), "generator": generator.get_state(),
            "torch_rng": torch.get_rng_state(), "config": _run_key(config), "report": report, "history": history,
        })

    def write_folder() -> None:
        record = {"judge": config.kind, "size": JUDGE_SIZE, "vocabulary": list(PROMPTS),
                  "held_out": sorted(s.name for s in held_out), "training": dict(config=portable_config(config), **report)}
        save_judge(out, config.kind, model, record)

    sitting = tick = time.time()
    model.train()
    while step < config.steps:
        out_of_time = config.minutes is not None and time.time() - sitting > 60.0 * config.minutes
        if out_of_time or (until_step is not None and step >= until_step):
            checkpoint()
            log(f"{config.kind}: stopped at step {step} of {config.steps}; continue with --resume")
            return None
        # schedule: warm-up, then cosine over the run's steps
        lr = config.lr * min(1.0, (step + 1) / config.warmup) * 0.5 * (1 + math.cos(math.pi * step / config.steps))
        for group in optimizer.param_groups:
            group["lr"] = lr * group["scale"]
        for p in text:  # the text side joins after its frozen steps (a function of the step: resumable)
            p.requires_grad_(step >= config.text_frozen_steps)
        # batch, loss, backward, clip, step
        index = torch.randint(len(clips), (config.batch,), generator=generator)
        if config.kind == "xclip":
            loss = xclip_loss(model, prompts, clips, index)
        else:
            loss = clip_loss(model, clips, index, generator)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        if step % 50 == 0:
            log(f"{config.kind} step {step}: loss {loss.item():.4f} lr {lr:.2e} ({(time.time() - tick) / 50:.2f} s/step)")
            tick = time.time()
        if step % config.eval_every == 0 or step == config.steps:
            measured = heldout_report(model, config, heldout, prompts)
            history.append({"step": step, **measured})
            report = {"steps": step, **measured, "history": history}
            log(f"{config.kind} step {step}: held-out " + ", ".join(f"{k} {v:.3f}" for k, v in measured.items()))
            write_folder()
            checkpoint()
    return out
