"""Does a prompt produce its motion? Accuracy of SDS and ``--method video`` through the shipped toy prior.

    .venv/bin/python bench/toy_prior.py [--grid vocabulary,presets|settings|passes|all] [--methods sds,video]
        [--drawings horse,heart,heart-fill,kite_and_ball] [--prompts all|local|whole|"swaying,waving"]
        [--seeds 3] [--presets livesketch,no-la,no-arap,paper] [--threads 1] [--json out.json]

Part 0, the prior itself: the denoising-classification accuracy (the prompt with the lowest
conditional noise error, :mod:`sketchmotion.toy_prior.check`) per prompt on fresh clips of the
held-out drawings of every style (8 per prompt).

``--grid vocabulary`` (the issue-27 table): every ``--methods`` x held-out drawing (``--drawings``:
one per style by default, :data:`DRAWINGS`) x prompt x seed at the toy's own defaults (what
``animate --model toy [--method video]`` does). A run is read by the model-free judge
(:func:`sketchmotion.evaluation.judge_motion`, from the control points alone): *correct* when its
best-scoring prompt is the prompted one and its score reaches the detector's threshold. Whole-drawing prompts also report the old criterion
(:func:`correct`: the sign of the motion from the first frame to the last) and its size (at least
10 % of the canvas or 15 degrees). Reported per method: accuracy per prompt and per style, and the
median and worst seconds per run.

``--grid presets``: the local prompts (sway, wave, flap, bounce) under presets ``livesketch``,
``no-la``, ``no-arap``, ``paper`` (SDS), each with accuracy, length change, ARAP energy and jitter as
mean ± standard deviation over seeds: does Length-Area + ARAP (``paper``) keep a local motion's
shape better than ``livesketch`` at the same accuracy?

The older grids stay: ``settings`` (presets x networks x schedule x guidance, on the first drawing,
whole-drawing prompts) and ``passes`` (LiveSketch's two passes per step against the fused pass).
The model is loaded once.

The last line of every grid is the step time: each run's median CPU seconds per step
(``time.process_time``, so other load on the machine does not count), the median of those over
every run, and the worst run against it (the target is every run within 2x the median).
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
from sketchmotion.evaluation.motion_judge import judge_motion  # noqa: E402
from sketchmotion.evaluation.motion_metrics import motion_metrics  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.optim.model_defaults import apply_model_defaults  # noqa: E402
from sketchmotion.pipeline import animate  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.geometry.deformations import LOCAL_KINDS  # noqa: E402
from sketchmotion.toy_prior.data import style_of  # noqa: E402
from sketchmotion.toy_prior.vocabulary import MOTIONS, motion_of  # noqa: E402

CORPUS = ROOT.parent / "shared" / "sketches"
FOLDERS = (ROOT / "examples", CORPUS / "livesketch", CORPUS / "heroicons-outline", CORPUS / "bootstrap-icons")
DRAWINGS = ("horse", "heart", "heart-fill", "kite_and_ball")
"""One held-out drawing per style (sketch, outline icon, filled icon, scene)."""
PRESETS = ("livesketch", "no-la", "no-arap", "paper")


def correct(motion, last: dict[str, float]) -> tuple[bool, float]:
    """(sign correct, signed amount along the prompted motion) of the last frame's motion
    (whole-drawing motions; a local one is judged by :func:`judge_motion` alone: ``(False, nan)``)."""
    if motion.kind in LOCAL_KINDS:
        return False, float("nan")
    if motion.kind == "translate":
        along = last["dx"] * motion.direction[0] + last["dy"] * motion.direction[1]
        return along > 0, along
    if motion.kind == "rotate":
        return motion.sign * last["angle"] > 0, motion.sign * last["angle"]
    ratio = math.log(max(last["scale"], 1e-6))
    return motion.sign * ratio > 0, last["scale"]


def run_one(components, sketch: Path, motion, seed: int, settings: dict, model: str = TOY_MODEL) -> dict:
    """One run through ``components`` (loaded from ``model``: the shipped toy or a candidate folder,
    whose own settings the run takes)."""
    base = RunConfig(sketch=str(sketch), prompt=motion.prompt, model=model, device="cpu")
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
    verdict = judge_motion(animation.points, canvas_size=animation.sketch.canvas_size)
    big = (motion.kind == "translate" and along >= 0.1 * 256) or (motion.kind == "rotate" and along >= 15.0) \
        or (motion.kind == "scale" and abs(math.log(max(last["scale"], 1e-6))) >= math.log(1.05) and ok)
    return dict(sketch=sketch.stem, style=style_of(sketch), prompt=motion.prompt, seed=seed, ok=ok, along=along,
                seconds=seconds, step_s=statistics.median(step_cpu) if step_cpu else float("nan"), judged=verdict["best"],
                judged_ok=verdict["best"] == motion.prompt and verdict["scores"][motion.prompt] >= 1.0,
                own_score=verdict["scores"][motion.prompt], big=bool(big), **last,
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


def prior_accuracy(components, seed: int = 1) -> tuple[float, dict[str, float]]:
    from sketchmotion.toy_prior.check import classify_by_prompt, encode_clips
    from sketchmotion.toy_prior.data import load_shapes, make_clips

    shapes = load_shapes([folder for folder in FOLDERS if folder.is_dir()], held_out=True)
    generator = torch.Generator().manual_seed(seed)
    coverage, labels = make_clips(shapes, 8 * len(MOTIONS), num_frames=8, size=64, generator=generator, random_fraction=0.0)
    latents = encode_clips(components.vae, coverage)[0] * components.vae.config.scaling_factor
    return classify_by_prompt(components.unet, components.text_encoder, components.tokenizer, components.scheduler,
                              latents, labels, seed=seed)


def find_drawing(name: str) -> Path:
    """A drawing by file stem in examples/ or the shared corpus (the first folder that has it)."""
    for folder in FOLDERS:
        path = folder / f"{name}.svg"
        if path.is_file():
            return path
    raise SystemExit(f"error: no drawing {name!r} in {', '.join(str(f) for f in FOLDERS)}")


def choose_prompts(spec: str) -> list:
    if spec in ("all", "local", "whole"):
        return [m for m in MOTIONS if spec == "all" or (m.kind in LOCAL_KINDS) == (spec == "local")]
    motions = [motion_of(prompt) for prompt in spec.split(",")]
    if None in motions:
        raise SystemExit(f"error: --prompts names a prompt outside the vocabulary: {spec}")
    return motions


def _pct(rows: list[dict], key: str) -> str:
    return f"{100 * sum(r[key] for r in rows) / len(rows):.0f} %" if rows else "-"


def _spread(values: list[float]) -> str:
    if not values:
        return "-"
    mean = statistics.fmean(values)
    return f"{mean:.3g} ± {statistics.pstdev(values):.2g}" if len(values) > 1 else f"{mean:.3g}"


def vocabulary_table(method: str, rows: list[dict]) -> str:
    """Accuracy by the judge per prompt and per style; whole-drawing sign / size; median and worst s per run."""
    seconds = sorted(r["seconds"] for r in rows)
    lines = [f"### `--method {method}`: {len(rows)} runs, judged correct {_pct(rows, 'judged_ok')}, "
             f"s / run median {statistics.median(seconds):.1f}, worst {seconds[-1]:.1f}",
             "", "| prompt | runs | judged correct | sign correct | sign and >= 10 % / 15° / 5 % | read as (when wrong) |",
             "|---|---|---|---|---|---|"]
    for motion in MOTIONS:
        mine = [r for r in rows if r["prompt"] == motion.prompt]
        if not mine:
            continue
        whole = motion.kind not in LOCAL_KINDS
        wrong = sorted({r["judged"] for r in mine if not r["judged_ok"]})
        lines.append(f"| {motion.prompt} | {len(mine)} | {_pct(mine, 'judged_ok')} | {_pct(mine, 'ok') if whole else '-'} | "
                     f"{_pct(mine, 'big') if whole else '-'} | {', '.join(wrong) or '-'} |")
    lines += ["", "| style | runs | judged correct |", "|---|---|---|"]
    for style in sorted({r["style"] for r in rows}):
        mine = [r for r in rows if r["style"] == style]
        lines.append(f"| {style} | {len(mine)} | {_pct(mine, 'judged_ok')} |")
    return "\n".join(lines)


def presets_table(rows_by_preset: dict[str, list[dict]]) -> str:
    """Local prompts per preset: accuracy, length change, ARAP energy, jitter (mean ± sd over seeds)."""
    lines = ["| preset | prompt | runs | judged correct | length change | ARAP energy | jitter | s / run median / worst |",
             "|---|---|---|---|---|---|---|---|"]
    for preset, rows in rows_by_preset.items():
        for prompt in dict.fromkeys(r["prompt"] for r in rows):
            mine = [r for r in rows if r["prompt"] == prompt]
            seconds = sorted(r["seconds"] for r in mine)
            lines.append(f"| {preset} | {prompt} | {len(mine)} | {_pct(mine, 'judged_ok')} | "
                         + " | ".join(_spread([r[k] for r in mine]) for k in ("length_change", "arap_energy", "jitter"))
                         + f" | {statistics.median(seconds):.1f} / {seconds[-1]:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", default="vocabulary,presets",
                        help="comma-separated: vocabulary, presets, settings, passes, or all (= vocabulary,presets,settings)")
    parser.add_argument("--methods", default="sds,video", help="methods of --grid vocabulary (sds, video)")
    parser.add_argument("--drawings", default=",".join(DRAWINGS), help="held-out drawings by file stem (one per style)")
    parser.add_argument("--prompts", default="all", help="all, local, whole, or comma-separated prompts")
    parser.add_argument("--presets", default=",".join(PRESETS), help="presets of --grid presets")
    parser.add_argument("--passes", default="fused,two", help="passes compared by --grid passes")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--settings-seeds", type=int, default=1)
    parser.add_argument("--no-prior-check", action="store_true", help="skip part 0")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--model", default=TOY_MODEL, help="the prior: 'toy' (shipped) or a toy-layout folder (a candidate)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    grids = set(args.grid.split(","))
    if "all" in grids:
        grids |= {"vocabulary", "presets", "settings"}
    components = load_text_to_video(args.model, device="cpu")
    drawings = [find_drawing(name) for name in args.drawings.split(",")]
    prompts = choose_prompts(args.prompts)
    seeds = range(args.seeds)
    report: dict = {}
    if not args.no_prior_check:
        accuracy, per_prompt = prior_accuracy(components)
        report["prior_accuracy"], report["prior_accuracy_per_prompt"] = accuracy, per_prompt
        print(f"prior: held-out denoising-classification accuracy {100 * accuracy:.0f} % ("
              + ", ".join(f"{p} {100 * v:.0f} %" for p, v in per_prompt.items()) + ")", flush=True)
    if "vocabulary" in grids:
        report["vocabulary"] = {}
        for method in args.methods.split(","):
            settings = {} if method == "sds" else {"method": method}
            rows = []
            for drawing in drawings:
                for motion in prompts:
                    for seed in seeds:
                        rows.append(run_one(components, drawing, motion, seed, settings, args.model))
                        row = rows[-1]
                        print(f"  {method} {row['sketch']} {row['prompt']!r} seed {seed}: read as {row['judged']!r} "
                              f"(own score {row['own_score']:.2f}), {row['seconds']:.0f} s", flush=True)
            report["vocabulary"][method] = rows
            print(vocabulary_table(method, rows) + "\n", flush=True)
    local = [motion for motion in prompts if motion.kind in LOCAL_KINDS]
    if "presets" in grids and local:
        report["presets"] = {preset: [run_one(components, drawing, motion, seed, {"preset": preset}, args.model)
                                      for drawing in drawings for motion in local for seed in seeds]
                             for preset in args.presets.split(",")}
        print(presets_table(report["presets"]) + "\n", flush=True)
    older: list[tuple[str, dict, list[Path]]] = []
    if "settings" in grids:
        for preset, network, schedule, scale in SETTINGS:
            settings = {"preset": preset, "motion_kind": network, "optim.regularizer_schedule": schedule,
                        "optim.guidance_scale_local": scale, "optim.guidance_scale_global": scale,
                        "guidance.guidance_scale": scale}
            older.append((f"{preset}, {network}, {schedule}, s={scale:g}", settings, drawings[:1]))
    if "passes" in grids:
        for passes in args.passes.split(","):
            settings = {"optim.passes": passes, "optim.guidance_scale_local": 30.0, "optim.guidance_scale_global": 40.0,
                        "guidance.vae_chunk": "all"}
            older.append((f"passes {passes}, s=30/40", settings, drawings))
    if older:
        print(HEADER, flush=True)
        report["settings"] = {}
        whole = [motion for motion in MOTIONS if motion.kind not in LOCAL_KINDS]
        for name, settings, chosen in older:
            count = args.seeds if "passes" in name else args.settings_seeds
            rows = [run_one(components, drawing, motion, seed, settings, args.model)
                    for drawing in chosen for motion in whole for seed in range(count)]
            summary = summarise(rows)
            report["settings"][name] = dict(summary=summary, rows=rows)
            print(table_row(name, summary), flush=True)
    every_run = ([row for rows in report.get("vocabulary", {}).values() for row in rows]
                 + [row for rows in report.get("presets", {}).values() for row in rows]
                 + [row for grid in report.get("settings", {}).values() for row in grid["rows"]])
    if every_run:
        report["step_time"] = step_time_row(every_run)
        print(report["step_time"], flush=True)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
