"""Any frame rate: keyframes resampled in time (``geometry/timing.py``) and the exports that carry them.

The resampled curve hits every keyframe exactly and is C1 where promised (cubic; across the
closing step too when periodic); ``export --fps`` writes it into every output, the animated SVG's
SMIL values and keyTimes and the Lottie keyframes included.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET

import pytest
import torch
from PIL import Image, ImageSequence
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.errors import ConfigError
from sketchmotion.geometry.timing import (
    INTERPOLATIONS,
    keyframe_tangents,
    periodic_degree,
    periodic_projection,
    resample_keyframes,
    resample_times,
)
from sketchmotion.writers import write_outputs
from sketchmotion.writers.animated_svg import source_frame_points
from sketchmotion.writers.lottie import lottie_frame_points
from sketchmotion_cli.app import app

SVG_NS = "{http://www.w3.org/2000/svg}"
KEYFRAMES = 6


def _keyframes(num_frames: int = KEYFRAMES, points: int = 5, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return (torch.randn(num_frames, points, 2, generator=generator) * 10).to(dtype)


# ---------------------------------------------------------------- the curve


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("method", INTERPOLATIONS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_resampling_hits_every_keyframe_exactly(method, periodic, dtype):
    keys = _keyframes(dtype=dtype)
    at_keys = resample_keyframes(keys, torch.arange(KEYFRAMES, dtype=torch.float64), method, periodic)
    assert at_keys.dtype == dtype and torch.equal(at_keys, keys)
    # 6 keyframes at 8 fps replayed at 20 fps: output frames 0, 5, 10, 15 are keyframes 0, 2, 4 (and 6 ≡ 0)
    times = resample_times(KEYFRAMES, 8.0, 20.0)
    assert times.numel() == 15
    out = resample_keyframes(keys, times, method, periodic)
    for frame_idx, key_idx in ((0, 0), (5, 2), (10, 4)):
        assert torch.equal(out[frame_idx], keys[key_idx])


def test_resample_times_keep_the_duration():
    for frames, fps_in, fps_out in ((24, 8.0, 60.0), (8, 8.0, 30.0), (8, 8.0, 3.0), (5, 12.5, 24.0), (24, 8.0, 8.0)):
        times = resample_times(frames, fps_in, fps_out)
        assert abs(times.numel() / fps_out - frames / fps_in) <= 0.5 / fps_out + 1e-9
        assert torch.allclose(times[1:] - times[:-1], torch.tensor(fps_in / fps_out, dtype=torch.float64))
    assert torch.equal(resample_times(24, 8.0, 8.0), torch.arange(24, dtype=torch.float64))
    with pytest.raises(ConfigError):
        resample_times(8, 8.0, float("nan"))


def _derivatives(keys: torch.Tensor, time: float, method: str, periodic: bool, step: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor]:
    """One-sided finite-difference derivatives (points per keyframe) just before and after ``time``."""
    times = torch.tensor([time - step, time, time + step], dtype=torch.float64)
    before, at, after = resample_keyframes(keys, times, method, periodic)
    return (at - before) / step, (after - at) / step


@pytest.mark.parametrize("periodic", [False, True])
def test_cubic_is_c1_at_every_keyframe_and_linear_is_not(periodic):
    keys = _keyframes()
    inner = range(KEYFRAMES) if periodic else range(1, KEYFRAMES - 1)  # periodic: t = 0 is the closing step's end
    tangents = keyframe_tangents(keys, periodic)
    for key_idx in inner:
        left, right = _derivatives(keys, float(key_idx), "cubic", periodic)
        assert torch.allclose(left, right, atol=1e-4), key_idx
        assert torch.allclose(right, tangents[key_idx], atol=1e-4)  # Catmull-Rom's tangent
        left, right = _derivatives(keys, float(key_idx), "linear", periodic)
        assert not torch.allclose(left, right, atol=1e-2)  # the test can fail: a kink at every keyframe
    # the curve itself is continuous in between (no jumps inside a piece)
    dense = resample_keyframes(keys, torch.linspace(0, KEYFRAMES - 1, 2001, dtype=torch.float64), "cubic", periodic)
    assert (dense[1:] - dense[:-1]).abs().max() < 0.2


def test_periodic_resampling_wraps_and_closes_on_the_first_keyframe():
    keys = _keyframes()
    times = torch.tensor([0.3, 2.7, 5.5], dtype=torch.float64)
    for method in INTERPOLATIONS:
        base = resample_keyframes(keys, times, method, periodic=True)
        assert torch.allclose(resample_keyframes(keys, times + KEYFRAMES, method, periodic=True), base, atol=1e-9)
        assert torch.allclose(resample_keyframes(keys, times - 2 * KEYFRAMES, method, periodic=True), base, atol=1e-9)
        # the closing piece runs from the last keyframe to the first: near t = F it is near keyframe 0
        near_end = resample_keyframes(keys, torch.tensor([KEYFRAMES - 1e-9], dtype=torch.float64), method, periodic=True)
        assert torch.allclose(near_end[0], keys[0], atol=1e-6)
    linear = resample_keyframes(keys, torch.tensor([5.5], dtype=torch.float64), "linear", periodic=True)
    assert torch.allclose(linear[0], (keys[5] + keys[0]) / 2)


def test_unlooped_resampling_holds_the_ends():
    keys = _keyframes()
    for method in INTERPOLATIONS:
        out = resample_keyframes(keys, torch.tensor([-1.0, 5.0, 5.4, 9.0], dtype=torch.float64), method)
        assert torch.equal(out[0], keys[0]) and all(torch.equal(row, keys[-1]) for row in out[1:])
    linear = resample_keyframes(keys, torch.tensor([2.25], dtype=torch.float64), "linear")
    assert torch.allclose(linear[0], 0.75 * keys[2] + 0.25 * keys[3])


def test_resampling_is_batched_and_differentiable():
    keys = _keyframes(points=4)
    times = torch.linspace(-0.5, 7.5, 17, dtype=torch.float64)
    for periodic in (False, True):
        together = resample_keyframes(keys, times, "cubic", periodic)
        for point_idx in range(4):
            alone = resample_keyframes(keys[:, point_idx], times, "cubic", periodic)
            assert torch.allclose(together[:, point_idx], alone)
        assert torch.autograd.gradcheck(lambda k: resample_keyframes(k, times, "cubic", periodic), (keys.clone().requires_grad_(True),))
    assert torch.equal(resample_keyframes(keys[:1], times), keys[:1].expand(17, -1, -1))  # one keyframe: a still
    with pytest.raises(ConfigError, match="interpolation"):
        resample_keyframes(keys, times, "quadratic")


def test_periodic_projection_keeps_low_harmonics_and_is_circulant():
    for frames, harmonics, degree in ((8, 4, 2), (24, 4, 4), (3, 4, 1), (12, 1, 1)):
        assert periodic_degree(frames, harmonics) == degree
        projection = periodic_projection(frames, harmonics)
        assert torch.allclose(projection @ projection, projection, atol=1e-12) and torch.allclose(projection, projection.T)
        assert torch.allclose(torch.roll(projection, (1, 1), (0, 1)), projection)  # commutes with a cyclic shift
        phase = 2 * math.pi * torch.arange(frames, dtype=torch.float64) / frames
        kept = 3 + torch.cos(degree * phase) - 2 * torch.sin(phase)
        assert torch.allclose(projection @ kept, kept, atol=1e-12)
        if degree + 1 < frames / 2:
            assert torch.allclose(projection @ torch.cos((degree + 1) * phase), torch.zeros(frames, dtype=torch.float64), atol=1e-12)


# ---------------------------------------------------------------- the animation and its exports


def _animation(loop: bool = False, fps: float = 8.0) -> Animation:
    from sketchmotion.svg.sketch import Sketch

    sketch = Sketch.from_strokes([[[20, 20], [60, 10], [100, 40], [120, 90]], [[30, 100], [70, 120], [110, 100], [130, 60]]])
    keys = sketch.points[None] + _keyframes(KEYFRAMES, sketch.num_points, dtype=torch.float32)
    return Animation(sketch, keys, fps=fps, metadata={"prompt": "a wiggle", "loop": loop})


def test_animation_resampled_keeps_frame_zero_duration_and_loop():
    anim = _animation(loop=True)
    fast = anim.resampled(30.0)
    assert fast.fps == 30.0 and fast.num_frames == 23 and fast.loop
    assert torch.equal(fast.points[0], anim.points[0])  # frame 0 is the first keyframe itself
    assert abs(fast.duration - anim.duration) <= 0.5 / 30 + 1e-9  # 22.5 frames: rounded up
    assert fast.metadata["keyframes"] == {"frames": KEYFRAMES, "fps": 8.0, "interpolate": "cubic"}
    assert anim.resampled(8.0) is anim
    times = resample_times(KEYFRAMES, 8.0, 30.0)
    assert torch.allclose(fast.points.double(), resample_keyframes(anim.points.double(), times, "cubic", periodic=True), atol=1e-5)
    # unlooped, the same keyframes give another curve after the last keyframe (held, not closing)
    held = _animation(loop=False).resampled(30.0)
    assert torch.equal(held.points[-1], anim.points[-1]) and not torch.allclose(fast.points[-1], anim.points[-1])


def _numbers(text: str) -> list[float]:
    return [float(value) for value in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]


def _run_export(*args: str):
    return CliRunner().invoke(app, ["export", *args])


@pytest.mark.parametrize("loop", [False, True])
def test_export_fps_writes_the_resampled_curve_into_smil_lottie_and_gif(tmp_path, loop):
    anim = _animation(loop=loop)
    anim.save(tmp_path / "run.npz")
    out = tmp_path / "out"
    result = _run_export(str(tmp_path / "run.npz"), "-o", f"{out}/a.svg", "-o", f"{out}/a.lottie.json", "-o", f"{out}/a.gif",
                         "--fps", "20", "--size", "48")
    assert result.exit_code == 0, result.output
    count = 15  # 6 keyframes at 8 fps of 1/20 s: the clip's 0.75 s
    assert f"{count} frames at 20 fps from {KEYFRAMES} keyframes at 8 fps (cubic)" in result.stdout
    expected = anim.resampled(20.0)
    # SMIL: one value per output frame at keyTimes j / N, the resampled points in source units
    animate = ET.parse(out / "a.svg").getroot().find(f"{SVG_NS}path/{SVG_NS}animate")
    key_times = [float(t) for t in animate.get("keyTimes").split(";")]
    assert key_times == pytest.approx([j / count for j in range(count)], abs=1e-6)  # 6 decimals
    assert float(animate.get("dur").rstrip("s")) == pytest.approx(count / 20)
    values = animate.get("values").split(";")
    assert len(values) == count
    source = source_frame_points(expected)
    stroke_points = expected.sketch.stroke_point_indices(0)
    for frame_idx, value in enumerate(values):
        written = torch.tensor(_numbers(value), dtype=torch.float64).view(-1, 2)
        assert torch.allclose(written, torch.from_numpy(source[frame_idx, stroke_points]), atol=1e-5), frame_idx
    # the curve between keyframes is not the keyframes' straight line: frame 1 (t = 0.4 keyframes)
    straight = 0.6 * anim.points[0] + 0.4 * anim.points[1]
    assert not torch.allclose(expected.points[1], straight, atol=1e-2)
    # Lottie: a keyframe per output frame at times 0 … N − 1, at fr = 20
    doc = json.loads((out / "a.lottie.json").read_text())
    assert doc["fr"] == 20 and doc["op"] == count
    layer = next(layer for layer in doc["layers"] if layer["nm"] == "stroke-0")
    path = layer["shapes"][0]["it"][0]
    keyframes = path["ks"]["k"]
    assert [key["t"] for key in keyframes] == list(range(count))
    lottie_points = lottie_frame_points(expected)
    first_vertex = stroke_points[0]
    for frame_idx, key in enumerate(keyframes):
        vertex = key["s"][0]["v"][0]
        assert vertex == pytest.approx(lottie_points[frame_idx, first_vertex].tolist(), abs=1e-4)
    with Image.open(out / "a.gif") as gif:
        durations = [frame.info["duration"] for frame in ImageSequence.Iterator(gif)]
    assert len(durations) == count and set(durations) == {50}


def test_export_interpolate_linear_and_bad_rates(tmp_path):
    _animation().save(tmp_path / "run.npz")
    result = _run_export(str(tmp_path / "run.npz"), "-o", str(tmp_path / "a.svg"), "--fps", "16", "--interpolate", "linear")
    assert result.exit_code == 0, result.output
    values = ET.parse(tmp_path / "a.svg").getroot().find(f"{SVG_NS}path/{SVG_NS}animate").get("values").split(";")
    anim = _animation()
    midway = source_frame_points(Animation(anim.sketch, (anim.points[0] + anim.points[1]) / 2, 16))[0]
    stroke_points = anim.sketch.stroke_point_indices(0)
    assert torch.allclose(torch.tensor(_numbers(values[1])).view(-1, 2).double(), torch.from_numpy(midway[stroke_points]), atol=1e-4)
    for args, needle in ((["--fps", "1000"], "1000"), (["--fps", "0"], "--fps"), (["--interpolate", "quadratic"], "quadratic")):
        result = _run_export(str(tmp_path / "run.npz"), "-o", str(tmp_path / "b.gif"), *args)
        assert result.exit_code == 2 and needle in result.output, result.output
        assert not (tmp_path / "b.gif").exists()


def test_write_outputs_resamples_once_for_every_writer(tmp_path):
    anim = _animation(loop=True)
    gif, folder = tmp_path / "a.gif", tmp_path / "frames"
    write_outputs(anim, [gif, f"{folder}/"], size=32, fps=24.0)
    manifest = json.loads((folder / "frames.json").read_text())
    assert manifest["num_frames"] == 18 and manifest["fps"] == 24
    with pytest.raises(ConfigError, match="at most"):
        write_outputs(anim, [tmp_path / "b.gif"], fps=240.0 * 2)
