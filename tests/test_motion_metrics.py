"""Model-free motion metrics on animations with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sketchmotion import Animation
from sketchmotion.evaluation import MOTION_METRIC_KEYS, motion_metrics
from sketchmotion.svg.sketch import Sketch


def _line(start, end, segments: int = 1) -> np.ndarray:
    t = np.linspace(0.0, 1.0, 3 * segments + 1)[:, None]
    return (1 - t) * np.asarray(start, float) + t * np.asarray(end, float)


@pytest.fixture
def bar() -> Sketch:
    """One horizontal 100-px stroke plus a short vertical one (so the Delaunay mesh is not empty)."""
    return Sketch.from_strokes([_line((50, 100), (150, 100), 2), _line((100, 120), (100, 150))])


def _translated(sketch: Sketch, offsets) -> Animation:
    shifts = torch.tensor(offsets, dtype=torch.float32)[:, None, :]
    return Animation(sketch, sketch.points[None] + shifts)


def test_keys_and_per_frame_lengths(bar):
    metrics = motion_metrics(_translated(bar, [[0, 0], [0, 1], [0, 3], [1, 3], [2, 2]]))
    assert set(MOTION_METRIC_KEYS) <= set(metrics)
    assert all(isinstance(metrics[key], float) for key in MOTION_METRIC_KEYS)
    per_frame = metrics["per_frame"]
    assert {key: len(values) for key, values in per_frame.items()} == {
        "length_change": 5,
        "swept_area": 4,
        "arap_energy": 5,
        "jitter": 3,
        "motion_magnitude": 5,
    }
    for key in MOTION_METRIC_KEYS:
        assert metrics[key] == pytest.approx(float(np.mean(per_frame[key])))


def test_static_result_scores_zero_everywhere(two_stroke_sketch):
    metrics = motion_metrics(Animation.static(two_stroke_sketch, 6))
    for key in MOTION_METRIC_KEYS:
        assert metrics[key] == 0.0, key


def test_rigid_translation(bar):
    # moving down 2 px per frame: constant velocity, no shape change
    anim = _translated(bar, [[0, 2 * f] for f in range(5)])
    metrics = motion_metrics(anim)
    assert metrics["motion_magnitude"] == pytest.approx(np.mean([0, 2, 4, 6, 8]), rel=1e-5)
    assert metrics["length_change"] < 1e-6
    assert metrics["arap_energy"] < 1e-6
    assert metrics["jitter"] < 1e-5
    # the horizontal stroke sweeps 100 px × 2 px per transition, the vertical one sweeps nothing
    assert metrics["swept_area"] == pytest.approx(200.0, rel=1e-5)


def test_jitter_sees_back_and_forth(bar):
    shaky = motion_metrics(_translated(bar, [[0, 0], [3, 0], [0, 0], [3, 0], [0, 0]]))
    smooth = motion_metrics(_translated(bar, [[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]]))
    assert shaky["jitter"] == pytest.approx(6.0, rel=1e-5)  # |p₂ − 2p₁ + p₀| = |0 − 6 + 0| at every interior frame
    assert smooth["jitter"] < 1e-5 < shaky["jitter"]


def test_uniform_scale_changes_lengths_and_arap(bar):
    rest = bar.points
    centre = rest.mean(0)
    frames = torch.stack([rest, (rest - centre) * 1.2 + centre])
    metrics = motion_metrics(Animation(bar, frames))
    assert metrics["per_frame"]["length_change"] == pytest.approx([0.0, 0.2], abs=1e-5)
    assert metrics["length_change"] == pytest.approx(0.1, abs=1e-5)
    assert metrics["per_frame"]["arap_energy"][0] == pytest.approx(0.0, abs=1e-6)
    assert metrics["per_frame"]["arap_energy"][1] > 1.0


def test_metrics_are_in_256_px_units(bar):
    anim = _translated(bar, [[0, 0], [0, 2], [3, 1]])
    big_sketch = bar.rescaled(512)
    big = Animation(big_sketch, anim.points * 2)
    small_metrics, big_metrics = motion_metrics(anim), motion_metrics(big)
    for key in MOTION_METRIC_KEYS:
        assert big_metrics[key] == pytest.approx(small_metrics[key], rel=1e-4, abs=1e-6), key


def test_single_frame_animation(two_stroke_sketch):
    gen = torch.Generator().manual_seed(0)
    anim = Animation(two_stroke_sketch, two_stroke_sketch.points[None] + torch.randn(1, 10, 2, generator=gen))
    metrics = motion_metrics(anim)
    assert metrics["swept_area"] == 0.0 and metrics["jitter"] == 0.0
    assert metrics["per_frame"]["swept_area"] == [] and metrics["per_frame"]["jitter"] == []
    assert metrics["motion_magnitude"] > 0 and math.isfinite(metrics["arap_energy"])


def test_evaluation_import_is_light():
    import subprocess
    import sys

    code = "import sys, sketchmotion.evaluation; print(any(m.startswith(('transformers', 'diffusers')) for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
