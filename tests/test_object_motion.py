"""A global motion per object: one affine path per object about its own centre, the local path shared;
one object is LiveSketch's network exactly."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from sketchmotion.motion import build_motion_model
from sketchmotion.motion.config import MotionConfig
from sketchmotion.svg.objects import assign_objects
from sketchmotion.svg.reader import load_sketch
from sketchmotion.svg.sketch import Sketch

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "kite_and_ball.svg"


def two_squares() -> Sketch:
    left = [[20, 20], [40, 20], [60, 20], [80, 20], [80, 40], [80, 60], [80, 80]]
    right = [[160, 160], [180, 160], [200, 160], [220, 160], [220, 180], [220, 200], [220, 220]]
    return Sketch.from_strokes([left, right], canvas_size=256, object_ids=["a", "b"])


@pytest.mark.parametrize("kind", ["livesketch", "field"])
def test_one_object_is_todays_network_exactly(kind):
    sketch = load_sketch(ROOT / "examples" / "horse.svg", canvas_size=256)
    assert sketch.num_objects == 1
    model = build_motion_model(kind, sketch, 4, MotionConfig(seed=3))
    out = model()
    assert out.affine.shape == (4, 2, 3) and out.object_affines.shape == (4, 1, 2, 3)
    assert torch.equal(out.object_affines[:, 0], out.affine)
    assert torch.allclose(model.object_centres[0], sketch.points.mean(0))
    # today's formula: one affine about the centre of mass
    from sketchmotion.geometry.affine import apply_affine

    assert torch.equal(out.global_points, apply_affine(model.rest, out.affine, model.centre))


@pytest.mark.parametrize("kind", ["livesketch", "field"])
def test_each_object_moves_with_its_own_affine_about_its_centre(kind):
    sketch = two_squares()
    model = build_motion_model(kind, sketch, 3, MotionConfig(seed=0))
    assert model.num_objects == 2
    affines = torch.zeros(3, 2, 2, 3)
    affines[..., 0, 0] = affines[..., 1, 1] = 1.0
    affines[:, 0, 0, 2] = -10.0  # object a moves left
    theta = math.radians(90)
    affines[:, 1, :, :2] = torch.tensor([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    out = model._output(torch.zeros(3, sketch.num_points, 2), affines)
    assert out.affine is None and out.object_affines is affines
    a = sketch.point_object == 0
    assert torch.allclose(out.global_points[:, a], sketch.points[a] + torch.tensor([-10.0, 0.0]))
    b = ~a
    centre_b = sketch.points[b].mean(0)
    turned = out.global_points[0, b] - centre_b
    rest_b = sketch.points[b] - centre_b
    assert torch.allclose(turned, torch.stack([-rest_b[:, 1], rest_b[:, 0]], -1), atol=1e-4)  # turned about b's centre
    # the network's own output has one affine per object, all differentiable
    real = model()
    assert real.object_affines.shape == (3, 2, 2, 3)
    real.points.sum().backward()
    assert all(p.grad is not None for p in model.global_parameters())


def test_scene_example_has_two_objects_with_groups():
    sketch = assign_objects(load_sketch(SCENE, canvas_size=256), "groups")
    assert [obj.id for obj in sketch.objects] == ["kite", "ball"]
    model = build_motion_model("livesketch", sketch, 4, MotionConfig())
    assert model().object_affines.shape == (4, 2, 2, 3)


def test_motion_metrics_per_object():
    from sketchmotion import Animation
    from sketchmotion.evaluation.motion_metrics import motion_metrics, object_motion_metrics

    sketch = two_squares()
    points = sketch.points[None].repeat(3, 1, 1)
    moved = sketch.point_object == 1
    points[1:, moved] += torch.tensor([5.0, 0.0])
    per_object = object_motion_metrics(Animation(sketch, points))
    assert set(per_object) == {"a", "b"}
    assert per_object["a"]["motion_magnitude"] == 0.0 and per_object["b"]["motion_magnitude"] > 3.0
    whole = motion_metrics(Animation(sketch, points))["motion_magnitude"]
    assert 0 < whole < per_object["b"]["motion_magnitude"]
    one = load_sketch(ROOT / "examples" / "horse.svg")
    assert object_motion_metrics(Animation(one, one.points[None].repeat(2, 1, 1))) == {}
