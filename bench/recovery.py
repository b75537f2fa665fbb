"""Motion-recovery benchmark: does the loop recover a known motion, and what do LA and ARAP do?

Part 1: steps (and seconds on this CPU) to reach 1 px RMS of the control points for each network
(livesketch, field), each regulariser schedule (joint, paper) and each known motion (translate by
12 px, rotate by 15°, one stroke waving ±25°), with target-video guidance (8 frames, 128 px), on
two sketches: the recovery tests' synthetic one (8 one-cubic strokes) and examples/wine_glass.svg.

Part 2, the paper's claim in miniature: the target motion gets per-frame jitter of the control
points; the presets livesketch (no LA, no ARAP), no-la, no-arap and paper are compared on the
motion metrics (length change, ARAP energy, jitter) and on RMS error to the CLEAN motion.

    .venv/bin/python bench/recovery.py [--steps 300] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sketchmotion import Animation, load_sketch  # noqa: E402
from sketchmotion.evaluation import motion_metrics  # noqa: E402
from sketchmotion.evaluation.recovery import jittered, known_motion, rms_error, synthetic_sketch  # noqa: E402
from sketchmotion.guidance.target import TargetVideoGuidance  # noqa: E402
from sketchmotion.losses import ARAPLoss, LengthAreaLoss  # noqa: E402
from sketchmotion.motion import build_motion_model  # noqa: E402
from sketchmotion.optim import RunConfig, apply_preset, apply_target_defaults, optimise  # noqa: E402
from sketchmotion.render import coverage_to_rgb, rasterize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FRAMES, SIZE = 8, 128


def render(points, sketch):
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, SIZE, canvas_size=sketch.canvas_size))


def run(sketch, target_frames, network, preset, schedule, steps, clean=None, track=None):
    config = apply_target_defaults(apply_preset(RunConfig(motion_kind=network), preset))
    optim = config.optim
    optim.steps, optim.num_frames, optim.render_size, optim.regularizer_schedule = steps, FRAMES, SIZE, schedule
    losses = config.losses
    regs = []
    if losses.lambda_length > 0 or losses.lambda_area > 0:
        regs.append(LengthAreaLoss(sketch, losses))
    if losses.lambda_arap > 0:
        regs.append(ARAPLoss(sketch, losses))
    model = build_motion_model(network, sketch, FRAMES)
    reached = {"step": None, "seconds": None}
    started = time.perf_counter()

    def callback(info):
        if track is not None and reached["step"] is None and info.step % 5 == 0:
            with torch.no_grad():
                points = model().points
            if rms_error(points, track) < 1.0:
                reached["step"], reached["seconds"] = info.step, time.perf_counter() - started

    result = optimise(sketch, model, TargetVideoGuidance(target_frames), regs, optim, callback=callback)
    return result.points, reached, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=300, help="step budget per run")
    parser.add_argument("--sketch", default=str(ROOT / "examples" / "wine_glass.svg"), help="the real sketch to move (part 1 and 2)")
    parser.add_argument("--jitter", type=float, default=1.5, help="px of per-frame jitter in part 2")
    parser.add_argument("--quick", action="store_true", help="the field network only")
    args = parser.parse_args()
    torch.set_num_threads(2)
    sketch = load_sketch(args.sketch, canvas_size=SIZE)
    sketches = {"synthetic": synthetic_sketch(canvas_size=SIZE), Path(args.sketch).stem: sketch}
    for name, item in sketches.items():
        print(f"sketch {name}: {item.num_strokes} strokes, {item.num_points} points")
    print(f"{FRAMES} frames at {SIZE} px; budget {args.steps} steps; torch threads {torch.get_num_threads()}")

    print("\n## Part 1: steps to 1 px RMS (target-video guidance, preset paper)")
    print("| sketch | network | schedule | motion | start RMS px | steps to 1 px | seconds to 1 px | final RMS px | s/step |")
    print("|---|---|---|---|---|---|---|---|---|")
    networks = ["field"] if args.quick else ["livesketch", "field"]
    for name, item in sketches.items():
        for network in networks:
            for schedule in ("joint", "paper"):
                for motion in ("translate", "rotate", "wave"):
                    target = known_motion(item, motion, FRAMES)
                    start = rms_error(item.points[None].expand_as(target), target)
                    points, reached, seconds = run(item, render(target, item), network, "paper", schedule, args.steps, track=target)
                    steps_txt = str(reached["step"]) if reached["step"] else f"> {args.steps}"
                    secs_txt = f"{reached['seconds']:.1f}" if reached["seconds"] else "-"
                    print(f"| {name} | {network} | {schedule} | {motion} | {start:.2f} | {steps_txt} | {secs_txt} | "
                          f"{rms_error(points, target):.3f} | {seconds / args.steps:.3f} |", flush=True)

    print(f"\n## Part 2: {Path(args.sketch).stem}, jittered target ({args.jitter} px per frame and point), rotate motion, joint schedule")
    print("| network | preset | RMS to clean px | length change | ARAP energy | jitter | motion magnitude |")
    print("|---|---|---|---|---|---|---|")
    clean = known_motion(sketch, "rotate", FRAMES)
    noisy = jittered(clean, args.jitter, seed=0)
    noisy_frames = render(noisy, sketch)
    reference = motion_metrics(Animation(sketch, noisy))
    truth = motion_metrics(Animation(sketch, clean))
    for label, points, metrics in (("(the clean motion)", clean, truth), ("(the jittered target)", noisy, reference)):
        print(f"| – | {label} | {rms_error(points, clean):.3f} | {metrics['length_change']:.4f} | "
              f"{metrics['arap_energy']:.3f} | {metrics['jitter']:.3f} | {metrics['motion_magnitude']:.3f} |")
    for network in networks:
        for preset in ("livesketch", "no-la", "no-arap", "paper"):
            points, _, _ = run(sketch, noisy_frames, network, preset, "joint", args.steps)
            metrics = motion_metrics(Animation(sketch, points))
            print(f"| {network} | {preset} | {rms_error(points, clean):.3f} | {metrics['length_change']:.4f} | "
                  f"{metrics['arap_energy']:.3f} | {metrics['jitter']:.3f} | {metrics['motion_magnitude']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
