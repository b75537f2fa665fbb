"""Shared fixtures. Tests that read ../shared skip cleanly without it."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

if os.environ.get("PYTEST_XDIST_WORKER"):  # before torch loads: no OpenMP pool spinning beside the other worker
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest
import torch

from sketchmotion.host_memory import keep_freed_memory

keep_freed_memory()  # as the CLI does: large CPU buffers reused, not page-faulted afresh every step
# estimate counts kept on disk (sketchmotion.cost.disk_cache): a fresh folder per test process, never ~/.cache
os.environ.setdefault("SKETCHMOTION_CACHE_DIR", tempfile.mkdtemp(prefix="sketchmotion-test-cache-"))

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SHARED = Path(os.environ.get("SKETCHMOTION_SHARED", ROOT.parent / "shared"))
CORPUS = SHARED / "sketches" / "livesketch"

# Rich tables as wide as a terminal's: a worker's longer tmp paths must not be cut by an 80-column default
os.environ["COLUMNS"] = "200"
# one thread per pytest-xdist worker (`make test` runs two on the two cores), two when run alone
torch.set_num_threads(1 if os.environ.get("PYTEST_XDIST_WORKER") else 2)


def corpus_files() -> list[Path]:
    return sorted(CORPUS.glob("*.svg")) if CORPUS.is_dir() else []


def example_files() -> list[Path]:
    return sorted(EXAMPLES.glob("*.svg"))


@pytest.fixture
def corpus() -> list[Path]:
    files = corpus_files()
    if not files:
        pytest.skip("../shared/sketches not available")
    return files


@pytest.fixture
def two_stroke_sketch():
    from sketchmotion.svg.sketch import Sketch

    return Sketch.from_strokes(
        [
            [[10, 10], [50, 10], [90, 50], [100, 100]],
            [[20, 200], [60, 180], [100, 220], [140, 200], [180, 180], [220, 220], [20, 200]],
        ],
        closed=[False, True],
    )
