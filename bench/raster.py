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
of ``(coverage * random weights).sum()``; both are wall-clock medians of 7 runs after 2 warm-ups on
2 threads. The ``1-thread`` columns are the CPU time of the same on ONE thread
(``time.thread_time``, best of 6 after a warm-up): load from other processes cannot inflate them,
so they show what an idle machine gives on one thread (two threads give less). ``peak MB`` is the
growth of the resident set during one forward+backward in a fresh process (``VmHWM`` after minus
``VmRSS`` before, from /proc/self/status; torch allocates CPU tensors with malloc, which
tracemalloc does not see). ``ink px`` counts (frame, pixel) pairs with non-zero coverage; ``us/kpx``
is the one-thread forward+backward time per 1000 of them, flat when cost grows linearly with ink.

The dense reference (``rasterize_dense``: every pixel against every piece, plain autograd) needs
2 GB for ONE frame of 16 strokes and 5 GB for 40, and its work is the same for every pixel; so it
is timed on one thread over the first ``DENSE_ROWS`` pixel rows of frame 0 (in row blocks, one
backward per block: the same values and gradients as one call) and scaled to the whole image and
all frames. ``dense / culled`` compares the two one-thread forward+backward times.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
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
DENSE_ROWS = 32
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
    forward, total = [], []
    for run in range(repeats + 2):
        t0 = time.perf_counter()
        coverage = rasterize(points, segments, WIDTH, size, canvas_size=CANVAS)
        t1 = time.perf_counter()
        (coverage * weight).sum().backward()
        t2 = time.perf_counter()
        points.grad = None
        if run >= 2:
            forward.append(t1 - t0)
            total.append(t2 - t0)
    ink = int((coverage > 0).sum())
    # one thread, timed by the thread's own CPU clock: what other processes' load cannot inflate
    torch.set_num_threads(1)
    single_forward, single_total = [], []
    for run in range(repeats):
        c0 = time.thread_time()
        coverage = rasterize(points, segments, WIDTH, size, canvas_size=CANVAS)
        c1 = time.thread_time()
        (coverage * weight).sum().backward()
        c2 = time.thread_time()
        points.grad = None
        if run:
            single_forward.append(c1 - c0)
            single_total.append(c2 - c0)
    torch.set_num_threads(THREADS)
    return {
        "fwd_ms": 1e3 * statistics.median(forward),
        "total_ms": 1e3 * statistics.median(total),
        "single_fwd_ms": 1e3 * min(single_forward),
        "single_ms": 1e3 * min(single_total),
        "ink": ink,
    }


def dense_block_rows(points: torch.Tensor, segments: torch.Tensor, size: int, budget: float = 2e7) -> int:
    """Pixel rows per dense block so that one block's (pixels x strokes x pieces) stays under budget."""
    poly = sample_polyline(points[:1], segments, WIDTH, size, canvas_size=CANVAS)
    longest = int(torch.bincount(poly.piece_stroke).max())
    return max(1, int(budget // (size * poly.num_strokes * longest)))


def time_dense(points: torch.Tensor, segments: torch.Tensor, size: int, rows_timed: int = DENSE_ROWS) -> float:
    """One-thread CPU seconds of a dense forward+backward of ALL frames, from ``rows_timed`` rows.

    The dense reference does the same work for every pixel, so the time of the first
    ``rows_timed`` pixel rows of frame 0 (in blocks, one backward per block) is scaled by
    ``size / rows_timed`` and by the number of frames.
    """
    frame = points[:1].clone().requires_grad_()
    weight = torch.rand(1, size, size, generator=torch.Generator().manual_seed(1))
    block = dense_block_rows(frame, segments, size)
    rows_timed = min(size, rows_timed)
    torch.set_num_threads(1)
    c0 = time.thread_time()
    for first in range(0, rows_timed, block):
        end = min(rows_timed, first + block)
        coverage = rasterize_dense(frame, segments, WIDTH, size, canvas_size=CANVAS, rows=(first, end))
        (coverage * weight[:, first:end]).sum().backward()
    seconds = time.thread_time() - c0
    torch.set_num_threads(THREADS)
    return seconds * size / rows_timed * points.shape[0]


def _memory_mb(field: str) -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024  # kB
    raise RuntimeError(f"{field} not in /proc/self/status")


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
    # VmHWM is the high-water mark of THIS process image (ru_maxrss would include the parent's
    # resident set, inherited across fork and exec)
    torch.set_num_threads(THREADS)
    points, segments = _build(spec)
    size = spec["size"]
    points = points.clone().requires_grad_()
    weight = torch.rand(points.shape[0], size, size)
    before = _memory_mb("VmRSS")
    coverage = rasterize(points, segments, WIDTH, size, canvas_size=CANVAS)
    (coverage * weight).sum().backward()
    print(f"{max(0.0, _memory_mb('VmHWM') - before):.1f}")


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
            row["dense_s"] = time_dense(points, segments, size)
        rows.append(row)
        print(f"measured {label}, F={frames}, {size} px", file=sys.stderr, flush=True)
    load_after = os.getloadavg()[0]

    print()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{THREADS} threads; load average {load_before:.1f} before, {load_after:.1f} after")
    print()
    print("| scene | F | size | ink px | fwd ms | fwd+bwd ms | 1-thread fwd ms | 1-thread fwd+bwd ms | us/kpx | peak MB | dense 1-thread fwd+bwd s | dense / culled |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(_format(row))


def _format(row: dict) -> str:
    dense = f"{row['dense_s']:.0f} | {row['dense_s'] * 1e3 / row['single_ms']:.0f}x" if "dense_s" in row else "- | -"
    return (
        f"| {row['label']} | {row['frames']} | {row['size']} | {row['ink'] / 1e3:.0f}k | {row['fwd_ms']:.0f} | "
        f"{row['total_ms']:.0f} | {row['single_fwd_ms']:.0f} | {row['single_ms']:.0f} | "
        f"{row['single_ms'] * 1e6 / max(row['ink'], 1):.0f} | {row['peak_mb']:.0f} | {dense} |"
    )


if __name__ == "__main__":
    main()
