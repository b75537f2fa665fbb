"""``bench/gpu.py`` runs at its smoke size on a CPU (the day a GPU is at hand it runs the real architecture)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # ~20 s: a whole bench run
def test_gpu_bench_smoke_size_prints_its_table(tmp_path):
    out = tmp_path / "gpu.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "gpu.py"), "--smoke", "--cases", "fused,paper", "--dtypes", "float32",
         "--json", str(out)],
        capture_output=True, text=True, timeout=300, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
    )
    assert done.returncode == 0, done.stderr
    assert "| fused | float32 |" in done.stdout and "| paper | float32 |" in done.stdout
    report = json.loads(out.read_text())
    assert [row["case"] for row in report["rows"]] == ["fused", "paper"]
    assert all(row["steps_done"] == 2 and row["seconds_per_step"] > 0 for row in report["rows"])
