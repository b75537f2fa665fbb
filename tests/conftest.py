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


@pytest.fixture(scope="session")
def shared_tiny_model(tmp_path_factory) -> Path:
    """The tiny text-to-video model, written ONCE per test session by the public command a user (or
    an external check) runs: ``python -m sketchmotion.testing tiny-model DIR``. pytest-xdist workers
    share it (built under a file lock in the session's common temp folder): each build is a fresh
    process importing torch, diffusers and transformers, ~7 s of a core. Tests must not change it
    (copy it first, as tests/test_guidance.py does)."""
    import fcntl
    import subprocess
    import sys

    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    folder = root / "shared-tiny-t2v"
    with open(root / "shared-tiny-t2v.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / "model_index.json").is_file():
            subprocess.run([sys.executable, "-m", "sketchmotion.testing", "tiny-model", str(folder)], check=True, capture_output=True)
    return folder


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


HEAVY_GROUPS = ("ray", "toy-prior")
"""The pytest-xdist groups (``--dist loadgroup``) that hold the suite's longest work: the local Ray
cluster's tests (~60-100 s under the suite's load) and the toy prior's runs (~90 s)."""


def pytest_collection_modifyitems(config, items):
    """Longest work first: the heavy groups' tests go to the front of the collection, so that
    ``--dist loadgroup`` hands them to different workers at the start and the short tests fill in
    around them (the suite's wall time is its busiest worker's)."""
    def group(item) -> int:
        marker = item.get_closest_marker("xdist_group")
        name = (marker.args[0] if marker.args else marker.kwargs.get("name")) if marker else None
        return HEAVY_GROUPS.index(name) if name in HEAVY_GROUPS else len(HEAVY_GROUPS)

    items.sort(key=group)  # stable: every other test keeps its order
