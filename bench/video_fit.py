"""Generate-then-fit against SDS through the shipped toy prior: does the prompt still produce its motion?

    .venv/bin/python bench/video_fit.py [--seeds 1] [--sketches horse,wine_glass] [--methods video,sds] [--threads 1]
                                        [--video-steps 80,40] [--global-inits register,rest]

For every vocabulary prompt x held-out sketch x seed, one ``animate --model toy`` run per method at
the toy's own defaults: ``sds`` (Score Distillation, the toy's 80 steps) and ``video`` (sample one
clip by SDEdit from the still sketch, strength 0.8, 25-step DDIM schedule, then fit the strokes to
it with target-video guidance, the same 80 steps, or each of ``--video-steps``: the fit of a
clean target needs fewer steps than SDS's noisy gradient; the fit starts at the clip's registered
whole-drawing motion, or at the rest pose for ``--global-inits rest``). Scored as ``bench/toy_prior.py`` scores runs:
sign of the whole-drawing motion (first to last frame), mean displacement, spin, scale, the motion
metrics and seconds per run (model loaded once).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT))

from toy_prior import HEADER, run_one, summarise, table_row  # noqa: E402

from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.geometry.deformations import LOCAL_KINDS  # noqa: E402
from sketchmotion.toy_prior.vocabulary import MOTIONS  # noqa: E402

WHOLE = [motion for motion in MOTIONS if motion.kind not in LOCAL_KINDS]
"""The whole-drawing prompts this bench scores by sign (bench/toy_prior.py judges every prompt)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--sketches", default="horse,wine_glass")
    parser.add_argument("--methods", default="video,sds")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--video-steps", default="", help="fit steps of --method video, comma-separated (default: the toy's 80)")
    parser.add_argument("--global-inits", default="register",
                        help="starts of --method video's fit, comma-separated: register (the default) and/or rest")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(TOY_MODEL, device="cpu")
    sketches = [ROOT / "examples" / f"{name}.svg" for name in args.sketches.split(",")]
    print(HEADER, flush=True)
    grids = []
    for method in args.methods.split(","):
        if method != "video":
            grids.append((f"--method {method}", {}))
            continue
        for init in args.global_inits.split(","):
            name, settings = "--method video", {"method": "video", "optim.global_init": init}
            name += "" if init == "register" else f" --global-init {init}"
            for steps in (args.video_steps.split(",") if args.video_steps else [None]):
                grids.append((name + (f" --steps {steps}" if steps else ""),
                              {**settings, **({"optim.steps": int(steps)} if steps else {})}))
    for name, settings in grids:
        rows = [run_one(components, sketch, motion, seed, settings)
                for sketch in sketches for motion in WHOLE for seed in range(args.seeds)]
        print(table_row(name, summarise(rows)), flush=True)


if __name__ == "__main__":
    main()
