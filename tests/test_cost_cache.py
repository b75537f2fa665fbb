"""The estimate's counts kept on disk: the same numbers from the file, a malformed file counted again."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

from sketchmotion.cost import counting, disk_cache

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(disk_cache.CACHE_VARIABLE, str(folder))
    return folder


def test_remember_computes_once_and_reads_back(cache):
    calls = []

    def compute():
        calls.append(1)
        return {"n": 7}

    first = disk_cache.remember("unit", ["k", 1], compute, lambda v: v, lambda d: {"n": int(d["n"])})
    second = disk_cache.remember("unit", ["k", 1], compute, lambda v: v, lambda d: {"n": int(d["n"])})
    assert first == second == {"n": 7} and len(calls) == 1
    files = list((cache / "counts").iterdir())
    assert len(files) == 1 and files[0].name.startswith("unit-")
    disk_cache.remember("unit", ["k", 2], compute, lambda v: v, lambda d: {"n": int(d["n"])})
    assert len(calls) == 2  # another key counts anew


def test_malformed_or_planted_entries_are_counted_again(cache, tmp_path):
    encode, decode = (lambda v: v), (lambda d: {"n": counting._int(d["n"])})
    disk_cache.remember("unit", "k", lambda: {"n": 1}, encode, decode)
    (entry,) = (cache / "counts").iterdir()
    for planted in ('{"n": -3}', '{"n": true}', "not json", json.dumps({"n": 2}) + " " * disk_cache.MAX_ENTRY_BYTES):
        entry.write_text(planted)
        assert disk_cache.remember("unit", "k", lambda: {"n": 1}, encode, decode) == {"n": 1}
    entry.unlink()
    target = tmp_path / "elsewhere.json"
    target.write_text('{"n": 99}')
    os.symlink(target, entry)  # a link is not followed
    assert disk_cache.remember("unit", "k", lambda: {"n": 1}, encode, decode) == {"n": 1}


def test_off_keeps_nothing(monkeypatch, tmp_path):
    monkeypatch.setenv(disk_cache.CACHE_VARIABLE, "off")
    assert disk_cache.cache_dir() is None
    assert disk_cache.remember("unit", "k", lambda: 5, lambda v: v, int) == 5


def test_sketch_counts_from_the_cache_equal_a_fresh_count(cache):
    from sketchmotion.optim import RunConfig
    from sketchmotion.svg.reader import load_sketch

    sketch = load_sketch(HORSE)
    config = RunConfig().with_overrides({"optim.num_frames": 4, "optim.render_size": 64, "motion_kind": "field"})
    fresh = counting._count_sketch(config, sketch)
    stored = counting.count_sketch(config, sketch)  # counted, then stored
    assert stored.motion_forward == fresh.motion_forward and stored.render_forward == fresh.render_forward
    assert stored.regularizers_forward == pytest.approx(fresh.regularizers_forward, rel=1e-3)  # a few setup ops differ
    assert len(list((cache / "counts").glob("sketch-*.json"))) == 1
    assert counting.count_sketch(config, sketch) == stored  # read back
    other = RunConfig().with_overrides({"optim.num_frames": 5, "optim.render_size": 64, "motion_kind": "field"})
    assert counting.count_sketch(other, sketch).motion_forward != fresh.motion_forward
    assert torch.is_tensor(sketch.points)
