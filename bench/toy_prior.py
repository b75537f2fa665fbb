"""Does a prompt produce its motion? Direction accuracy of SDS through the shipped toy prior.

    .venv/bin/python bench/toy_prior.py [--grid defaults|settings|passes|all] [--seeds 3] [--sketches horse,wine_glass]
                                        [--threads 1] [--json out.json]

Part 0, the prior itself: the denoising-classification accuracy (the prompt with the lowest
conditional noise error, :mod:`sketchmotion.toy_prior.check`) on fresh clips of the held-out
sketches (8 per prompt). Part 1 (``--grid defaults``): every vocabulary prompt × held-out sketch ×
seed at the toy's own defaults (what ``animate --model toy`` does). Part 2 (``--grid settings``):
the same for presets ``livesketch``/``paper`` × networks ``livesketch``/``field``, the ``paper``
schedule and a second guidance scale (:data:`SETTINGS`), on the first sketch, ``--settings-seeds``
seeds. Part 3 (``--grid passes``): LiveSketch's two passes per step against the fused pass (and the
single pass) at LiveSketch's guidance scales, 30 local / 40 global, on every sketch, ``--seeds``
seeds: does fusing the passes change what the prompt produces?

A run is *correct* when the whole-drawing motion from the first frame to the last
(:func:`global_motion`: the motion inside the clip) has the prompted sign: dx or dy for translations, the angle for spins (+ =
clockwise on screen), log scale for growing/shrinking. Reported: accuracy, mean |displacement|
(px of the 256 canvas and % of it), mean signed angle, mean scale ratio, the motion metrics
(``length_change``, ``arap_energy``, ``jitter``) and seconds per run. The model is loaded once. The
last line is the step time: each run's median CPU seconds per step (``time.process_time``, so other
load on the machine does not count), the median of those over every run, and the worst run against
it (the target is every run within 2x the median).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI does (cli/__init__.py): --threads 2 on a busy machine
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.evaluation.global_motion import global_motion  # noqa: E402
from sketchmotion.evaluation.motion_metrics import motion_metrics  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.optim.model_defaults import apply_model_defaults  # noqa: E402
from sketchmotion.pipeline import animate  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.toy_prior.vocabulary import MOTIONS  # noqa: E402


def correct(motion, last: dict[str, float]) -> tuple[bool, float]:
    """(sign correct, signed amount along the prompted motion) of the last frame's motion."""
    if motion.kind == "translate":
        along = last["dx"] * motion.direction[0] + last["dy"] * motion.direction[1]
        return along > 0, along
    if motion.kind == "rotate":
        return motion.sign * last["angle"] > 0, motion.sign * last["angle"]
    ratio = math.log(max(last["scale"], 1e-6))
    return motion.sign * ratio > 0, last["scale"]


def run_one(components, sketch: Path, motion, seed: int, settings: dict) -> dict:
    base = RunConfig(sketch=str(sketch), prompt=motion.prompt, model=TOY_MODEL, device="cpu")
    given = {"optim.seed": seed, "optim.checkpoint_every": 10**6, **settings}
    config = base.with_overrides(given)
    config, _ = apply_model_defaults(config, given=given, preset_chosen="preset" in settings)
    step_cpu: list[float] = []  # CPU seconds of every step (this process, all its threads): load-independent
    last = [time.process_time()]

    def on_step(info) -> None:
        now = time.process_time()
        step_cpu.append(now - last[0])
        last[0] = now

    def on_ready(steps: int) -> None:
        last[0] = time.process_time()  # the first step starts here, after loading

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        result = animate(config, run_dir=Path(folder) / "run", components=components, progress=on_step, on_ready=on_ready)
    seconds = time.perf_counter() - start
    animation = result.animation
    last = global_motion(animation.points, animation.points[0]).last()
    ok, along = correct(motion, last)
    metrics = motion_metrics(animation)
    return dict(sketch=sketch.stem, prompt=motion.prompt, seed=seed, ok=ok, along=along, seconds=seconds,
                step_s=statistics.median(step_cpu) if step_cpu else float("nan"), **last,
                **{k: metrics[k] for k in ("length_change", "arap_energy", "jitter") if k in metrics})


def summarise(rows: list[dict]) -> dict:
    translate = [abs(r["along"]) for r in rows if r["prompt"].startswith("moving")]
    spins = [r["along"] for r in rows if r["prompt"].startswith("spinning")]
    summary = dict(runs=len(rows), accuracy=sum(r["ok"] for r in rows) / max(len(rows), 1),
                   translate_px=statistics.fmean(translate) if translate else float("nan"),
                   spin_deg=statistics.fmean(spins) if spins else float("nan"),
                   grow=statistics.fmean([r["scale"] for r in rows if r["prompt"] == "growing"] or [float("nan")]),
                   shrink=statistics.fmean([r["scale"] for r in rows if r["prompt"] == "shrinking"] or [float("nan")]),
                   seconds=statistics.fmean(r["seconds"] for r in rows))
    for key in ("length_change", "arap_energy", "jitter"):
        values = [r[key] for r in rows if key in r]
        summary[key] = statistics.fmean(values) if values else float("nan")
    return summary


