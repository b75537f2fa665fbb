"""The track fitter (sketchmotion.optim.track): its pure functions, one frame's search, the CLI option.

The recovery of large motions of real drawings is in tests/test_recovery.py.
"""

from __future__ import annotations

import json
import math

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation, load_sketch
from sketchmotion.errors import ConfigError
from sketchmotion.evaluation.recovery import known_motion, rms_error, synthetic_sketch
from sketchmotion.optim import OptimConfig, fit
from sketchmotion.optim.track import (
    TrackConfig,
    ink_distance,
    motion_size,
    ink_field,
    place_strokes,
    rigid_motion,
    rotate,
    sample_strokes,
    stroke_shapes,
    track,
)
from sketchmotion.render import coverage_to_rgb, rasterize
from sketchmotion.svg.sketch import Sketch
from sketchmotion.svg.writer import sketch_to_svg
from sketchmotion_cli.app import app


def render(points: torch.Tensor, sketch: Sketch, size: int = 128) -> torch.Tensor:
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, size, canvas_size=sketch.canvas_size))


def test_ink_distance_is_the_exact_euclidean_distance_transform():
    from scipy.ndimage import distance_transform_edt

    generator = torch.Generator().manual_seed(0)
    ink = torch.rand(2, 40, 56, generator=generator) > 0.97
    frames = (1.0 - ink.float())[:, None].expand(-1, 3, -1, -1)  # ink black over white
    got = ink_distance(frames)
    assert got.shape == (2, 40, 56)
    for frame_ink, frame_got in zip(ink, got):
        want = distance_transform_edt(~frame_ink.numpy())
        assert torch.allclose(frame_got, torch.from_numpy(want).float(), atol=1e-4)
    with pytest.raises(Exception, match=r"\(F, 3, H, W\)"):
        ink_distance(frames[:, 0])


def test_ink_field_is_the_distance_to_the_middle_of_the_lines_ends_included():
    long_line = [[20, 64], [50, 64], [80, 64], [110, 64]]
    dash = [[40, 100.3], [42, 100.3], [44, 100.3], [46, 100.3]]  # 6 px, the length of a lizard's toe
    sketch = Sketch.from_strokes([long_line, dash], canvas_size=128, widths=2.5)
    field = ink_field(render(sketch.points[None], sketch))[0]  # (128, 128), px
    column = field[:, 64]
    assert float(column[63:65].min()) == 0.0  # the line's middle y = 64 lies between pixel rows 63 and 64
    assert float(column[50]) == pytest.approx(13.5, abs=0.6) and float(column[55]) > float(column[58]) > float(column[61])
    # a short stroke reads as little on its own ink, over its whole length, as on the long line:
    # nothing draws it onto more ink
    samples = sample_strokes(sketch.points, sketch, 8)
    from sketchmotion.optim.track import read_distance

    on_own = read_distance(field, samples, 128)
    assert float(on_own[8:].max()) <= 1.0 and float(on_own[8:].mean()) <= float(on_own[:8].mean()) + 0.3


def test_rigid_motion_and_motion_size_agree():
    generator = torch.Generator().manual_seed(1)
    points = torch.randn(12, 2, generator=generator) * 10 + 50
    owner = torch.tensor([0] * 5 + [1] * 7)
    centroids = torch.stack([points[owner == k].mean(0) for k in range(2)])
    angle, shift = torch.tensor([0.3, -1.1]), torch.tensor([[2.0, -1.0], [0.0, 4.0]])
    moved = rigid_motion(points, centroids, owner, angle, shift)
    for k in range(2):  # each stroke keeps its shape: pairwise distances are unchanged
        assert torch.allclose(torch.cdist(moved[owner == k], moved[owner == k]), torch.cdist(points[owner == k], points[owner == k]), atol=1e-4)
    radius = torch.stack([(points[owner == k] - centroids[k]).square().sum(-1).mean().sqrt() for k in range(2)])
    measured = torch.stack([(moved - points)[owner == k].square().sum(-1).mean().sqrt() for k in range(2)])
    assert torch.allclose(motion_size(angle, shift, radius), measured, atol=1e-4)
    # batched candidates (C, K) give the same as one at a time
    batch = rigid_motion(points, centroids, owner, torch.stack([angle, angle * 0]), torch.stack([shift, shift]))
    assert torch.allclose(batch[0], moved)


