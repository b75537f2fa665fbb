"""Which way does the toy prior's SDS gradient push a still drawing? Its direction against every motion's.

    .venv/bin/python bench/toy_sds_direction.py [--model toy|FOLDER] [--drawings fish_scaled1,home,house-door-fill]
        [--prompts local|all|"swaying,waving"] [--draws 48] [--threads 1]

SDS starts from the still drawing. For each held-out drawing and prompt, the drawing is repeated
over the prior's 8 frames, rendered as ``animate --model toy`` renders it and guided by the toy's
own settings (guidance 30, t in [200, 900), no augmentation); the SDS gradient with respect to the
control points ``(F, P, 2)`` is averaged over ``--draws`` seeded draws of timestep and noise. A step
of gradient descent moves the points along ``-g``. Each vocabulary motion's tangent at the still
drawing (its clip at 5 % of its mid training amplitude, minus the still drawing, per unit of
amplitude) is compared with ``-g``: the cosine of the two ``(F * P * 2)`` vectors, and the prompted
motion's rank among the twelve. A prior that pulls a still drawing toward the prompted motion
gives it the largest cosine; one that only classifies finished clips may not.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from toy_prior import find_drawing  # noqa: E402  (bench/toy_prior.py: examples/ first, then the shared corpus)
from sketchmotion.guidance import SDSGuidance  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.optim.model_defaults import apply_model_defaults  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.render import coverage_to_rgb, rasterize  # noqa: E402
from sketchmotion.svg.reader import load_sketch  # noqa: E402
from sketchmotion.toy_prior.data import _range, motion_clip  # noqa: E402
from sketchmotion.toy_prior.vocabulary import LOCAL_PROMPTS, MOTIONS, PROMPTS, motion_of  # noqa: E402


def tangents(points: torch.Tensor, num_frames: int) -> torch.Tensor:
    """``(M, F, P, 2)`` px per unit amplitude: each vocabulary motion's clip at 5 % of its mid
    amplitude minus the still drawing (scale: the factor's distance from 1)."""
    rows = []
    for motion in MOTIONS:
        low, high = _range(motion)
        mid = (low + high) / 2
        if motion.kind == "scale":
            amount = 1 + 0.05 * (mid - 1)
        else:
            amount = 0.05 * mid
        clip = motion_clip(motion, points[None], torch.tensor([amount], dtype=points.dtype), num_frames)[0]
        rows.append(clip - points[None])
    return torch.stack(rows)


def sds_direction(components, config: RunConfig, sketch, draws: int, seed: int = 0) -> torch.Tensor:
    """``-E[g]`` ``(F, P, 2)`` px: the mean descent direction of the SDS gradient at the still drawing
    (``draws`` seeded draws of timestep and noise at the run's local guidance scale)."""
    guidance = SDSGuidance(components, config.prompt, config=dataclasses.replace(config.guidance, keep_text_encoder=True))
    frames, size = config.optim.num_frames, config.optim.render_size
    total = torch.zeros(frames, *sketch.points.shape)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(draws):
        points = sketch.points.float()[None].repeat(frames, 1, 1).requires_grad_(True)
        rgb = coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, size, canvas_size=sketch.canvas_size))
        guidance(rgb, 0, guidance_scale=config.optim.guidance_scale_local, generator=generator).loss.backward()
        total += points.grad
    return -total / draws


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default=TOY_MODEL, help="'toy' (shipped) or a toy-layout folder")
    parser.add_argument("--drawings", default="fish_scaled1,home,house-door-fill")
    parser.add_argument("--prompts", default="local", help="local, all, or comma-separated prompts")
    parser.add_argument("--draws", type=int, default=48)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(args.model, device="cpu")
    prompts = LOCAL_PROMPTS if args.prompts == "local" else PROMPTS if args.prompts == "all" else \
        tuple(p.strip() for p in args.prompts.split(","))
    short = [p.replace("moving ", "").replace("spinning ", "spin-")[:9] for p in PROMPTS]
    print(f"model: {args.model}; {args.draws} draws per row; cosine of -E[SDS gradient] with each motion's tangent\n")
    print("| drawing | prompt | " + " | ".join(short) + " | rank |")
    print("|---|---|" + "---|" * (len(PROMPTS) + 1))
    ranks = {}
    for name in args.drawings.split(","):
        path = find_drawing(name.strip())
        for prompt in prompts:
            config = RunConfig(sketch=str(path), prompt=prompt, model=args.model, device="cpu")
            config, _ = apply_model_defaults(config, given={}, preset_chosen=False)
            sketch = load_sketch(path, canvas_size=config.canvas_size, max_segment_length=config.max_segment_length, fit=config.fit)
            direction = sds_direction(components, config, sketch, args.draws).flatten()
            basis = tangents(sketch.points.float(), config.optim.num_frames).flatten(1)
            cos = (basis @ direction) / (basis.norm(dim=1) * direction.norm()).clamp_min(1e-12)
            own = PROMPTS.index(motion_of(prompt).prompt)
            rank = int((cos > cos[own]).sum()) + 1
            ranks.setdefault(prompt, []).append(rank)
            print(f"| {path.stem} | {prompt} | " + " | ".join(f"**{c:+.2f}**" if i == own else f"{c:+.2f}" for i, c in enumerate(cos.tolist()))
                  + f" | {rank} |", flush=True)
    print("\nrank of the prompted motion (1 = the SDS pull is most like it): "
          + ", ".join(f"{p} {ranks[p]}" for p in ranks))


if __name__ == "__main__":
    main()
