"""Benchmark of the differentiable rasterizer (not a test).

    .venv/bin/python bench/raster.py            # full table, dense reference included (a few minutes)
    .venv/bin/python bench/raster.py --no-dense # culled rasterizer only

Scenes (all at width 3 canvas px on a 256-px canvas, 2 torch threads):

* ``sketch``: K strokes of one cubic each, like CLIPasso sketches: a start point anywhere in the
  middle of the canvas, then three control points each 15-60 px from the previous one; every frame
  moves every control point by N(0, 2 px);
* ``corpus``: the real sketch with the most ink in ``../shared/sketches`` (if present), same jitter;
* ``long``: four control points anywhere on the canvas (strokes ~200 px long, the worst case
  for culling).

Columns: ``fwd`` is the forward pass with ``points.requires_grad``; ``fwd+bwd`` adds the backward
of ``(coverage * random weights).sum()``; both are wall-clock medians of 7 runs after 2 warm-ups,
``cpu`` is the process CPU time (both threads) of one forward+backward, and ``1-thread ms`` the
CPU time of one forward+backward on ONE thread (``time.thread_time``, best of 6): load from other
processes cannot inflate it, so it shows what an idle machine gives with one thread (two threads
give less when idle). ``peak MB`` is the growth of the resident set during one
forward+backward, measured in a fresh process (``ru_maxrss`` after minus current RSS before; torch
allocates CPU tensors with malloc, which tracemalloc does not see). ``ink px`` counts (frame, pixel)
pairs with non-zero coverage; ``us/kpx`` is the one-thread forward+backward time per 1000 of them,
flat when cost grows linearly with ink.

The dense reference (``rasterize_dense``: every pixel against every piece, plain autograd) is far
too large for 24 frames at once (5 GB for ONE frame of 40 strokes), so it is run on the first frame
only, in blocks of pixel rows with one backward per block (same values and gradients as one call),
and its time is multiplied by the number of frames: ``dense (s, 1 frame x F)``. Its ``dense MB``
is the peak of that blocked run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.render import rasterize, rasterize_dense, sample_polyline  # noqa: E402

CANVAS = 256
WIDTH = 3.0
THREADS = 2
CORPUS = Path(os.environ.get("SKETCHMOTION_SHARED", ROOT.parent / "shared")) / "sketches" / "livesketch"


# ---------------------------------------------------------------- scenes
def sketch_scene(num_strokes: int, num_frames: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """``(points (F, 4K, 2) canvas px, segments (K, 4))``: short one-cubic strokes."""
    gen = torch.Generator().manual_seed(seed)
    start = 24 + torch.rand(num_strokes, 2, generator=gen) * (CANVAS - 48)
    direction = torch.randn(num_strokes, 3, 2, generator=gen)
    step = direction / direction.norm(dim=-1, keepdim=True) * (15 + 45 * torch.rand(num_strokes, 3, 1, generator=gen))
    ctrl = torch.cat([start[:, None], start[:, None] + step.cumsum(1)], dim=1)
    return _animate(ctrl, num_frames, gen)


def long_scene(num_strokes: int, num_frames: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Control points anywhere on the canvas: strokes ~200 px long."""
    gen = torch.Generator().manual_seed(seed)
    return _animate(torch.rand(num_strokes, 4, 2, generator=gen) * CANVAS, num_frames, gen)


def corpus_scene(num_frames: int) -> tuple[torch.Tensor, torch.Tensor, str] | None:
    """The corpus sketch with the most ink, or ``None`` without the corpus."""
    files = sorted(CORPUS.glob("*.svg")) if CORPUS.is_dir() else []
    if not files:
        return None
    from sketchmotion import load_sketch

    best = None
    for path in files:
        sketch = load_sketch(path)
        ink = float(rasterize(sketch.points[None], sketch.segments, WIDTH, CANVAS).sum())
        if best is None or ink > best[0]:
            best = (ink, sketch, path.name)
    _, sketch, name = best
    gen = torch.Generator().manual_seed(0)
    points = sketch.points[None] + 2.0 * torch.randn(num_frames, sketch.num_points, 2, generator=gen)
    return points, sketch.segments, f"{name} ({sketch.num_strokes} strokes)"


def _animate(ctrl: torch.Tensor, num_frames: int, gen: torch.Generator):
    num_strokes = ctrl.shape[0]
    points = ctrl.reshape(1, num_strokes * 4, 2) + 2.0 * torch.randn(num_frames, num_strokes * 4, 2, generator=gen)
    return points, torch.arange(num_strokes * 4).reshape(num_strokes, 4)


def mean_stroke_length(points: torch.Tensor, segments: torch.Tensor) -> float:
    """Mean arc length (canvas px) of the first frame's strokes, from a fine polyline."""
    poly = sample_polyline(points[:1], segments, WIDTH, CANVAS, tolerance=0.01)
    pieces = poly.vertices[poly.piece_start + 1] - poly.vertices[poly.piece_start]
    return float(pieces.norm(dim=1).sum()) / segments.shape[0]