def test_stroke_shapes_forget_the_articulation_but_keep_the_deformation():
    sketch = synthetic_sketch()
    owner = sketch.point_stroke
    angle = torch.linspace(-0.8, 0.8, sketch.num_strokes)[None]  # (1, K)
    centroids = torch.stack([sketch.points[owner == k].mean(0) for k in range(sketch.num_strokes)])[None]
    rigid = rigid_motion(sketch.points[None], centroids, owner, angle, torch.full((1, sketch.num_strokes, 2), 5.0))
    assert torch.allclose(stroke_shapes(torch.zeros_like(rigid), sketch.points, angle, owner), sketch.points[None])
    bend = torch.zeros_like(rigid)
    bend[0, 1] = torch.tensor([3.0, 0.0])  # a non-rigid change of stroke 0 in the fitted frame
    shapes = stroke_shapes(bend, sketch.points, angle, owner)
    assert (shapes[0, 1] - sketch.points[1]).norm() == pytest.approx(3.0, abs=1e-5)
    assert torch.allclose(shapes[0, 1] - sketch.points[1], rotate(bend[0, 1], -angle[0, 0]), atol=1e-5)


def test_one_frame_search_puts_a_stroke_swung_across_another_back_on_its_ink():
    """Two crossing strokes; the first swings by 30° about its end, across the second: the search
    finds it (a gradient of the image loss from the rest pose does not reach that far)."""
    sketch = Sketch.from_strokes(
        [[[30, 30], [50, 45], [70, 60], [90, 75]], [[30, 100], [55, 80], [80, 60], [100, 40]]], canvas_size=128, widths=2.5
    )
    target = known_motion(sketch, "wave", 5, wave_degrees=30.0)[1]  # 30° at the first quarter
    field = ink_field(render(target[None], sketch))[0]
    placed, angle = place_strokes(sketch.points, field, sketch, TrackConfig())
    assert rms_error(placed[None], target[None]) < 0.6
    assert math.degrees(float(angle[0])) == pytest.approx(30.0, abs=2.0) and abs(float(angle[1])) < math.radians(1.0)
    samples = sample_strokes(placed, sketch, 4)
    assert samples.shape == (sketch.num_segments * 4, 2)


def test_track_needs_a_target_clip():
    sketch = synthetic_sketch()

    class NotATarget:
        def __call__(self, frames, step):
            raise AssertionError("not called")

    with pytest.raises(ConfigError, match="target clip"):
        fit(sketch, None, NotATarget(), [], OptimConfig(steps=1, num_frames=2, render_size=32, fitter="track"))
    with pytest.raises(ConfigError, match="fitter"):
        OptimConfig(fitter="icp").validate()


def test_track_recovers_the_synthetic_wave_in_few_steps():
    from sketchmotion.guidance.target import TargetVideoGuidance

    sketch = synthetic_sketch()
    target = known_motion(sketch, "wave", 4)
    start = rms_error(sketch.points[None].expand_as(target), target)
    result = track(sketch, TargetVideoGuidance(render(target, sketch)), [], OptimConfig(steps=20, num_frames=4, render_size=128))
    assert rms_error(result.points, target) < 0.1 * start
    assert len(result.history) == 20 and "track_seconds" in result.history[0]


def test_animate_cli_fitter_track(tmp_path):
    svg = tmp_path / "small.svg"
    svg.write_text(sketch_to_svg(synthetic_sketch(), coordinates="canvas"))
    loaded = load_sketch(svg, canvas_size=128)
    target_points = known_motion(loaded, "wave", 5)
    Animation(loaded, target_points, fps=8).save(tmp_path / "target.npz")
    runner = CliRunner()
    result = runner.invoke(
        app,
        ["animate", str(svg), "--target", str(tmp_path / "target.npz"), "--fitter", "track", "--steps", "10", "--size", "64",
         "--canvas", "128", "--motion", "field", "--run-dir", str(tmp_path / "run")],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    anim = Animation.load(tmp_path / "run" / "animation.npz")
    assert rms_error(anim.points, target_points) < 0.2 * rms_error(loaded.points[None].expand_as(target_points), target_points)
    assert json.loads((tmp_path / "run" / "config.json").read_text())["optim"]["fitter"] == "track"
    refused = runner.invoke(app, ["animate", str(svg), "moving left", "--fitter", "track", "--run-dir", str(tmp_path / "sds")])
    assert refused.exit_code != 0 and "--fitter track" in refused.output
