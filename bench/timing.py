"""Benchmark of keyframe resampling (``export --fps``; not a test).

    .venv/bin/python bench/timing.py                 # 24 keyframes at 8 fps -> 60 fps, 1,000 points
    .venv/bin/python bench/timing.py --points 5000 --fps 120

The target of issue 29: resampling 24 keyframes to 60 fps for a 1,000-point sketch in under 50 ms
on a CPU. Timed: :func:`~sketchmotion.geometry.timing.resample_keyframes` on ``(24, 1000, 2)``
float32 keyframes at the 180 times :func:`~sketchmotion.geometry.timing.resample_times` gives
(the clip's 3 s at 60 fps), for both interpolations, looped and not; and
:meth:`Animation.resampled <sketchmotion.animation.Animation.resampled>` (what every export runs:
float64, the times included). ``wall ms`` is the median of 25 runs after 3 warm-ups on one torch
thread; ``cpu ms`` the best ``time.thread_time`` of them, which load from other processes cannot
inflate (the machine the numbers were taken on is shared).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.animation import Animation  # noqa: E402
from sketchmotion.geometry.timing import INTERPOLATIONS, resample_keyframes, resample_times  # noqa: E402
from sketchmotion.svg.sketch import Sketch  # noqa: E402

TARGET_MS = 50.0
RUNS, WARMUPS = 25, 3


def measure(call) -> tuple[float, float]:
    """``(median wall ms, best CPU ms)`` of ``call()``."""
    for _ in range(WARMUPS):
        call()
    walls, cpus = [], []
    for _ in range(RUNS):
        wall, cpu = time.perf_counter(), time.thread_time()
        call()
        cpus.append(time.thread_time() - cpu)
        walls.append(time.perf_counter() - wall)
    return 1e3 * statistics.median(walls), 1e3 * min(cpus)


def sketch_of(num_points: int) -> Sketch:
    """Strokes of one cubic each (4 control points), ``num_points`` rounded down to a multiple of 4."""
    generator = torch.Generator().manual_seed(0)
    strokes = (torch.rand(num_points // 4, 4, 2, generator=generator) * 200 + 28).tolist()
    return Sketch.from_strokes(strokes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=24, help="keyframes")
    parser.add_argument("--keyframe-fps", type=float, default=8.0)
    parser.add_argument("--fps", type=float, default=60.0, help="output rate")
    parser.add_argument("--points", type=int, default=1000, help="control points")
    args = parser.parse_args()
    torch.set_num_threads(1)

    sketch = sketch_of(args.points)
    generator = torch.Generator().manual_seed(1)
    keys = sketch.points[None] + torch.randn(args.frames, sketch.num_points, 2, generator=generator).cumsum(0)
    times = resample_times(args.frames, args.keyframe_fps, args.fps)
    print(f"{args.frames} keyframes at {args.keyframe_fps:g} fps -> {times.numel()} frames at {args.fps:g} fps, "
          f"{sketch.num_points} control points; torch {torch.__version__}, 1 thread")
    print(f"{'what':42s} {'wall ms':>8s} {'cpu ms':>8s}")
    worst = 0.0
    for method in INTERPOLATIONS:
        for periodic in (False, True):
            wall, cpu = measure(lambda: resample_keyframes(keys, times, method, periodic))
            worst = max(worst, cpu)
            print(f"{'resample_keyframes ' + method + (' looped' if periodic else ''):42s} {wall:8.2f} {cpu:8.2f}")
    for loop in (False, True):
        animation = Animation(sketch, keys, fps=args.keyframe_fps, metadata={"loop": loop})
        wall, cpu = measure(lambda: animation.resampled(args.fps, "cubic"))
        worst = max(worst, cpu)
        print(f"{'Animation.resampled cubic' + (' looped' if loop else ''):42s} {wall:8.2f} {cpu:8.2f}")
    verdict = "under" if worst < TARGET_MS else "OVER"
    print(f"slowest: {worst:.2f} ms of CPU, {verdict} the {TARGET_MS:g} ms target")


if __name__ == "__main__":
    main()
