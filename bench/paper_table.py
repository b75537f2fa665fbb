"""The paper's table in miniature: ``ablate --model toy`` over held-out drawings x prompts x seeds, judged by the toy judges.

    .venv/bin/python bench/paper_table.py [--drawings horse,wine_glass] [--prompts all|local|whole|P1,P2]
                                          [--seeds 3] [--steps N] [--presets livesketch,no-la,no-arap,paper]
                                          [--out DIR] [--json table.json] [--threads 1] [--device cpu]

Writes a manifest of every (drawing, prompt, seed) cell, runs :func:`sketchmotion.ablation.run_ablation`
on it (what ``sketchmotion ablate MANIFEST --model toy --out DIR`` runs: every preset, every run
scored by the toy CLIP and toy X-CLIP; resumable, so a second call with the same ``--out`` only
runs what is missing) and prints, per preset and per group of prompts (all, local, whole-drawing):

* CLIP sketch-to-video consistency and X-CLIP text-to-video alignment (the paper's columns);
* the motion judge's accuracy: the fraction of runs whose ``motion.vocabulary.best`` (the
  model-free judge of ``eval --json``) is the prompt, when the evaluation records one; and the toy
  X-CLIP's zero-shot top-1 (the prompt ranks first of the vocabulary for the run's frames), always;
* length change, ARAP energy and jitter (:mod:`sketchmotion.evaluation.motion_metrics`);

each as mean [95 % bootstrap interval over runs], then the paired difference ``paper - livesketch``
over the cells both ran (:func:`sketchmotion.evaluation.stats.paired_bootstrap_ci`). Drawings are
the toy prior's held-out ones (never seen by the prior or the judges).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Iterable

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.ablation import DEFAULT_PRESETS, AblationSettings, run_ablation  # noqa: E402
from sketchmotion.errors import ModelNotFoundError  # noqa: E402
from sketchmotion.evaluation.clip_metrics import XCLIP_FRAMES, text_to_video_alignments  # noqa: E402
from sketchmotion.evaluation.evaluate import EvalModels, load_result  # noqa: E402
from sketchmotion.evaluation.stats import bootstrap_ci, paired_bootstrap_ci  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL  # noqa: E402
from sketchmotion.toy_prior.data import load_shapes  # noqa: E402
from sketchmotion.toy_prior.vocabulary import PROMPTS, motion_of  # noqa: E402

SOURCES = (ROOT / "examples", ROOT.parent / "shared" / "sketches")
"""Where held-out drawings are looked for (every folder below them)."""
WHOLE_KINDS = ("translate", "rotate", "scale")
"""Motion kinds that move the whole drawing rigidly; every other kind of the vocabulary is local."""

COLUMNS = (
    ("consistency", "CLIP consistency ↑", "{:.3f}"),
    ("alignment", "X-CLIP alignment ↑", "{:.3f}"),
    ("judge_accuracy", "judge accuracy ↑", "{:.2f}"),
    ("xclip_top1", "X-CLIP top-1 ↑", "{:.2f}"),
    ("length_change", "length change ↓", "{:.3g}"),
    ("arap_energy", "ARAP energy ↓", "{:.3g}"),
    ("jitter", "jitter ↓", "{:.3g}"),
)
"""The table's columns: key, header, number format."""


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def heldout_files() -> dict[str, Path]:
    """The toy prior's held-out drawings found under :data:`SOURCES`: ``{stem: path}``."""
    folders = [ROOT / "examples"] + [folder for folder in sorted(SOURCES[1].glob("*")) if folder.is_dir()]
    found: dict[str, Path] = {}
    for folder in folders:
        names = {shape.name for shape in load_shapes([folder], held_out=True)}
        for name in sorted(names):
            found.setdefault(Path(name).stem, folder / name)
    return found


def choose_prompts(spec: str) -> list[str]:
    if spec in ("all", "local", "whole"):
        return [p for p in PROMPTS if spec == "all" or (motion_of(p).kind in WHOLE_KINDS) == (spec == "whole")]
    prompts = [p.strip() for p in spec.split(",") if p.strip()]
    unknown = [p for p in prompts if motion_of(p) is None]
    if unknown:
        raise SystemExit(f"not in the toy vocabulary: {', '.join(unknown)} (known: {', '.join(PROMPTS)})")
    return prompts


