"""Large-motion benchmark: the track fitter against the joint fit on known motions of every example.

Each example drawing (and the recovery tests' synthetic one) is moved by known motions over 8
frames at 128 px (``sketchmotion.evaluation.recovery.known_motion``): translate by 12 px, rotate by
15° about the centre, stroke 0 waving ±25° about its first point, and the LONGEST stroke waving
the same way. Both fitters get target-video guidance + LA + ARAP (preset ``paper``):

* ``joint``: the field network, ``apply_target_defaults``, joint schedule, ``--joint-steps`` steps
  (the ``--target`` path before the track fitter);
* ``track``: :func:`sketchmotion.optim.track.track`, ``--track-steps`` refinement steps.

RMS of the control points over all frames, in px of a 256-px canvas (the issue's unit: twice the
128-px canvas the sketches are loaded in), and wall seconds on this CPU (1 thread). The wine glass
and the synthetic sketch were used while building the fitter; the other drawings were not.

    .venv/bin/python bench/track.py [--joint-steps 300] [--track-steps 100] [--sketches wine_glass,dolphin]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sketchmotion import load_sketch  # noqa: E402
from sketchmotion.evaluation.recovery import known_motion, rms_error, synthetic_sketch  # noqa: E402
from sketchmotion.guidance.target import TargetVideoGuidance  # noqa: E402
from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig, stroke_lengths  # noqa: E402
from sketchmotion.motion import build_motion_model  # noqa: E402
from sketchmotion.optim import RunConfig, apply_target_defaults, optimise  # noqa: E402
from sketchmotion.optim.track import track  # noqa: E402
from sketchmotion.render import coverage_to_rgb, rasterize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FRAMES, SIZE = 8, 128
TO_256 = 256 / SIZE
TUNED = ("synthetic", "wine_glass")


def render(points, sketch):
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, SIZE, canvas_size=sketch.canvas_size))


def fit(sketch, frames, fitter, steps):
    config = apply_target_defaults(RunConfig(motion_kind="field")).optim
    config.steps, config.num_frames, config.render_size = steps, FRAMES, SIZE
    regularizers = [LengthAreaLoss(sketch, LossConfig()), ARAPLoss(sketch, LossConfig())]
    guidance = TargetVideoGuidance(frames)
    started = time.perf_counter()
    if fitter == "track":
        points = track(sketch, guidance, regularizers, config).points
    else:
        points = optimise(sketch, build_motion_model("field", sketch, FRAMES), guidance, regularizers, config).points
    return points, time.perf_counter() - started


def motions(sketch):
    longest = int(stroke_lengths(sketch.points[None], sketch)[0].argmax())
    yield "translate", known_motion(sketch, "translate", FRAMES)
    yield "rotate", known_motion(sketch, "rotate", FRAMES)
    yield "wave 0", known_motion(sketch, "wave", FRAMES, stroke_idx=0)
    if longest != 0:
        yield f"wave {longest} (longest)", known_motion(sketch, "wave", FRAMES, stroke_idx=longest)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--joint-steps", type=int, default=300)
    parser.add_argument("--track-steps", type=int, default=100)
    parser.add_argument("--sketches", default="", help="comma-separated names (default: synthetic and every example)")
    parser.add_argument("--fitters", default="joint,track", help="joint,track (a fitter left out prints '-')")
    args = parser.parse_args()
    torch.set_num_threads(1)
    names = ["synthetic", *sorted(p.stem for p in (ROOT / "examples").glob("*.svg"))]
    if args.sketches:
        names = [name for name in names if name in args.sketches.split(",")]
    print(f"{FRAMES} frames at {SIZE} px; LA + ARAP (paper weights); joint: field network, {args.joint_steps} steps; "
          f"track: {args.track_steps} refinement steps; RMS in px of a 256-px canvas; torch threads {torch.get_num_threads()}")
    print("| sketch | tuned on | motion | start | joint | joint s | track | track s |")
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        sketch = synthetic_sketch(canvas_size=SIZE) if name == "synthetic" else load_sketch(ROOT / "examples" / f"{name}.svg", canvas_size=SIZE)
        for motion, target in motions(sketch):
            frames = render(target, sketch)
            start = rms_error(sketch.points[None].expand_as(target), target) * TO_256
            cells = []
            for fitter, steps in (("joint", args.joint_steps), ("track", args.track_steps)):
                if fitter in args.fitters.split(","):
                    points, seconds = fit(sketch, frames, fitter, steps)
                    cells += [f"{rms_error(points, target) * TO_256:.2f}", f"{seconds:.1f}"]
                else:
                    cells += ["-", "-"]
            print(f"| {name} | {'yes' if name in TUNED else 'no'} | {motion} | {start:.2f} | {' | '.join(cells)} |", flush=True)


if __name__ == "__main__":
    main()
