"""Where people wait: `--help`, `animate --steps 0`, the README's toy demo and `make test`, timed on this machine.

    .venv/bin/python bench/latency.py [--repeat 3] [--skip demo,test] [--profile] [--out bench/results/latency.txt]

Every row is a fresh process (what a user waits for), the median of ``--repeat`` wall times. Beside
them, one step of LiveSketch's network for the horse (8 frames; forward, backward, fused Adam) with
the allocator as glibc sets it (``SKETCHMOTION_SYSTEM_MALLOC=1``) and as the CLI sets it
(:mod:`sketchmotion.host_memory`), measured in one run. ``--profile`` adds each command's top items
(cProfile, cumulative) under the table. Nothing else should run on the machine meanwhile: the
numbers are wall times.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
HORSE = ROOT / "examples" / "horse.svg"

_NETWORK_STEP = """
import json, statistics, time, torch
from sketchmotion.host_memory import keep_freed_memory
keep_freed_memory()
torch.set_num_threads(1)
from sketchmotion.motion import MotionConfig, build_motion_model
from sketchmotion.motion.optimizer import adam
from sketchmotion.svg.reader import load_sketch
model = build_motion_model("livesketch", load_sketch({horse!r}), 8, MotionConfig())
optimizers = [adam([p for m in mods for p in m.parameters()], lr=1e-3) for mods in (model.local_modules, model.global_modules)]
times = []
for step in range(13):
    start = time.perf_counter()
    for opt in optimizers:
        opt.zero_grad(set_to_none=True)
    out = model()
    forward = time.perf_counter()
    (out.points ** 2).mean().backward()
    backward = time.perf_counter()
    for opt in optimizers:
        opt.step()
    times.append((forward - start, backward - forward, time.perf_counter() - backward))
print(json.dumps([statistics.median(t[i] for t in times[3:]) for i in range(3)]))
"""


def _wall(args: list[str], env: dict[str, str] | None = None, repeat: int = 1) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True, env={**os.environ, **(env or {})}, cwd=ROOT)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _profile(args: list[str], top: int = 12) -> str:
    """The top ``top`` items (cumulative) of the command run under cProfile in a fresh process."""
    with tempfile.TemporaryDirectory() as folder:
        stats_path = Path(folder) / "run.prof"
        subprocess.run([PYTHON, "-m", "cProfile", "-o", str(stats_path), *args], check=True, capture_output=True, cwd=ROOT)
        text = io.StringIO()
        stats = pstats.Stats(str(stats_path), stream=text)
        stats.strip_dirs().sort_stats("cumulative").print_stats(top)
    lines = [line for line in text.getvalue().splitlines() if line.strip() and "{built-in method builtins.exec}" not in line]
    return "\n".join(lines[-top:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--skip", default="", help="comma-separated rows to leave out: help, steps0, demo, test, network")
    parser.add_argument("--profile", action="store_true", help="add each command's top profile items")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this file")
    args = parser.parse_args()
    skip = {name.strip() for name in args.skip.split(",") if name.strip()}
    cli = [PYTHON, "-m", "sketchmotion_cli"] if (ROOT / "sketchmotion_cli").exists() else [str(Path(PYTHON).parent / "sketchmotion")]
    rows: list[tuple[str, str, str]] = []
    profiles: list[tuple[str, str]] = []
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        commands = {
            "help": ("`sketchmotion --help`", [*cli, "--help"], args.repeat),
            "steps0": ("`animate horse --model toy --steps 0`",
                       [*cli, "animate", str(HORSE), "moving right", "--model", "toy", "--steps", "0", "-o", str(tmp / "h0.gif"), "--run-dir", str(tmp / "h0")], args.repeat),
            "demo": ("README demo (`animate horse \"moving right\" --model toy -o horse.gif`)",
                     [*cli, "animate", str(HORSE), "moving right", "--model", "toy", "-o", str(tmp / "demo.gif"), "--run-dir", str(tmp / "demo")], 1),
        }
        for key, (label, command, repeat) in commands.items():
            if key in skip:
                continue
            if key != "help":
                for leftover in (tmp / "h0", tmp / "demo"):
                    subprocess.run(["rm", "-rf", str(leftover)], check=True)
            seconds = _wall(command, repeat=repeat)
            rows.append((label, f"{seconds:.2f} s", f"median of {repeat}" if repeat > 1 else "one run"))
            if args.profile and key != "demo":
                profiles.append((label, _profile(command[2:] if command[0] == PYTHON else command)))
        if "network" not in skip:
            import json

            for label, env in (("glibc's default", {"SKETCHMOTION_SYSTEM_MALLOC": "1"}), ("freed memory kept (the CLI)", {})):
                done = subprocess.run([PYTHON, "-c", _NETWORK_STEP.format(horse=str(HORSE))], check=True, capture_output=True,
                                      text=True, env={**os.environ, **env}, cwd=ROOT)
                forward, backward, step = json.loads(done.stdout)
                rows.append((f"LiveSketch network step, horse, 8 frames, 1 thread: allocator {label}",
                             f"{forward + backward + step:.3f} s", f"forward {forward:.3f}, backward {backward:.3f}, Adam {step:.3f}"))
        if "test" not in skip:
            seconds = _wall(["make", "test"], repeat=1)
            rows.append(("`make test`", f"{seconds / 60:.1f} min", "one run"))
    width = max(len(row[0]) for row in rows)
    lines = [f"| {'what':<{width}} | wall | note |", f"|{'-' * (width + 2)}|---|---|"]
    lines += [f"| {label:<{width}} | {value} | {note} |" for label, value, note in rows]
    for label, text in profiles:
        lines += ["", f"profile of {label} (cumulative, top items):", "```", text, "```"]
    report = "\n".join(lines)
    print(report)
    if args.out:
        args.out.write_text(report + "\n")


if __name__ == "__main__":
    main()
