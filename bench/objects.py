"""Two objects moving apart: does the full method follow them once each object has its own motion and mesh?

    .venv/bin/python bench/objects.py [--steps 300] [--apart 30] [--networks livesketch,field]

The target: ``examples/kite_and_ball.svg`` with the kite moving left and the ball moving right,
``--apart`` px apart at the last frame (linear in time, 8 frames, 128 px; the SVG's own 256-px
frame, ``fit="viewbox"``, so that both stay inside the canvas: the drawing spans 40-228 px). Each run is a real
``animate --target`` run through the pipeline (target-video guidance: the answer is known), with
presets ``livesketch`` (no LA, no ARAP) and ``paper`` (LA + ARAP), and objects ``none`` (one
object: one global affine, one Delaunay mesh spanning both, LiveSketch's behaviour) against
``groups`` (an affine and a mesh per object). Reported: RMS distance of the control points to the
target over all frames (canvas px), the ARAP energy of the result on its own mesh and seconds.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion import Animation  # noqa: E402
from sketchmotion.evaluation.recovery import rms_error  # noqa: E402
from sketchmotion.losses import ARAPLoss, LossConfig  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.pipeline import animate  # noqa: E402
from sketchmotion.svg.objects import assign_objects  # noqa: E402
from sketchmotion.svg.reader import load_sketch  # noqa: E402

SCENE = ROOT / "examples" / "kite_and_ball.svg"
FRAMES, SIZE = 8, 128


def moving_apart(apart: float, frames: int = FRAMES) -> Animation:
    """The scene's first object moves left and the others right, ``apart`` px apart at the last frame."""
    sketch = assign_objects(load_sketch(SCENE, canvas_size=256, fit="viewbox"), "groups")
    time_ = torch.linspace(0.0, 1.0, frames)[:, None]
    direction = torch.where(sketch.point_object == 0, -1.0, 1.0)[None, :, None] * torch.tensor([1.0, 0.0])
    points = sketch.points[None] + direction * (apart / 2) * time_[..., None]
    return Animation(load_sketch(SCENE, canvas_size=256, fit="viewbox"), points, fps=8.0)


def run_case(target_path: Path, target: Animation, preset: str, objects: str, network: str, steps: int) -> dict:
    config = RunConfig().with_overrides({
        "sketch": str(SCENE), "target": str(target_path), "device": "cpu", "preset": preset, "motion_kind": network,
        "objects": objects, "fit": "viewbox", "optim.steps": steps, "optim.num_frames": FRAMES, "optim.render_size": SIZE,
        "optim.checkpoint_every": 10**6,
    })
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        result = animate(config, run_dir=Path(folder) / "run")
    seconds = time.perf_counter() - started
    sketch = assign_objects(load_sketch(SCENE, canvas_size=256, fit="viewbox"), objects)
    arap = ARAPLoss(sketch, LossConfig(lambda_arap=1.0))
    with torch.no_grad():
        energy = float(arap(result.animation.points)["arap"])
    return dict(preset=preset, objects=objects, network=network, rms=rms_error(result.animation.points, target.points),
                arap=energy, seconds=seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--apart", type=float, default=30.0)
    parser.add_argument("--networks", default="livesketch,field")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    target = moving_apart(args.apart)
    print(f"kite and ball moving {args.apart:g} px apart, {FRAMES} frames at {SIZE} px, {args.steps} steps, target-video guidance")
    print("| network | preset | objects | RMS to target px | ARAP energy | s |\n|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as folder:
        target_path = Path(folder) / "target.npz"
        target.save(target_path)
        for network in args.networks.split(","):
            for preset in ("livesketch", "paper"):
                for objects in ("none", "groups"):
                    row = run_case(target_path, target, preset, objects, network, args.steps)
                    print(f"| {network} | {preset} | {objects} | {row['rms']:.2f} | {row['arap']:.4g} | {row['seconds']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
