"""Where people wait: `--help`, `animate --steps 0`, the README's toy demo and `make test`, timed on this machine.

    .venv/bin/python bench/latency.py [--repeat 3] [--skip demo,test] [--profile] [--out bench/results/latency.txt]

Every row is a fresh process (what a user waits for), the median of ``--repeat`` wall times. Beside
them, one step of LiveSketch's network for the horse (8 frames; forward, backward, fused Adam) with
the allocator as glibc sets it (``SKETCHMOTION_SYSTEM_MALLOC=1``) and as the CLI sets it
(:mod:`sketchmotion.host_memory`), measured in one run. ``--profile`` adds each command's top items
(cProfile: the project's own functions and the libraries' entry points, cumulative) under the table. Nothing else should run on the machine meanwhile: the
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


LIBRARY_STAGES = (
    ("torch/__init__.py", "<module>", "import torch"),
    ("diffusers/utils/import_utils.py", "_get_module", "diffusers' lazy imports"),
    ("transformers/utils/import_utils.py", "_get_module", "transformers' lazy imports"),
    ("unet_3d_condition.py", "forward", "UNet3DConditionModel.forward"),
    ("autoencoder_kl.py", "encode", "AutoencoderKL.encode"),
    ("torch/_tensor.py", "backward", "Tensor.backward"),
    ("torch/optim/adam.py", "step", "Adam.step"),
)
"""Library entry points a profile reports beside the project's own functions (file suffix, function, label)."""


def _profile(args: list[str], top: int = 14, env: dict[str, str] | None = None) -> str:
    """Where a fresh process's time goes: cumulative seconds of the project's own functions (the
    ``top`` largest, one line each, wrappers of the CLI left out) and of :data:`LIBRARY_STAGES`,
    from cProfile. Stages nest (the run contains the UNet's calls), so the column does not add up."""
    with tempfile.TemporaryDirectory() as folder:
        stats_path = Path(folder) / "run.prof"
        # the interpreter's own exit: the CLI's exit_now would end the process before cProfile writes its stats
        subprocess.run([PYTHON, "-m", "cProfile", "-o", str(stats_path), *args], check=True, capture_output=True, cwd=ROOT,
                       env={**os.environ, **(env or {}), "SKETCHMOTION_FULL_EXIT": "1"})
        stats = pstats.Stats(str(stats_path)).stats  # {(file, line, function): (cc, nc, tottime, cumtime, callers)}
    total = max(entry[3] for entry in stats.values())
    own, library = [], {}
    for (path, line, function), (_, calls, _, cumulative, _) in stats.items():
        for suffix, name, label in LIBRARY_STAGES:
            if path.endswith(suffix) and function == name:
                library[label] = library.get(label, 0.0) + cumulative if name != "<module>" else cumulative
        parts = Path(path).parts
        if "sketchmotion" in parts or "sketchmotion_cli" in parts or "cli" in parts[-2:-1]:
            if function in ("<module>", "main", "wrapper", "__call__", "_main", "invoke"):
                continue
            where = "/".join(parts[parts.index("sketchmotion"):]) if "sketchmotion" in parts else Path(path).name
            own.append((cumulative, calls, f"{where}:{line}({function})"))
    own.sort(reverse=True)
    lines = [f"{'seconds':>8}  {'calls':>6}  where (total {total:.2f} s)"]
    lines += [f"{seconds:8.2f}  {calls:6d}  {where}" for seconds, calls, where in own[:top]]
    lines += [f"{seconds:8.2f}  {'':>6}  {label}" for label, seconds in sorted(library.items(), key=lambda kv: -kv[1])]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--skip", default="", help="comma-separated rows to leave out: help, steps0, demo, demo-again, test, network")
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
            "demo": ("README demo (`animate horse \"moving right\" --model toy -o horse.gif`), a first run",
                     [*cli, "animate", str(HORSE), "moving right", "--model", "toy", "-o", str(tmp / "demo.gif"), "--run-dir", str(tmp / "demo")], 1),
            "demo-again": ("the same demo again (its estimate and prompt embeddings kept)",
                           [*cli, "animate", str(HORSE), "moving right", "--model", "toy", "-o", str(tmp / "demo.gif"), "--run-dir", str(tmp / "demo")], 1),
        }
        # sketchmotion's own cache (estimate counts, prompt embeddings): empty before each first run, kept for "again"
        caches = {"steps0": tmp / "cache-steps0", "demo": tmp / "cache-demo", "demo-again": tmp / "cache-demo"}
        for key, (label, command, repeat) in commands.items():
            if key in skip or (key == "demo-again" and "demo" in skip):
                continue
            env = {"SKETCHMOTION_CACHE_DIR": str(caches[key])} if key in caches else None
            if key != "help":
                for leftover in (tmp / "h0", tmp / "demo", *([caches[key]] if key in ("steps0", "demo") else [])):
                    subprocess.run(["rm", "-rf", str(leftover)], check=True)
            seconds = _wall(command, env=env, repeat=repeat)
            note = f"median of {repeat}" if repeat > 1 else "one run"
            rows.append((label, f"{seconds:.2f} s", note + (", sketchmotion's cache empty" if key == "demo" else "")))
            if args.profile:
                if key in ("steps0", "demo"):  # the profile's own run starts from an empty cache too
                    subprocess.run(["rm", "-rf", str(caches[key])], check=True)
                for leftover in (tmp / "h0", tmp / "demo"):
                    subprocess.run(["rm", "-rf", str(leftover)], check=True)
                profiles.append((label, _profile(command[1:] if command[0] == PYTHON else command, env=env)))  # -m sketchmotion_cli ...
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
        lines += ["", f"profile of {label} (cumulative seconds: the project's largest functions, then the libraries' entry points):", "```", text, "```"]
    report = "\n".join(lines)
    print(report)
    if args.out:
        args.out.write_text(report + "\n")


if __name__ == "__main__":
    main()
