"""``animate --loop``: the motion is periodic, so the loop does not jump from the last frame to the first.

Built into the motion: both networks read time as the phase ``2π f / F`` where they read it and
keep their per-frame outputs on the periodic motions (``MotionModel._looped``), and LA's
consecutive terms include the closing step. Measured here on every looped fit of a periodic
target: the closing step (last frame -> first, RMS over the control points) is at most the median
of the other steps.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation, load_sketch
from sketchmotion.errors import ConfigError
from sketchmotion.evaluation.recovery import rms_error, synthetic_sketch
from sketchmotion.geometry.timing import periodic_projection
from sketchmotion.guidance.target import TargetVideoGuidance
from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig, swept_area
from sketchmotion.losses.length_area import close_loop
from sketchmotion.motion import MOTION_KINDS, build_motion_model
from sketchmotion.motion.field import periodic_features
from sketchmotion.optim import RunConfig, apply_target_defaults, optimise
from sketchmotion.pipeline import check_loop
from sketchmotion.render import coverage_to_rgb, rasterize
from sketchmotion.svg.writer import sketch_to_svg
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
FRAMES, SIZE, CANVAS = 8, 64, 128
runner = CliRunner()


def step_sizes(points: torch.Tensor) -> torch.Tensor:
    """``(F,)`` RMS over the control points of each step ``f -> f + 1``, the last being ``F − 1 -> 0``."""
    return (torch.roll(points, -1, dims=0) - points).pow(2).sum(-1).mean(-1).sqrt()


def closing_ratio(points: torch.Tensor) -> float:
    """The closing step over the median of the other ``F − 1`` steps."""
    steps = step_sizes(points.double())
    return float(steps[-1] / steps[:-1].median())


def periodic_motion(sketch, num_frames: int = FRAMES, radius: float = 10.0) -> torch.Tensor:
    """``(F, P, 2)``: the drawing goes right and comes back on an ellipse, ``(r (1 − cos θ), ½ r sin θ)``,
    ``θ = 2π f / F``; frame 0 is the drawing and the closing step is one of the slow ones."""
    theta = 2 * math.pi * torch.arange(num_frames) / num_frames
    shift = torch.stack([1 - torch.cos(theta), 0.5 * torch.sin(theta)], dim=-1) * radius
    return sketch.points[None] + shift[:, None]


def render(points, sketch, size: int = SIZE):
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, size, canvas_size=sketch.canvas_size))


def out_of_band(points: torch.Tensor, harmonics: int = 4) -> float:
    """How much of a motion lies outside the periodic motions a looped network makes: ``‖(I − Π) x‖ / ‖x − x̄‖``."""
    flat = points.double().reshape(points.shape[0], -1)
    projection = periodic_projection(points.shape[0], harmonics)
    centred = flat - flat.mean(0)
    return float((flat - projection @ flat).norm() / centred.norm())


# ---------------------------------------------------------------- the networks


@pytest.mark.parametrize("kind", MOTION_KINDS)
def test_a_looped_network_makes_periodic_motion(kind):
    sketch = synthetic_sketch()
    model = build_motion_model(kind, sketch, 12, periodic=True)
    first = model()
    assert (first.points[0] - sketch.points).norm(dim=-1).max() < 0.1  # frame 0 starts at the drawing, as unlooped
    with torch.no_grad():  # any parameters: the outputs stay periodic
        generator = torch.Generator().manual_seed(1)
        for param in model.parameters():
            param.add_(torch.randn(param.shape, generator=generator) * 0.05)
    out = model()
    projection = periodic_projection(12, model.config.loop_harmonics)
    local = out.local_offsets.detach().double().reshape(12, -1)
    shift = out.affine[:, :, 2].detach().double()
    assert local.std() > 0.01 and shift.std() > 0.01
    assert torch.allclose(projection @ local, local, atol=1e-4 * float(local.abs().max()))
    assert torch.allclose(projection @ shift, shift, atol=1e-4 * float(shift.abs().max()))
    unlooped = build_motion_model(kind, sketch, 12)
    assert not unlooped.periodic and not hasattr(unlooped, "loop_projection")
    assert out_of_band(unlooped_motion(unlooped)) > 0.05  # the check above can fail: unlooped motion is not band-limited
    with pytest.raises(ConfigError, match="at least 3 frames"):
        build_motion_model(kind, sketch, 2, periodic=True)


def unlooped_motion(model) -> torch.Tensor:
    with torch.no_grad():
        generator = torch.Generator().manual_seed(1)
        for param in model.parameters():
            param.add_(torch.randn(param.shape, generator=generator) * 0.05)
    return model().local_offsets.detach()


def test_the_field_reads_the_phase():
    """Frame F would have frame 0's features: the field's looped time input is periodic."""
    phase = torch.tensor([[0.0], [2 * math.pi], [math.pi / 3]])
    features = periodic_features(phase, 4)
    assert features.shape == (3, 8) and torch.allclose(features[0], features[1], atol=1e-5)
    assert not torch.allclose(features[0], features[2])


@pytest.mark.parametrize("kind", ["field", pytest.param("livesketch", marks=pytest.mark.slow)])  # livesketch: ~10 s
def test_a_looped_fit_of_a_periodic_target_closes_without_a_jump(kind):
    sketch = synthetic_sketch()
    target = periodic_motion(sketch)
    config = apply_target_defaults(RunConfig(motion_kind=kind)).optim
    config.steps, config.num_frames, config.render_size = 60, FRAMES, SIZE
    model = build_motion_model(kind, sketch, FRAMES, periodic=True)
    regularizers = [LengthAreaLoss(sketch, LossConfig(), periodic=True), ARAPLoss(sketch, LossConfig())]
    points = optimise(sketch, model, TargetVideoGuidance(render(target, sketch)), regularizers, config).points
    assert rms_error(points, target) < 1.0  # it followed the target (10 px away at most) ...
    assert closing_ratio(points) <= 1.0  # ... and the last frame steps back to the first like any other step


# ---------------------------------------------------------------- the closing step in LA


def test_length_area_counts_the_closing_step():
    sketch = synthetic_sketch()
    generator = torch.Generator().manual_seed(0)
    points = sketch.points[None] + torch.randn(FRAMES, sketch.num_points, 2, generator=generator).cumsum(0)
    for config in (LossConfig(), LossConfig(length_mode="both", area_split=True)):
        looped = LengthAreaLoss(sketch, config, periodic=True)(points)
        closed = LengthAreaLoss(sketch, config)(close_loop(points))
        if config.length_mode == "both":  # "initial" counts frame 0 once, not twice
            rest = LengthAreaLoss(sketch, LossConfig(length_mode="initial"))(points[:1])["length"]
            closed["length"] = closed["length"] - rest
        for name in ("length", "area"):
            assert float(looped[name]) == pytest.approx(float(closed[name]), rel=1e-5)
        # a loop has no first frame: the looped terms do not change when the frames are rotated
        rolled = LengthAreaLoss(sketch, config, periodic=True)(torch.roll(points, 3, dims=0))
        for name in ("length", "area"):
            assert float(rolled[name]) == pytest.approx(float(looped[name]), rel=1e-4)
    unlooped = LengthAreaLoss(sketch)(points)
    assert float(unlooped["area"]) < float(LengthAreaLoss(sketch, periodic=True)(points)["area"])
    per_step = swept_area(points, sketch, periodic=True)
    assert per_step.shape == (FRAMES, sketch.num_strokes)
    assert torch.allclose(per_step[-1], swept_area(points[[FRAMES - 1, 0]], sketch)[0])
    assert torch.equal(per_step[:-1], swept_area(points, sketch))


def test_loop_in_the_run_config():
    config = RunConfig.from_dict(RunConfig(loop=True).to_dict())
    assert config.loop is True and RunConfig().loop is False
    check_loop(config)
    for bad, message in ((RunConfig(loop="yes"), "true or false"), (RunConfig(loop=True).with_overrides({"optim.num_frames": 2}), "3 frames"),
                         (RunConfig(loop=True).with_overrides({"optim.fitter": "track"}), "track")):
        with pytest.raises(ConfigError, match=message):
            check_loop(bad)


# ---------------------------------------------------------------- through the CLI


@pytest.fixture
def periodic_target(tmp_path):
    """An SVG of the synthetic sketch and a periodic target animation of it (``target.npz``)."""
    svg = tmp_path / "small.svg"
    svg.write_text(sketch_to_svg(synthetic_sketch(), coordinates="canvas"))
    loaded = load_sketch(svg, canvas_size=CANVAS)
    target = periodic_motion(loaded)
    Animation(loaded, target, fps=8).save(tmp_path / "target.npz")
    return svg, tmp_path / "target.npz", target


@pytest.mark.parametrize("network", ["field", pytest.param("livesketch", marks=pytest.mark.slow)])
def test_animate_loop_with_a_periodic_target_through_the_cli(tmp_path, periodic_target, network):
    svg, target_file, target = periodic_target
    run_dir, gif = tmp_path / "run", tmp_path / "loop.gif"
    result = runner.invoke(app, ["animate", str(svg), "--target", str(target_file), "--loop", "--motion", network, "--steps", "40",
                                 "--size", str(SIZE), "--canvas", str(CANVAS), "--run-dir", str(run_dir), "-o", str(gif), "--fps", "24"],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    config = json.loads((run_dir / "config.json").read_text())
    assert config["loop"] is True and config["fps"] == 8
    anim = Animation.load(run_dir / "animation.npz")
    assert anim.loop and anim.num_frames == FRAMES
    assert rms_error(anim.points, target) < 0.5 * rms_error(anim.sketch.points[None].expand_as(target), target)
    assert closing_ratio(anim.points) <= 1.0
    # the GIF: the same second at 24 fps, resampled periodically, so its own last step is no jump either
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames == 24
    assert closing_ratio(anim.resampled(24.0).points) <= 1.0
    # --resume keeps the loop (its network is the looped one: the checkpoint loads into it)
    resumed = runner.invoke(app, ["animate", "--resume", str(run_dir), "--steps", "45"], catch_exceptions=False)
    assert resumed.exit_code == 0, resumed.output
    again = Animation.load(run_dir / "animation.npz")
    assert json.loads((run_dir / "config.json").read_text())["loop"] is True and again.loop and again.metadata["steps"] == 45
    assert closing_ratio(again.points) <= 1.0


def test_loop_refusals_are_one_line_exit_2(tmp_path, periodic_target):
    svg, target_file, _ = periodic_target
    cases = [
        (["animate", str(svg), "--target", str(target_file), "--loop", "--frames", "2", "--run-dir", str(tmp_path / "a")], "at least 3 frames"),
        (["animate", str(svg), "--target", str(target_file), "--loop", "--fitter", "track", "--run-dir", str(tmp_path / "b")], "--fitter joint"),
    ]
    unlooped = tmp_path / "unlooped"
    unlooped.mkdir()
    RunConfig(sketch=str(svg), target=str(target_file)).save(unlooped / "config.json")
    cases.append((["animate", "--resume", str(unlooped), "--loop"], "not looped"))
    for args, needle in cases:
        result = runner.invoke(app, args)
        assert result.exit_code == 2, result.output
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], result.stderr
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    from sketchmotion.testing import make_tiny_model

    return make_tiny_model(tmp_path_factory.mktemp("tiny") / "t2v")


def test_loop_with_sds_and_the_paper_schedule(tiny_model, tmp_path):
    """SDS through a tiny random prior (and the refinement MLP of the paper's schedule): the motion it
    makes is on the looped network's periodic motions (up to the global path's rotation, second order)."""
    run_dir = tmp_path / "run"
    result = runner.invoke(app, ["animate", str(HORSE), "a galloping horse", "--model", str(tiny_model), "--loop", "--steps", "3",
                                 "--frames", "6", "--size", "32", "--device", "cpu", "--schedule", "paper", "--motion", "field",
                                 "--run-dir", str(run_dir), "-o", str(tmp_path / "out.svg"), "--fps", "12"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert json.loads((run_dir / "config.json").read_text())["loop"] is True
    anim = Animation.load(run_dir / "animation.npz")
    assert anim.loop and (anim.points - anim.sketch.points).abs().max() > 1e-3
    assert out_of_band(anim.points) < 0.05


def test_loop_with_the_video_method(tmp_path):
    """Generate, then fit (the shipped toy prior): the fit of the sampled clip loops."""
    run_dir = tmp_path / "run"
    result = runner.invoke(app, ["animate", str(HORSE), "moving left", "--model", "toy", "--method", "video", "--loop",
                                 "--sample-steps", "4", "--steps", "10", "--device", "cpu", "--run-dir", str(run_dir)],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert json.loads((run_dir / "config.json").read_text())["loop"] is True
    anim = Animation.load(run_dir / "animation.npz")
    assert anim.loop and (anim.points - anim.sketch.points).abs().max() > 0.1
    assert out_of_band(anim.points) < 0.05
