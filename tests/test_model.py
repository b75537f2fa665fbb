"""The sketch and animation data model."""

import numpy as np
import pytest
import torch

from sketchmotion import Animation
from sketchmotion.errors import AnimationFileError, SVGError
from sketchmotion.svg.sketch import Sketch


def test_shared_joints_and_closed_strokes(two_stroke_sketch):
    s = two_stroke_sketch
    assert s.num_strokes == 2 and s.num_segments == 3 and s.num_points == 10
    # the closed stroke's two segments share their joint, and its last segment ends on its first point
    assert s.segments[1, 3] == s.segments[2, 0]
    assert s.segments[2, 3] == s.segments[1, 0]
    assert s.segment_widths.shape == (3,) and s.segment_stroke.tolist() == [0, 1, 1]
    assert s.stroke_point_indices(1) == [4, 5, 6, 7, 8, 9]


def test_bad_strokes_raise():
    with pytest.raises(SVGError):
        Sketch.from_strokes([[[0, 0], [1, 1]]])
    with pytest.raises(SVGError):
        Sketch.from_strokes([[[0, 0], [1, 1], [2, float("nan")], [3, 3]]])


def test_dict_round_trip(two_stroke_sketch):
    back = Sketch.from_dict(two_stroke_sketch.to_dict())
    assert torch.equal(back.points, two_stroke_sketch.points)
    assert torch.equal(back.segments, two_stroke_sketch.segments)
    assert back.strokes == two_stroke_sketch.strokes


def test_animation_save_load_lossless(tmp_path, two_stroke_sketch):
    gen = torch.Generator().manual_seed(0)
    pts = two_stroke_sketch.points[None] + torch.randn(5, 10, 2, generator=gen)
    anim = Animation(two_stroke_sketch, pts, fps=12, metadata={"prompt": "a test"})
    path = anim.save(tmp_path / "run.npz")
    back = Animation.load(path)
    assert torch.equal(back.points, anim.points)
    assert back.fps == 12 and back.metadata["prompt"] == "a test" and back.num_frames == 5
    assert not list(tmp_path.glob(".*part*"))


def test_animation_load_rejects_other_files(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(AnimationFileError):
        Animation.load(bad)
    np.savez(tmp_path / "y.npz", points=np.zeros((1, 2, 2)))
    with pytest.raises(AnimationFileError):
        Animation.load(tmp_path / "y.npz")
    with pytest.raises(AnimationFileError):
        Animation.load(tmp_path / "missing.npz")