def step_time_row(rows: list[dict]) -> str:
    """The worst run's median CPU seconds per step against the median over all runs (target: within 2x)."""
    timed = [r for r in rows if math.isfinite(r.get("step_s", float("nan")))]
    if not timed:
        return "step time: no runs"
    median = statistics.median(r["step_s"] for r in timed)
    worst = max(timed, key=lambda r: r["step_s"])
    ratio = worst["step_s"] / median if median > 0 else float("inf")
    return (f"step time (CPU s per step, each run's median): median over {len(timed)} runs {median:.3f}, worst {worst['step_s']:.3f} "
            f"({ratio:.2f}x the median; target <= 2x) in {worst['sketch']} \"{worst['prompt']}\" seed {worst['seed']}")


def table_row(name: str, s: dict) -> str:
    return (f"| {name} | {s['runs']} | {100 * s['accuracy']:.0f} % | {s['translate_px']:.1f} ({100 * s['translate_px'] / 256:.0f} %) | "
            f"{s['spin_deg']:.1f}° | {s['grow']:.2f} / {s['shrink']:.2f} | {s['length_change']:.3g} | {s['arap_energy']:.3g} | "
            f"{s['jitter']:.3g} | {s['seconds']:.1f} |")


SETTINGS = (
    ("livesketch", "livesketch", "joint", 30.0), ("paper", "field", "joint", 30.0),
    ("paper", "livesketch", "paper", 30.0), ("paper", "livesketch", "joint", 15.0),
    ("livesketch", "field", "joint", 30.0),
)
"""Part 2's grid (preset, network, schedule, guidance scale): one axis changed at a time from the
toy's defaults (``paper``, ``livesketch``, ``joint``, 30 — part 1's row), so each row costs
8 prompts x seeds runs."""

HEADER = ("| setting | runs | sign correct | mean translation px (% canvas) | mean spin | scale grow / shrink | "
          "length_change | arap_energy | jitter | s / run |\n|---|---|---|---|---|---|---|---|---|---|")


def prior_accuracy(components, seed: int = 1) -> float:
    from sketchmotion.toy_prior.check import classify_clips, encode_clips
    from sketchmotion.toy_prior.data import load_shapes, make_clips

    shapes = load_shapes([ROOT / "examples", ROOT.parent / "shared" / "sketches" / "livesketch"], held_out=True)
    generator = torch.Generator().manual_seed(seed)
    coverage, labels = make_clips(shapes, 8 * len(MOTIONS), num_frames=8, size=64, generator=generator, random_fraction=0.0)
    latents = encode_clips(components.vae, coverage)[0] * components.vae.config.scaling_factor
    return classify_clips(components.unet, components.text_encoder, components.tokenizer, components.scheduler,
                          latents, labels, seed=seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", choices=("defaults", "settings", "passes", "all"), default="all")
    parser.add_argument("--passes", default="fused,two", help="passes compared by --grid passes")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--settings-seeds", type=int, default=1)
    parser.add_argument("--sketches", default="horse,wine_glass")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(TOY_MODEL, device="cpu")
    sketches = [ROOT / "examples" / f"{name}.svg" for name in args.sketches.split(",")]
    report: dict = {"prior_accuracy": prior_accuracy(components)}
    print(f"prior: held-out denoising-classification accuracy {100 * report['prior_accuracy']:.0f} %", flush=True)
    grids: list[tuple[str, dict, list[Path]]] = []
    if args.grid in ("defaults", "all"):
        grids.append(("toy defaults", {}, sketches))
    if args.grid in ("settings", "all"):
        for preset, network, schedule, scale in SETTINGS:
            settings = {"preset": preset, "motion_kind": network, "optim.regularizer_schedule": schedule,
                        "optim.guidance_scale_local": scale, "optim.guidance_scale_global": scale,
                        "guidance.guidance_scale": scale}
            grids.append((f"{preset}, {network}, {schedule}, s={scale:g}", settings, sketches[:1]))
    if args.grid == "passes":
        for passes in args.passes.split(","):
            settings = {"optim.passes": passes, "optim.guidance_scale_local": 30.0, "optim.guidance_scale_global": 40.0,
                        "guidance.vae_chunk": "all"}
            grids.append((f"passes {passes}, s=30/40", settings, sketches))
    print(HEADER, flush=True)
    report["settings"] = {}
    for name, settings, chosen in grids:
        seeds = args.seeds if not settings or args.grid == "passes" else args.settings_seeds
        rows = [run_one(components, sketch, motion, seed, settings)
                for sketch in chosen for motion in MOTIONS for seed in range(seeds)]
        summary = summarise(rows)
        report["settings"][name] = dict(summary=summary, rows=rows)
        print(table_row(name, summary), flush=True)
    every_run = [row for grid in report["settings"].values() for row in grid["rows"]]
    report["step_time"] = step_time_row(every_run)
    print(report["step_time"], flush=True)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
