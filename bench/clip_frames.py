"""How many frames does the toy world's clip need? The judge's reading and a guidance call's cost per frame count.

    .venv/bin/python bench/clip_frames.py [--frames 4,6,8,12,16] [--repeats 3] [--calls 5] [--threads 1]

Two measurements decide the toy prior's native clip length (``num_frames`` in its record):

1. **Is the motion there?** Synthetic clips of every vocabulary motion (the training recipe,
   :func:`sketchmotion.toy_prior.data.motion_clip`, magnitudes drawn as in training, 1 px of noise)
   on the prior's held-out drawings of every style are read by the model-free judge
   (:func:`sketchmotion.evaluation.judge_motion`); a clip counts when its best-scoring prompt is the
   true one and reaches the detector's threshold. A period needs enough frames: two hops of a
   bounce and a sway's swing right and left must both be sampled.
2. **What it costs.** One SDS guidance call of the shipped toy UNet (classifier-free pair, batch 2)
   at 64 px on ``F`` frames, forward and the vector-Jacobian product back to the latents, in CPU
   seconds (``time.process_time``: other load does not count), median of ``--calls``.

The prior is trained at one length; the UNet's temporal layers run at any ``F``, so the cost row is
what a prior trained at that length would pay per step.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.evaluation.motion_judge import judge_motion  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.toy_prior.data import load_shapes, motion_clip, place, sample_amount  # noqa: E402
from sketchmotion.toy_prior.vocabulary import MOTIONS, PROMPTS  # noqa: E402

FOLDERS = (ROOT / "examples", ROOT.parent / "shared" / "sketches" / "livesketch",
           ROOT.parent / "shared" / "sketches" / "heroicons-outline", ROOT.parent / "shared" / "sketches" / "bootstrap-icons")


def judged_accuracy(num_frames: int, repeats: int, noise: float = 1.0, seed: int = 0) -> tuple[float, dict[str, float]]:
    """(overall, per prompt) fraction of synthetic held-out clips the judge reads as their motion."""
    generator = torch.Generator().manual_seed(seed)
    shapes = load_shapes([folder for folder in FOLDERS if folder.is_dir()], held_out=True)
    hits = {prompt: [0, 0] for prompt in PROMPTS}
    for shape in shapes:
        for motion in MOTIONS:
            for _ in range(repeats):
                placed, _, _ = place(shape, generator)
                clip = motion_clip(motion, placed[None], sample_amount(motion, 1, generator), num_frames)[0]
                clip[1:] += noise * torch.randn(clip[1:].shape, generator=generator)
                verdict = judge_motion(clip)
                hits[motion.prompt][0] += int(verdict["best"] == motion.prompt and verdict["scores"][motion.prompt] >= 1.0)
                hits[motion.prompt][1] += 1
    per_prompt = {prompt: ok / max(total, 1) for prompt, (ok, total) in hits.items()}
    return sum(ok for ok, _ in hits.values()) / max(sum(total for _, total in hits.values()), 1), per_prompt


def guidance_call_seconds(components, num_frames: int, calls: int) -> float:
    """Median CPU seconds of one classifier-free UNet call and its backward to the latents at ``num_frames``."""
    unet = components.unet
    config = unet.config
    size = int(config.sample_size)
    text = torch.randn(2, 8, int(config.cross_attention_dim))
    times = []
    for index in range(calls + 1):
        latents = torch.randn(1, int(config.in_channels), num_frames, size, size, requires_grad=True)
        start = time.process_time()
        noise = unet(latents.expand(2, -1, -1, -1, -1), torch.tensor([500, 500]), encoder_hidden_states=text).sample
        noise.pow(2).sum().backward()
        if index:  # the first call warms up
            times.append(time.process_time() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", default="4,6,8,12,16")
    parser.add_argument("--repeats", type=int, default=3, help="clips per (drawing, motion)")
    parser.add_argument("--calls", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(TOY_MODEL, device="cpu")
    frames = [int(f) for f in args.frames.split(",")]
    rows = []
    for count in frames:
        overall, per_prompt = judged_accuracy(count, args.repeats)
        seconds = guidance_call_seconds(components, count, args.calls)
        worst = min(per_prompt, key=per_prompt.get)
        rows.append((count, overall, worst, per_prompt[worst], seconds))
        print(f"F={count}: judged {overall:.1%} (worst {worst} {per_prompt[worst]:.0%}), guidance call {seconds * 1e3:.0f} ms CPU",
              flush=True)
    base = next((r[4] for r in rows if r[0] == 8), rows[0][4])
    print("\n| frames | synthetic clips read as their motion | worst prompt | guidance call (CPU ms) | × 8 frames |")
    print("|---|---|---|---|---|")
    for count, overall, worst, worst_rate, seconds in rows:
        print(f"| {count} | {overall:.1%} | {worst} ({worst_rate:.0%}) | {seconds * 1e3:.0f} | {seconds / base:.2f} |")


if __name__ == "__main__":
    main()