def write_manifest(path: Path, drawings: dict[str, Path], prompts: list[str], seeds: int) -> None:
    lines = [json.dumps({"sketch": str(sketch), "prompt": prompt, "seed": seed, "name": f"{stem}-{slug(prompt)}-s{seed}"})
             for stem, sketch in drawings.items() for prompt in prompts for seed in range(seeds)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def run_values(row, models: EvalModels) -> dict[str, Any] | None:
    """The table's numbers of one finished run (None for a failed one)."""
    if row.failed or row.evaluation is None:
        return None
    evaluation = row.evaluation
    motion = evaluation.motion or {}
    judged = motion.get("vocabulary") if isinstance(motion.get("vocabulary"), dict) else None
    alignment = evaluation.text_to_video_alignment
    try:
        model, processor = models.get("xclip")
    except ModelNotFoundError:  # skipped, as eval skips it (its reason is in the run's evaluation)
        top1 = None
    else:  # the judge loaded now (the shipped one) scores every run, also those an earlier start ran
        scores = text_to_video_alignments(model, processor, list(PROMPTS), load_result(row.run_dir).frames, XCLIP_FRAMES)
        top1 = float(PROMPTS[max(range(len(PROMPTS)), key=scores.__getitem__)] == row.prompt)
        if row.prompt in PROMPTS:
            alignment = scores[PROMPTS.index(row.prompt)]  # = text_to_video_alignment (one pass, same cosine)
    return {
        "name": row.name, "prompt": row.prompt, "seed": row.seed, "seconds": row.seconds,
        "consistency": evaluation.sketch_to_video_consistency, "alignment": alignment,
        "judge_accuracy": None if judged is None else float(  # as bench/toy_prior.py: best, and over its threshold
            judged.get("best") == row.prompt and float(judged.get("scores", {}).get(row.prompt, 0.0)) >= 1.0),
        "xclip_top1": top1,
        **{key: motion.get(key) for key in ("length_change", "arap_energy", "jitter")},
    }


def _finite(values: Iterable[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def cell(values: list[float], fmt: str) -> str:
    if not values:
        return "—"
    low, high = bootstrap_ci(values)
    mean = sum(values) / len(values)
    return f"{fmt.format(mean)} [{fmt.format(low)}, {fmt.format(high)}]"


def table(runs: dict[str, list[dict]], prompts: set[str], presets: list[str]) -> tuple[str, dict]:
    """The markdown table of the runs whose prompt is in ``prompts``, and its numbers."""
    header = "| preset | runs | " + " | ".join(title for _, title, _ in COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 2)]
    numbers: dict[str, Any] = {}
    for preset in presets:
        chosen = [run for run in runs.get(preset, []) if run["prompt"] in prompts]
        numbers[preset] = {}
        cells = []
        for key, _, fmt in COLUMNS:
            values = _finite(run[key] for run in chosen)
            if values:
                low, high = bootstrap_ci(values)
                numbers[preset][key] = {"mean": sum(values) / len(values), "ci_low": low, "ci_high": high, "n": len(values)}
            cells.append(cell(values, fmt))
        lines.append(f"| {preset} | {len(chosen)} | " + " | ".join(cells) + " |")
    if "paper" in runs and "livesketch" in runs:
        paper = {run["name"]: run for run in runs["paper"] if run["prompt"] in prompts}
        base = {run["name"]: run for run in runs["livesketch"] if run["prompt"] in prompts}
        shared = sorted(set(paper) & set(base))
        cells, numbers["paper - livesketch"] = [], {}
        for key, _, fmt in COLUMNS:
            pairs = [(paper[n][key], base[n][key]) for n in shared
                     if _finite([paper[n][key]]) and _finite([base[n][key]])]
            if not pairs:
                cells.append("—")
                continue
            mean, (low, high) = paired_bootstrap_ci([a for a, _ in pairs], [b for _, b in pairs])
            numbers["paper - livesketch"][key] = {"mean": mean, "ci_low": low, "ci_high": high, "n": len(pairs)}
            signed = "{:+" + fmt[2:]
            cells.append(f"{signed.format(mean)} [{signed.format(low)}, {signed.format(high)}]")
        lines.append(f"| paper − livesketch (paired) | {len(shared)} | " + " | ".join(cells) + " |")
    return "\n".join(lines), numbers


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--drawings", default="horse,wine_glass",
                        help="held-out drawings by stem (or 'all'), or SVG paths (default horse,wine_glass)")
    parser.add_argument("--prompts", default="all", help="all | local | whole | comma-separated vocabulary prompts")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per (drawing, prompt) cell (default 3)")
    parser.add_argument("--steps", type=int, default=None, help="optimisation steps per run (default: the toy's own)")
    parser.add_argument("--presets", default=",".join(DEFAULT_PRESETS))
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "sketchmotion-paper-table",
                        help="the ablation folder (resumable; default in the temp folder)")
    parser.add_argument("--json", type=Path, default=None, help="write every run's numbers and the tables here")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu", help="where the runs and the judges run (cpu, cuda, auto)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    found = heldout_files()
    if args.drawings == "all":
        drawings = found
    else:
        drawings = {}
        for name in args.drawings.split(","):
            path = Path(name)
            if path.suffix == ".svg" and path.is_file():
                drawings[path.stem] = path.resolve()
            elif name in found:
                drawings[name] = found[name]
            else:
                raise SystemExit(f"{name}: not a held-out drawing of the toy prior (found: {', '.join(found)}) nor an SVG file")
    prompts = choose_prompts(args.prompts)
    presets = [p for p in args.presets.split(",") if p]
    manifest = args.out / "manifest.jsonl"
    write_manifest(manifest, drawings, prompts, args.seeds)
    total = len(drawings) * len(prompts) * args.seeds * len(presets)
    print(f"{len(drawings)} drawings x {len(prompts)} prompts x {args.seeds} seeds x {len(presets)} presets = {total} runs "
          f"into {args.out}", flush=True)

    settings = AblationSettings(presets=presets, steps=args.steps, model=TOY_MODEL, device=args.device, local_files_only=True,
                                keep_checkpoints=False)  # ablate --drop-checkpoints: 288 kept checkpoints were 58 GB
    models = EvalModels(settings.clip_model, settings.xclip_model, args.device, True)
    start = time.time()
    done = [0]

    def on_row(row) -> None:
        done[0] += 1
        state = row.error or f"{row.seconds:.0f} s"
        print(f"  [{done[0]}/{total}] {row.preset}/{row.name}: {row.status} ({state})", flush=True)

    result = run_ablation(manifest, args.out, settings, models=models, on_row=on_row)
    runs: dict[str, list[dict]] = {}
    for row in result.rows:
        values = run_values(row, models)
        if values is not None:
            runs.setdefault(row.preset, []).append(values)
    minutes = (time.time() - start) / 60
    ran = [run["seconds"] for preset in runs.values() for run in preset if run["seconds"]]
    print(f"\n{len(result.rows)} runs in {minutes:.1f} min ({sum(ran) / max(len(ran), 1):.1f} s per run animated); "
          f"judges: CLIP {result.models['clip'].get('path', result.models['clip'].get('model'))}, "
          f"X-CLIP {result.models['xclip'].get('path', result.models['xclip'].get('model'))}\n", flush=True)
    groups = {"all prompts": set(prompts),
              "local prompts": {p for p in prompts if motion_of(p).kind not in WHOLE_KINDS},
              "whole-drawing prompts": {p for p in prompts if motion_of(p).kind in WHOLE_KINDS}}
    report: dict[str, Any] = {"grid": {"drawings": {k: str(v) for k, v in drawings.items()}, "prompts": prompts,
                                       "seeds": args.seeds, "steps": args.steps, "presets": presets},
                              "minutes": minutes, "models": result.models, "runs": runs, "tables": {}}
    judged = any(run["judge_accuracy"] is not None for preset in runs.values() for run in preset)
    for group, members in groups.items():
        if not members or (group != "all prompts" and members == set(prompts)):
            continue
        text, numbers = table(runs, members, presets)
        report["tables"][group] = numbers
        print(f"### {group} (mean [95 % bootstrap interval over runs])\n\n{text}\n", flush=True)
    if judged:  # the motion judge's accuracy per prompt and preset (issue 27's per-prompt rows; `paper` = the toy's defaults)
        lines = ["| prompt | " + " | ".join(presets) + " |", "|---|" + "---|" * len(presets)]
        per_prompt: dict[str, dict[str, float]] = {}
        for prompt in prompts:
            cells = []
            for preset in presets:
                values = _finite(run["judge_accuracy"] for run in runs.get(preset, []) if run["prompt"] == prompt)
                per_prompt.setdefault(prompt, {})[preset] = sum(values) / len(values) if values else float("nan")
                cells.append(f"{sum(values) / len(values):.0%} of {len(values)}" if values else "—")
            lines.append(f"| {prompt} | " + " | ".join(cells) + " |")
        report["judge_accuracy_per_prompt"] = per_prompt
        print("### the motion judge's accuracy per prompt\n\n" + "\n".join(lines) + "\n", flush=True)
    if not judged:
        print("judge accuracy: the evaluation recorded no motion.vocabulary (no model-free motion judge in this tree); "
              "X-CLIP top-1 is the toy X-CLIP's zero-shot reading of the same runs", flush=True)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
