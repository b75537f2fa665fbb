"""The coarse stage of a target fit (sketchmotion.optim.register) and the global start of the motion networks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from sketchmotion import Animation, load_sketch
from sketchmotion.evaluation.global_motion import global_motion
from sketchmotion.motion import build_motion_model
from sketchmotion.optim.register import RegisterConfig, Similarity, candidate_grid, register_similarity
from sketchmotion.render import coverage_to_rgb, rasterize
from sketchmotion.svg.objects import assign_objects

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _motion(frames: int, sketch) -> Similarity:
    """A large whole-drawing motion: a 40° turn, x0.75 -> x1.3, and 60 canvas px across."""
    u = torch.linspace(0, 1, frames)
    return Similarity(angle=torch.deg2rad(-10 + 40 * u), scale=0.75 + 0.55 * u,
                      shift=torch.stack([-30 + 60 * u, 20 * u], -1) * sketch.canvas_size / 256,
                      centre=sketch.points.mean(0), cost=torch.zeros(frames))


def _frames(sketch, points: torch.Tensor, size: int) -> torch.Tensor:
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, size, canvas_size=sketch.canvas_size))


@pytest.mark.parametrize("name", ["horse", "wine_glass"])
def test_search_finds_each_frames_similarity(name):
    sketch = load_sketch(EXAMPLES / f"{name}.svg", canvas_size=256)
    truth = _motion(6, sketch)
    found = register_similarity(sketch, _frames(sketch, truth.apply(sketch.points), 128))
    # within a grid step: 5° of turn, one of 13 log-scale steps (0.1), one px of the 64-px search (4 canvas px)
    assert (torch.rad2deg(found.angle - truth.angle).abs() <= 5.0).all(), torch.rad2deg(found.angle)
    assert ((found.scale / truth.scale).log().abs() <= 0.1).all(), found.scale
    assert ((found.shift - truth.shift).abs() <= 8.0).all(), found.shift
    assert torch.allclose(found.centre, sketch.points.mean(0))


def test_the_grid_holds_the_rest_pose_and_continuity_keeps_an_ambiguous_frame_in_place():
    angles, scales = candidate_grid(RegisterConfig())
    assert ((angles == 0) & (scales == 1)).any() and angles.shape == scales.shape == (25 * 13,)
    sketch = load_sketch(EXAMPLES / "horse.svg", canvas_size=256)
    truth = _motion(4, sketch)
    frames = _frames(sketch, truth.apply(sketch.points), 64)
    frames[2] = 1.0  # a blank frame: nothing to cover, any placement costs the same
    found = register_similarity(sketch, frames)
    assert abs(math.degrees(float(found.angle[2] - found.angle[1]))) <= 5 and (found.shift[2] - found.shift[1]).abs().max() <= 4


@pytest.mark.parametrize("kind", ["livesketch", "field"])
@pytest.mark.parametrize("objects", ["none", "groups"])
def test_set_global_motion_starts_the_network_at_the_similarity(kind, objects):
    sketch = assign_objects(load_sketch(EXAMPLES / "kite_and_ball.svg", canvas_size=256), objects)
    assert sketch.num_objects == (1 if objects == "none" else 2)
    model = build_motion_model(kind, sketch, 5)
    truth = _motion(5, sketch)
    model.set_global_motion(truth.angle, truth.scale, truth.shift, truth.centre)
    out = model()
    assert (out.global_points - truth.apply(sketch.points)).abs().max() < 1e-3  # the similarity, exactly
    assert (out.points - out.global_points).abs().max() < 0.5  # the local path untouched (near zero at the start)
    measured = global_motion(out.points.detach(), sketch.points)
    assert torch.allclose(measured.angle.float(), torch.rad2deg(truth.angle), atol=0.5)


def test_a_far_target_is_followed_from_the_first_step_only_when_registered(tmp_path):
    sketch = load_sketch(EXAMPLES / "wine_glass.svg", canvas_size=256)
    truth = _motion(6, sketch)
    Animation(sketch, truth.apply(sketch.points), fps=8).save(tmp_path / "target.npz")
    runner = CliRunner()
    errors = {}
    for init in ("register", "rest"):
        args = ["animate", str(EXAMPLES / "wine_glass.svg"), "--target", str(tmp_path / "target.npz"), "--steps", "15", "--size", "64",
                "--run-dir", str(tmp_path / init)] + ([] if init == "register" else ["--global-init", "rest"])
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
        assert ("registered the target" in result.output) == (init == "register")
        assert json.loads((tmp_path / init / "config.json").read_text())["optim"]["global_init"] == init
        fitted = Animation.load(tmp_path / init / "animation.npz").points
        errors[init] = float((fitted - truth.apply(sketch.points)).pow(2).sum(-1).mean().sqrt())
    assert errors["register"] < 10.0 and errors["register"] < 0.3 * errors["rest"], errors  # 15 steps: the rest start is left ~30 px off
    refused = runner.invoke(app, ["animate", str(EXAMPLES / "wine_glass.svg"), "moving left", "--global-init", "register",
                                  "--run-dir", str(tmp_path / "sds")])
    assert refused.exit_code != 0 and "--global-init" in refused.output and not (tmp_path / "sds").exists()
    bad = runner.invoke(app, ["animate", str(EXAMPLES / "wine_glass.svg"), "--target", str(tmp_path / "target.npz"),
                              "--global-init", "sideways", "--run-dir", str(tmp_path / "bad")])
    assert bad.exit_code != 0 and "rest or register" in bad.output
