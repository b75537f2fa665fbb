"""Which sampling settings make the toy's ``--method video`` clips read as their prompt? A tuning sweep.

    .venv/bin/python bench/toy_video_settings.py [--settings 0.8:9,0.6:9,0.8:20] [--seeds 0]
        [--drawings cat2_16_scaled1,bell,bag-fill] [--threads 1] [--jsonl rows.jsonl]

Every ``--settings`` pair ``STRENGTH:GUIDANCE`` (the SDEdit strength and the sampler's
classifier-free guidance scale, ``generation.strength`` / ``generation.guidance_scale``; the toy's
defaults are 0.8 and 9) x drawing x vocabulary prompt x seed is one ``--method video`` run at the
toy's own settings otherwise (:func:`toy_prior.run_one`), read by the model-free judge. The
drawings are a TUNING set, one per style: the toy prior's held-out drawings (its record's
``held_out``) are refused, so a setting chosen here is then measured on drawings it was not chosen
on (``bench/toy_prior.py --methods video``). Prints, per setting, the runs judged correct (all,
whole-drawing prompts, local prompts, per drawing) and the median seconds per run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import toy_prior as bench  # noqa: E402  (puts the repository on sys.path)

from sketchmotion.pretrained.toy import model_defaults  # noqa: E402
from sketchmotion.testing import toy_model_path  # noqa: E402
from sketchmotion.toy_prior.vocabulary import MOTIONS  # noqa: E402

LOCAL_PROMPTS = {"swaying", "waving", "flapping", "bouncing"}
TUNING = ("cat2_16_scaled1", "bell", "bag-fill")
"""One drawing per style that the toy prior trained on (a LiveSketch sketch, an outline icon, a filled icon)."""


def parse_settings(spec: str) -> list[tuple[float, float]]:
    try:
        pairs = [tuple(float(x) for x in item.split(":")) for item in spec.split(",")]
    except ValueError:
        raise SystemExit(f"error: --settings takes STRENGTH:GUIDANCE pairs, got {spec!r}") from None
    if any(len(pair) != 2 or not 0 < pair[0] <= 1 or pair[1] < 0 for pair in pairs):
        raise SystemExit(f"error: --settings takes STRENGTH:GUIDANCE pairs with 0 < STRENGTH <= 1, got {spec!r}")
    return pairs


def table(rows: list[dict]) -> str:
    lines = ["| strength | guidance | judged correct | whole-drawing | local | per drawing | s / run (median) |",
             "|---|---|---|---|---|---|---|"]
    for setting in dict.fromkeys((row["strength"], row["guidance"]) for row in rows):
        runs = [row for row in rows if (row["strength"], row["guidance"]) == setting]
        whole = [row for row in runs if row["prompt"] not in LOCAL_PROMPTS]
        local = [row for row in runs if row["prompt"] in LOCAL_PROMPTS]
        drawings = dict.fromkeys(row["sketch"] for row in runs)
        per = ", ".join(f"{name} {sum(r['judged_ok'] for r in runs if r['sketch'] == name)}/"
                        f"{sum(r['sketch'] == name for r in runs)}" for name in drawings)

        def count(part):
            return f"{sum(row['judged_ok'] for row in part)}/{len(part)}"

        share = 100 * sum(row["judged_ok"] for row in runs) / len(runs)
        lines.append(f"| {setting[0]:g} | {setting[1]:g} | {count(runs)} ({share:.0f} %) | {count(whole)} | {count(local)} | "
                     f"{per} | {statistics.median(row['seconds'] for row in runs):.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--settings", default="0.8:9,0.6:9,0.8:20,0.6:20,0.9:9,1.0:9,0.8:5,0.9:5",
                        help="STRENGTH:GUIDANCE pairs")
    parser.add_argument("--drawings", default=",".join(TUNING), help="tuning drawings by file stem (never held-out ones)")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--jsonl", type=Path, default=None, help="append every run's row here")
    args = parser.parse_args()

    import torch

    from sketchmotion.pretrained import load_text_to_video

    torch.set_num_threads(args.threads)
    settings = parse_settings(args.settings)
    held_out = {Path(name).stem for names in model_defaults(toy_model_path())["held_out"].values() for name in names}
    names = args.drawings.split(",")
    if held_out & set(names):
        raise SystemExit(f"error: {', '.join(sorted(held_out & set(names)))} held out by the toy prior: tune on other drawings")
    drawings = [bench.find_drawing(name) for name in names]
    seeds = [int(seed) for seed in args.seeds.split(",")]
    components = load_text_to_video(bench.TOY_MODEL, device="cpu")
    rows = []
    for strength, guidance in settings:
        for drawing in drawings:
            for motion in MOTIONS:
                for seed in seeds:
                    row = bench.run_one(components, drawing, motion, seed, {
                        "method": "video", "generation.strength": strength, "generation.guidance_scale": guidance})
                    row.update(strength=strength, guidance=guidance)
                    rows.append(row)
                    if args.jsonl is not None:
                        with args.jsonl.open("a") as handle:
                            handle.write(json.dumps(row) + "\n")
                    print(f"  {strength:g}:{guidance:g} {row['sketch']} {row['prompt']!r} seed {seed}: read as "
                          f"{row['judged']!r} (own score {row['own_score']:.2f}), {row['seconds']:.0f} s", flush=True)
    print(table(rows))


if __name__ == "__main__":
    main()
