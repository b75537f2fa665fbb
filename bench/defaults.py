"""Evidence for two defaults: the regulariser schedule (``joint`` vs ``paper``) and the motion network (``livesketch`` vs ``field``).

    .venv/bin/python bench/defaults.py [--steps 10] [--frames 8] [--size 64] [--guidance-size 32] [--examples N] [--corpus 2]
                                       [--lr-scale 1] [--threads 2] [--model DIR] [--json out.json]

Every sketch of ``examples/`` plus the first ``--corpus`` sketches of the shared LiveSketch corpus's
``prompts.json`` (skipped when the corpus is missing) is animated with its prompt by the optimisation loop of
``sketchmotion animate`` (two guidance passes per step, the paper's λ) under six settings at equal
steps and one seed: network ∈ {livesketch, field} × regularisers ∈ {none (the ``livesketch``
preset), ``joint`` (LA + ARAP in the same backward pass), ``paper`` (refinement MLP after each
update)}. The guidance is the *tiny random* text-to-video model of ``sketchmotion.testing`` (or
``--model``), loaded once per prompt and shared by the six runs, so all settings see the same
guidance draws (same seed); it scores the frames at ``--guidance-size`` px. The learning-rate schedule is LiveSketch's, its warm-up shortened in
proportion to ``--steps`` (100 of 1000 steps -> 10 %); ``--lr-scale`` multiplies both base rates
(to reach real-size motion in few steps).

Reported per setting (mean over sketches): the motion metrics of ``sketchmotion eval`` (lengths in
px of the 256-px canvas; lower is better except motion, which says how much moves), each shape
metric also divided by the motion magnitude (distortion per px of motion — a static result is
perfect on every raw shape metric), the network's parameter count and the seconds of the fastest
step (the least disturbed by other processes on a shared CPU).

What this can show without real weights: how strongly each schedule holds shape for the same
guidance pressure, and what each network costs. What it cannot: which setting a real prior pushes
towards better-looking or better-aligned motion — the tiny prior's gradient is random, so CLIP /
X-CLIP scores of these runs would mean nothing and are not computed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CORPUS = ROOT.parent / "shared" / "sketches" / "livesketch"
SHAPE_KEYS = ("length_change", "swept_area", "arap_energy", "jitter")
SETTINGS = [
    ("livesketch", "none"), ("livesketch", "joint"), ("livesketch", "paper"),
    ("field", "none"), ("field", "joint"), ("field", "paper"),
]


def sketches(examples: int, corpus: int) -> list[tuple[Path, str]]:
    """(svg, prompt): the first ``examples`` examples with examples/prompts.json (negative: all), then
    the first ``corpus`` sketches of the corpus's prompts.json (the paper's prompts)."""
    prompts = json.loads((EXAMPLES / "prompts.json").read_text())
    chosen = [(EXAMPLES / name, prompt) for name, prompt in prompts.items() if (EXAMPLES / name).is_file()]
    chosen = chosen if examples < 0 else chosen[:examples]
    corpus_prompts = CORPUS / "prompts.json"
    if corpus_prompts.is_file():  # the paper's prompts for the corpus sketches it animates
        for name, prompt in list(json.loads(corpus_prompts.read_text()).items())[:corpus]:
            if (CORPUS / name).is_file():
                chosen.append((CORPUS / name, prompt))
    return chosen


def run_one(sketch, guidance, kind: str, regularisers: str, args) -> dict:
    """One optimisation as ``sketchmotion animate`` runs it; returns motion metrics, parameters, s/step."""
    from sketchmotion.animation import Animation
    from sketchmotion.evaluation import motion_metrics
    from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig
    from sketchmotion.motion import MotionConfig, build_motion_model
    from sketchmotion.optim import OptimConfig, optimise

    optim = OptimConfig(steps=args.steps, num_frames=args.frames, render_size=args.size, seed=args.seed,
                        checkpoint_every=10**9, regularizer_schedule="joint" if regularisers == "none" else regularisers)
    optim.lr_delay_steps = max(1, round(optim.lr_delay_steps * args.steps / 1000))
    optim.lr_local *= args.lr_scale
    optim.lr_global *= args.lr_scale
    torch.manual_seed(args.seed)
    model = build_motion_model(kind, sketch, args.frames, MotionConfig(seed=args.seed))
    losses = LossConfig()
    regs = [] if regularisers == "none" else [LengthAreaLoss(sketch, losses), ARAPLoss(sketch, losses)]
    step_seconds: list[float] = []
    result = optimise(sketch, model, guidance, regs, optim, callback=lambda info: step_seconds.append(info.seconds))
    metrics = motion_metrics(Animation(sketch, result.points))
    metrics.pop("per_frame")
    # the fastest step: the least disturbed by other processes on a shared CPU
    return {**metrics, "parameters": model.num_parameters, "seconds_per_step": min(step_seconds, default=0.0)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=10, help="optimisation steps of every run (default 10)")
    parser.add_argument("--frames", type=int, default=8, help="frames (default 8)")
    parser.add_argument("--size", type=int, default=64, help="render size px of the frames (default 64, the tiny model's native size)")
    parser.add_argument("--guidance-size", type=int, default=32, help="side px the guidance resizes frames to (default 32: 4x cheaper SDS)")
    parser.add_argument("--examples", type=int, default=-1, help="how many of the examples (default all)")
    parser.add_argument("--corpus", type=int, default=2, help="corpus sketches added to the examples (default 2)")
    parser.add_argument("--lr-scale", type=float, default=1.0, help="factor on both base learning rates (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--model", type=Path, default=None, help="text-to-video model folder (default: a fresh tiny one)")
    parser.add_argument("--json", type=Path, default=None, help="write every run's numbers here")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    from sketchmotion.guidance import GuidanceConfig, SDSGuidance
    from sketchmotion.svg.reader import load_sketch
    from sketchmotion.testing import make_tiny_text_to_video

    with tempfile.TemporaryDirectory() as tmp:
        model_dir = args.model or make_tiny_text_to_video(Path(tmp) / "tiny-t2v")
        runs = []
        for path, prompt in sketches(args.examples, args.corpus):
            sketch = load_sketch(path)
            config = GuidanceConfig(render_size=args.guidance_size, vae_chunk=args.frames)  # one VAE pass: same gradient
            guidance = SDSGuidance.from_pretrained(model_dir, prompt, device="cpu", dtype=torch.float32, config=config)
            for kind, regularisers in SETTINGS:
                row = {"sketch": path.name, "points": sketch.num_points, "network": kind, "regularisers": regularisers,
                       **run_one(sketch, guidance, kind, regularisers, args)}
                runs.append(row)
                sys.stderr.write(f"{path.name:32s} {kind:10s} {regularisers:5s} motion {row['motion_magnitude']:.3f} px  "
                                 f"ARAP {row['arap_energy']:.4g}  {row['seconds_per_step']:.2f} s/step\n")

    names = sorted({row["sketch"] for row in runs})
    print(f"\n{len(names)} sketches, {args.steps} steps, {args.frames} frames, {args.size} px (guidance {args.guidance_size} px), lr x{args.lr_scale:g}, "
          f"tiny random prior; mean over sketches (per-motion: metric / motion magnitude)\n")
    header = (f"{'network':10s} {'reg':5s} {'motion px':>9s} {'len chg':>9s} {'swept px2':>9s} {'ARAP px2':>9s} {'jitter px':>9s}"
              f" {'len/mot':>8s} {'ARAP/mot':>8s} {'jit/mot':>8s} {'params':>10s} {'s/step':>7s}")
    print(header)
    print("-" * len(header))
    summary = {}
    for kind, regularisers in SETTINGS:
        rows = [row for row in runs if row["network"] == kind and row["regularisers"] == regularisers]
        mean = {key: statistics.fmean(row[key] for row in rows) for key in (*SHAPE_KEYS, "motion_magnitude", "seconds_per_step")}
        per_motion = {key: statistics.fmean(row[key] / max(row["motion_magnitude"], 1e-12) for row in rows) for key in SHAPE_KEYS}
        params = statistics.median(row["parameters"] for row in rows)
        summary[f"{kind}/{regularisers}"] = {**mean, **{f"{k}_per_motion": v for k, v in per_motion.items()}, "parameters": params}
        print(f"{kind:10s} {regularisers:5s} {mean['motion_magnitude']:9.4f} {mean['length_change']:9.3g} {mean['swept_area']:9.4g}"
              f" {mean['arap_energy']:9.4g} {mean['jitter']:9.3g} {per_motion['length_change']:8.3g} {per_motion['arap_energy']:8.3g}"
              f" {per_motion['jitter']:8.3g} {params:10.3g} {mean['seconds_per_step']:7.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "runs": runs, "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
