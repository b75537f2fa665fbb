"""Forward + backward cost of the regularisers (L_LA, L_ARAP) and of both motion networks.

    .venv/bin/python bench/losses.py [--threads 2] [--repeats 10] [--max-livesketch-params 450e6]

Synthetic sketches with P = 64 (16 one-segment strokes, LiveSketch's usual input), 500 and 2000
control points (four-segment strokes, shared joints) at F = 24 frames, plus P = 500 at F = 12 and
48 to show the scaling in F. Times are the best of ``--repeats`` runs after warm-up (the least
disturbed by other processes on a shared machine), wall clock in ms, on the CPU with ``--threads``
threads. The LiveSketch network is only timed where its parameter count
is below ``--max-livesketch-params`` (its flat layers need ~4 bytes × 3 per parameter with gradients).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig
from sketchmotion.motion import LiveSketchMotion, MotionField, build_motion_model
from sketchmotion.svg.sketch import Sketch


def synthetic_sketch(num_points: int, seed: int = 0) -> Sketch:
    """A sketch with exactly ``num_points`` control points of wiggly strokes spread over the canvas."""
    rng = np.random.default_rng(seed)
    if num_points == 64:
        sizes = [4] * 16
    else:  # four-segment strokes (13 points) and one longer stroke with the rest (3n + 1 points)
        count = num_points // 13
        while count > 0 and not (num_points - 13 * count == 0 or (num_points - 13 * count) % 3 == 1):
            count -= 1
        sizes = [13] * count + ([num_points - 13 * count] if num_points > 13 * count else [])
    strokes = []
    for size in sizes:
        start = rng.uniform(30, 226, size=2)
        steps = rng.normal(0, 6, size=(size - 1, 2)) + rng.normal(0, 3, size=2)
        strokes.append(np.clip(np.vstack([start, start + np.cumsum(steps, axis=0)]), 2, 254))
    sketch = Sketch.from_strokes(strokes)
    assert sketch.num_points == num_points, (sketch.num_points, num_points)
    return sketch


def time_ms(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1000)
    return min(samples)


def bench_regularisers(sketch: Sketch, frames: int, repeats: int) -> dict[str, float]:
    gen = torch.Generator().manual_seed(0)
    points = (sketch.points[None] + 2 * torch.randn(frames, sketch.num_points, 2, generator=gen)).requires_grad_()
    affine = torch.zeros(frames, 2, 3)
    affine[:, :, :2] = torch.eye(2)
    config = LossConfig()
    la, arap = LengthAreaLoss(sketch, config), ARAPLoss(sketch, config)
    la_affine = LengthAreaLoss(sketch, LossConfig(area_interpolation="affine"))

    def run(*losses, with_affine=False):
        def step():
            points.grad = None
            terms = {}
            for loss in losses:
                terms.update(loss(points, affine if with_affine else None))
            sum(terms.values()).backward()

        return step

    return {
        "la": time_ms(run(la), repeats),
        "arap": time_ms(run(arap), repeats),
        "both": time_ms(run(la, arap), repeats),
        "la_affine": time_ms(run(la_affine, with_affine=True), repeats),
        "triangles": arap.num_triangles,
    }


def bench_network(kind: str, sketch: Sketch, frames: int, repeats: int) -> float:
    model = build_motion_model(kind, sketch, frames)
    gen = torch.Generator().manual_seed(1)
    weights = torch.randn(frames, sketch.num_points, 2, generator=gen)

    def step():
        model.zero_grad(set_to_none=True)
        (model().points * weights).sum().backward()

    ms = time_ms(step, repeats)
    del model
    return ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--max-livesketch-params", type=float, default=450e6)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    cases = [(64, 24), (500, 24), (2000, 24), (500, 12), (500, 48)]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, best of {args.repeats} runs, forward + backward, ms")
    print(f"{'P':>5} {'F':>3} {'S':>4} {'K':>4} {'T':>5} | {'L_LA':>7} {'L_ARAP':>7} {'both':>7} {'us/(P·F)':>8} {'L_LA aff':>8} |"
          f" {'field ms':>8} {'field params':>12} | {'livesketch ms':>13} {'livesketch params':>17}")
    for num_points, frames in cases:
        sketch = synthetic_sketch(num_points)
        reg = bench_regularisers(sketch, frames, args.repeats)
        field_ms = bench_network("field", sketch, frames, args.repeats)
        ls_params = LiveSketchMotion.count_parameters(num_points, frames)
        if ls_params <= args.max_livesketch_params:
            ls_ms = f"{bench_network('livesketch', sketch, frames, max(3, args.repeats // 3)):13.1f}"
        else:
            ls_ms = f"{'(skipped)':>13}"
        per_unit = reg["both"] * 1000 / (num_points * frames)
        print(
            f"{num_points:5d} {frames:3d} {sketch.num_segments:4d} {sketch.num_strokes:4d} {reg['triangles']:5d} | "
            f"{reg['la']:7.2f} {reg['arap']:7.2f} {reg['both']:7.2f} {per_unit:8.3f} {reg['la_affine']:8.2f} | "
            f"{field_ms:8.1f} {MotionField.count_parameters():12,d} | {ls_ms} {ls_params:17,d}"
        )


if __name__ == "__main__":
    main()