# ---------------------------------------------------------------- measurements
def time_culled(points: torch.Tensor, segments: torch.Tensor, size: int, repeats: int = 7) -> dict:
    points = points.clone().requires_grad_()
    weight = torch.rand(points.shape[0], size, size, generator=torch.Generator().manual_seed(1))
    forward, total, cpu = [], [], []
    for run in range(repeats + 2):
        t0, c0 = time.perf_counter(), time.process_time()
        coverage = rasterize(points, segments, WIDTH, size, canvas_size=CANVAS)
        t1 = time.perf_counter()
        (coverage * weight).sum().backward()
        t2, c2 = time.perf_counter(), time.process_time()
        points.grad = None
        if run >= 2:
            forward.append(t1 - t0)
            total.append(t2 - t0)
            cpu.append(c2 - c0)
    ink = int((coverage > 0).sum())
    # one thread, timed by the thread's own CPU clock: what other processes' load cannot inflate
    torch.set_num_threads(1)
    single = []
    for run in range(repeats):
        c0 = time.thread_time()
        (rasterize(points, segments, WIDTH, size, canvas_size=CANVAS) * weight).sum().backward()
        single.append(time.thread_time() - c0)
        points.grad = None
    torch.set_num_threads(THREADS)
    return {
        "fwd_ms": 1e3 * statistics.median(forward),
        "total_ms": 1e3 * statistics.median(total),
        "cpu_ms": 1e3 * statistics.median(cpu),
        "single_ms": 1e3 * min(single[1:]),
        "ink": ink,
    }


def dense_block_rows(points: torch.Tensor, segments: torch.Tensor, size: int, budget: float = 2e7) -> int:
    """Pixel rows per dense block so that one block's (pixels x strokes x pieces) stays under budget."""
    poly = sample_polyline(points[:1], segments, WIDTH, size, canvas_size=CANVAS)
    longest = int(torch.bincount(poly.piece_stroke).max())
    return max(1, int(budget // (size * poly.num_strokes * longest)))


def time_dense(points: torch.Tensor, segments: torch.Tensor, size: int) -> float:
    """Seconds for one forward+backward of the first frame through the dense reference."""
    points = points[:1].clone().requires_grad_()
    weight = torch.rand(1, size, size, generator=torch.Generator().manual_seed(1))
    rows = dense_block_rows(points, segments, size)
    t0 = time.perf_counter()
    for first in range(0, size, rows):
        end = min(size, first + rows)
        coverage = rasterize_dense(points, segments, WIDTH, size, canvas_size=CANVAS, rows=(first, end))
        (coverage * weight[:, first:end]).sum().backward()
    return time.perf_counter() - t0


def _rss_mb() -> float:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def probe_memory(spec: dict) -> float:
    """Peak RSS growth (MB) of one forward+backward, in a fresh process."""
    result = subprocess.run(
        [sys.executable, __file__, "--probe", json.dumps(spec)], capture_output=True, text=True, check=True
    )
    return float(result.stdout.strip().splitlines()[-1])


def _build(spec: dict):
    if spec["scene"] == "sketch":
        return sketch_scene(spec["strokes"], spec["frames"])
    if spec["scene"] == "long":
        return long_scene(spec["strokes"], spec["frames"])
    points, segments, _ = corpus_scene(spec["frames"])
    return points, segments


def _probe(spec: dict) -> None:
    torch.set_num_threads(THREADS)
    points, segments = _build(spec)
    size = spec["size"]
    points = points.clone().requires_grad_()
    weight = torch.rand(points.shape[0], size, size)
    before = _rss_mb()
    if spec.get("dense"):
        time_dense(points.detach(), segments, size)
    else:
        coverage = rasterize(points, segments, WIDTH, size, canvas_size=CANVAS)
        (coverage * weight).sum().backward()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(f"{max(0.0, peak - before):.1f}")


# ---------------------------------------------------------------- table
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-dense", action="store_true", help="skip the dense reference")
    parser.add_argument("--probe", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        _probe(json.loads(args.probe))
        return
    torch.set_num_threads(THREADS)

    rows = []
    plan = [
        ("sketch", 16, 24, 256, True),
        ("sketch", 40, 24, 256, True),
        ("sketch", 100, 24, 256, True),
        ("corpus", 0, 24, 256, False),
        ("long", 40, 24, 256, True),
        ("sketch", 40, 24, 128, False),
        ("sketch", 40, 24, 512, False),
        ("sketch", 40, 8, 256, False),
        ("sketch", 40, 48, 256, False),
    ]
    load_before = os.getloadavg()[0]
    for scene, strokes, frames, size, dense in plan:
        spec = {"scene": scene, "strokes": strokes, "frames": frames, "size": size}
        if scene == "corpus":
            found = corpus_scene(frames)
            if found is None:
                continue
            points, segments, label = found
        else:
            points, segments = _build(spec)
            label = f"{scene} K={strokes} ({mean_stroke_length(points, segments):.0f} px strokes)"
        row = {"label": label, "frames": frames, "size": size, **time_culled(points, segments, size)}
        row["peak_mb"] = probe_memory(spec)
        if dense and not args.no_dense:
            row["dense_s"] = time_dense(points, segments, size) * frames
            row["dense_mb"] = probe_memory({**spec, "dense": True})
        rows.append(row)
        print(f"measured {label}, F={frames}, {size} px", file=sys.stderr, flush=True)
    load_after = os.getloadavg()[0]

    print()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{THREADS} threads; load average {load_before:.1f} before, {load_after:.1f} after")
    print()
    print("| scene | F | size | ink px | fwd ms | fwd+bwd ms | cpu ms | 1-thread ms | us/kpx | peak MB | dense s (1 frame x F) | dense MB | dense / culled |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(_format(row))


def _format(row: dict) -> str:
    dense = f"{row['dense_s']:.0f} | {row['dense_mb']:.0f} | {row['dense_s'] * 1e3 / row['total_ms']:.0f}x" if "dense_s" in row else "- | - | -"
    return (
        f"| {row['label']} | {row['frames']} | {row['size']} | {row['ink'] / 1e3:.0f}k | {row['fwd_ms']:.0f} | "
        f"{row['total_ms']:.0f} | {row['cpu_ms']:.0f} | {row['single_ms']:.0f} | {row['single_ms'] * 1e6 / max(row['ink'], 1):.2f} | "
        f"{row['peak_mb']:.0f} | {dense} |"
    )


if __name__ == "__main__":
    main()
