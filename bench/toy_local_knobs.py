"""Do SDS-side settings bring out the toy prior's local motions? One line of JSON per run.

    .venv/bin/python bench/toy_local_knobs.py [--drawings heart,heart-fill] [--prompts swaying,waving,flapping]
        [--seed 0] [--threads 1] [--model toy|DIR] [--knobs '[{"motion.local_space": "nonaffine"}]']
        > bench/results/toy_local_knobs.jsonl

Each setting of :data:`KNOBS` (the toy's defaults first), or of ``--knobs`` (a JSON list of
settings), animates every drawing x prompt through
:func:`bench.toy_prior.run_one` (what ``animate --model toy`` does, with those settings given) and
prints the model-free judge's verdict (``judged``: the best prompt, ``judged_ok``: the prompted one
and over its threshold, ``own_score``: its score in threshold units).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import toy_prior  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.toy_prior.vocabulary import motion_of  # noqa: E402

KNOBS: tuple[dict, ...] = (
    {},
    {"optim.lr_local": 0.02},
    {"optim.steps": 200},
    {"guidance.t_min": 50, "guidance.t_max": 600},
    {"optim.guidance_scale_local": 60, "optim.guidance_scale_global": 60},
)
"""The settings tried, each over the toy's own (``{}``: the defaults)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--drawings", default="heart,heart-fill")
    parser.add_argument("--prompts", default="swaying,waving,flapping")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--model", default=TOY_MODEL, help="the shipped toy prior or a candidate's folder")
    parser.add_argument("--knobs", type=json.loads, default=None, help="a JSON list of settings to try instead of KNOBS")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(args.model, device="cpu")
    keys = ("sketch", "prompt", "seed", "judged", "judged_ok", "own_score", "seconds", "step_s", "length_change", "arap_energy")
    for settings in args.knobs if args.knobs is not None else KNOBS:
        for drawing in args.drawings.split(","):
            for prompt in args.prompts.split(","):
                row = toy_prior.run_one(components, toy_prior.find_drawing(drawing), motion_of(prompt), args.seed, dict(settings),
                                        model=args.model)
                print(json.dumps({key: row[key] for key in keys} | {"settings": settings}), flush=True)


if __name__ == "__main__":
    main()
