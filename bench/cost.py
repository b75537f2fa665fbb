"""What a step of the real prior costs, by passes and VAE mode: the table behind the README's numbers.

    .venv/bin/python bench/cost.py [--sketch examples/horse.svg] [--frames 24] [--size 256] [--dtype float16]

Counted by :func:`sketchmotion.estimate.estimate_run` (the ``sketchmotion estimate`` command) on the
meta device from the default model's shipped configs: no weights, no GPU. Times are the estimate's
(FLOPs at 40 % of each GPU's dense peak), not measurements; ``bench/gpu.py`` measures them on a GPU.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.estimate import PASS_KINDS, estimate_run  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.svg.reader import load_sketch  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sketch", type=Path, default=ROOT / "examples" / "horse.svg")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--dtype", default="float16")
    args = parser.parse_args()
    config = RunConfig(sketch=str(args.sketch), prompt="a galloping horse", dtype=args.dtype)
    config.optim.num_frames, config.optim.render_size = args.frames, args.size
    sketch = load_sketch(args.sketch, canvas_size=config.canvas_size)
    print(f"{args.sketch.name}, {args.frames} frames, {args.size} px, {args.dtype} weights, 1000 steps; "
          "peak = resident weights + motion-network state + activations")
    print("| passes | VAE mode | TFLOP / step | vs two, one graph | peak GB | H100 min | A100 min | L4 min |\n"
          "|---|---|---|---|---|---|---|---|")
    baseline = None
    for passes in ("two", *[kind for kind in PASS_KINDS if kind != "two"]):
        config.optim.passes = passes
        for mode, label in (("all", "one graph"), (4, "chunks of 4")):
            estimate = estimate_run(config, vae_chunk=mode, sketch=sketch, device="cpu", free_memory=None)
            total = estimate.flops_per_step["total"]
            baseline = baseline or total
            minutes = {name: estimate.seconds[name] / 60 for name in ("H100", "A100", "L4")}
            peak = estimate.memory["one_graph" if mode == "all" else "chunked"]["peak"]
            print(f"| {passes} | {label} | {total / 1e12:.1f} | {total / baseline:.3f} | {peak / 1e9:.1f} | "
                  f"{minutes['H100']:.1f} | {minutes['A100']:.1f} | {minutes['L4']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
