"""The loop learns motion without weights: target-video guidance recovers known motions.

Targets are made from the sketch itself with known motions over 8 frames at 128 px; after a bounded
number of steps the recovered control points must be within 1.5 px RMS of the target's, for both
motion networks, with and without the regularisers.
"""

from __future__ import annotations

import json

import pytest
import torch
import torch.nn.functional as F
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.evaluation.recovery import known_motion, rms_error, synthetic_sketch
from sketchmotion.guidance.target import TargetVideoGuidance, load_target_frames
from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig
from sketchmotion.motion import build_motion_model
from sketchmotion.optim import OptimConfig, RunConfig, apply_target_defaults, fit, optimise
from sketchmotion.render import coverage_to_rgb, rasterize
from sketchmotion.svg.sketch import Sketch
from sketchmotion.svg.writer import sketch_to_svg
from sketchmotion_cli.app import app

FRAMES, SIZE, STEPS = 8, 128, 100


def small_sketch() -> Sketch:
    """Eight CLIPasso-like strokes (one cubic each) in a 128-px canvas."""
    return synthetic_sketch()


def render(points: torch.Tensor, sketch: Sketch, size: int = SIZE) -> torch.Tensor:
    return coverage_to_rgb(rasterize(points, sketch.segments, sketch.segment_widths, size, canvas_size=sketch.canvas_size))


def recover(sketch, target, network, regularised, steps=STEPS):
    config = apply_target_defaults(RunConfig(motion_kind=network)).optim
    config.steps = steps
    config.num_frames, config.render_size = FRAMES, SIZE
    regularizers = [LengthAreaLoss(sketch, LossConfig()), ARAPLoss(sketch, LossConfig())] if regularised else []
    model = build_motion_model(network, sketch, FRAMES)
    guidance = TargetVideoGuidance(render(target, sketch))
    return optimise(sketch, model, guidance, regularizers, config).points


# Every (motion, network, regulariser) case runs in the default suite. The hardest is the plain
# LiveSketch wave (about 1.2 px): its error sits in one frame where the waving stroke and a
# neighbour trade parts, another explanation of nearly the same image, which LA + ARAP rule out.
# It passes because target mode steps that network with TensorwiseAdam: under Adam every output
# coordinate of its per-output last layer moves at the same speed (1.9 px after 100 steps).
CASES = [
    pytest.param(motion, network, regularised, id=f"{motion}-{network}-{'la+arap' if regularised else 'plain'}")
    for motion in ("translate", "rotate", "wave")
    for network in ("livesketch", "field")
    for regularised in (False, True)
]


@pytest.mark.parametrize(("motion", "network", "regularised"), CASES)
def test_recovers_known_motion(motion, network, regularised):
    sketch = small_sketch()
    target = known_motion(sketch, motion, FRAMES)
    start = rms_error(sketch.points[None].expand_as(target), target)
    recovered = recover(sketch, target, network, regularised)
    error = rms_error(recovered, target)
    assert error < 1.5, f"{motion}/{network}/{'reg' if regularised else 'plain'}: RMS {error:.3f} px (start {start:.2f})"


@pytest.mark.parametrize("network", [pytest.param("livesketch", marks=pytest.mark.slow), "field"])  # ~40 s each
@pytest.mark.parametrize("motion", ["translate", "rotate"])
def test_recovers_rigid_motion_of_a_real_sketch(motion, network):
    """examples/wine_glass.svg (13 strokes of 4 cubics, 133 points) with LA + ARAP: under 1 px in 60 steps."""
    from conftest import EXAMPLES

    from sketchmotion import load_sketch

    sketch = load_sketch(EXAMPLES / "wine_glass.svg", canvas_size=SIZE)
    target = known_motion(sketch, motion, FRAMES)
    recovered = recover(sketch, target, network, True, steps=60)
    assert rms_error(recovered, target) < 1.0


def track_recover(sketch, target, steps=100):
    """The track fitter (``--fitter track``) with LA + ARAP, as the ``--target`` path runs it."""
    config = OptimConfig(steps=steps, num_frames=FRAMES, render_size=SIZE, fitter="track")
    regularizers = [LengthAreaLoss(sketch, LossConfig()), ARAPLoss(sketch, LossConfig())]
    return fit(sketch, None, TargetVideoGuidance(render(target, sketch)), regularizers, config).points


def test_wave_of_a_long_stroke_through_a_real_sketch():
    """The wine glass's first stroke (the bowl's 72-px left side) waving ±25° about its first point,
    through the rest of the glass: the joint fit ends at 7.5–8 px of a 256-px canvas (docs/benchmarks.md,
    "Motion recovery"); the track fitter follows it to within 1.5 px (0.08 measured), LA + ARAP included."""
    from conftest import EXAMPLES

    from sketchmotion import load_sketch

    sketch = load_sketch(EXAMPLES / "wine_glass.svg", canvas_size=SIZE)
    target = known_motion(sketch, "wave", FRAMES)
    to_256 = 256 / SIZE
    assert rms_error(sketch.points[None].expand_as(target), target) * to_256 > 7.0
    assert rms_error(track_recover(sketch, target), target) * to_256 < 1.5


@pytest.mark.slow
@pytest.mark.parametrize(("name", "stroke_idx"), [("dolphin", 9), ("surfer", 9), ("lizard", 2)])  # each drawing's longest stroke
def test_wave_of_the_longest_stroke_of_drawings_not_tuned_on(name, stroke_idx):
    """Drawings the track fitter was not tuned on; the dolphin's wave leaves the frame (the target
    shows only part of the stroke)."""
    from conftest import EXAMPLES

    from sketchmotion import load_sketch

    sketch = load_sketch(EXAMPLES / f"{name}.svg", canvas_size=SIZE)
    target = known_motion(sketch, "wave", FRAMES, stroke_idx=stroke_idx)
    assert rms_error(track_recover(sketch, target), target) * 256 / SIZE < 1.5


def test_target_loss_is_zero_at_the_target_and_reaches_far():
    sketch = small_sketch()
    target = known_motion(sketch, "translate", FRAMES)
    guidance = TargetVideoGuidance(render(target, sketch))
    assert float(guidance(render(target, sketch), 0).loss) < 1e-6
    # a stroke 12 px away from its target (far outside the anti-aliasing band) still gets a pull toward it
    rest = sketch.points[None].repeat(FRAMES, 1, 1).requires_grad_(True)
    guidance(render(rest, sketch), 0).loss.backward()
    pull = -rest.grad[-1, :, 0].sum()  # last frame's target is 12 px to the right
    assert pull > 0


def test_spectral_pyramid_equals_blurring_each_level():
    """The one-FFT loss equals the sum of per-level Gaussian-blur distances (zero-padded, kornia)."""
    import math

    from kornia.filters import gaussian_blur2d

    from sketchmotion.guidance.target import TargetConfig, pyramid_loss

    generator = torch.Generator().manual_seed(0)
    ink = (torch.rand(3, 1, 96, 96, generator=generator) > 0.9).float()
    target = (torch.rand(3, 1, 96, 96, generator=generator) > 0.9).float()
    sigmas = (0.0, 2.0, 8.0, 16.0)  # px of a 128-px frame; blurred levels of >= 1 px are sampled faithfully
    scale, pad = 96 / 128, 64
    for level, sigma in enumerate(sigmas):
        x, y = F.pad(ink, (pad,) * 4), F.pad(target, (pad,) * 4)
        if sigma > 0:
            s = sigma * scale
            k = 2 * math.ceil(5 * s) + 1
            x, y = gaussian_blur2d(x, (k, k), (s, s)), gaussian_blur2d(y, (k, k), (s, s))
        want = (x - y).pow(2).sum() / (y.pow(2).sum() / target.numel())
        weights = tuple(1.0 if i == level else 0.0 for i in range(len(sigmas)))
        got = pyramid_loss(ink, target, TargetConfig(sigmas=sigmas, level_weights=weights))
        assert float(got) == pytest.approx(float(want), rel=1e-4), sigma
    total = pyramid_loss(ink.requires_grad_(True), target, TargetConfig(sigmas=sigmas))
    total.backward()
    assert torch.isfinite(ink.grad).all() and ink.grad.abs().sum() > 0


def test_animate_cli_with_target_npz(tmp_path):
    """The public interface: animate IN.svg --target TARGET.npz --steps N --size S --run-dir DIR."""
    sketch = small_sketch()
    svg = tmp_path / "small.svg"
    svg.write_text(sketch_to_svg(sketch, coordinates="canvas"))
    from sketchmotion import load_sketch

    loaded = load_sketch(svg, canvas_size=SIZE)
    target_points = known_motion(loaded, "translate", FRAMES)
    Animation(loaded, target_points, fps=8).save(tmp_path / "target.npz")
    result = CliRunner().invoke(
        app,
        ["animate", str(svg), "--target", str(tmp_path / "target.npz"), "--steps", "40", "--size", str(SIZE),
         "--frames", str(FRAMES), "--canvas", str(SIZE), "--motion", "field", "--run-dir", str(tmp_path / "run"),
         "-o", str(tmp_path / "out.gif")],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    anim = Animation.load(tmp_path / "run" / "animation.npz")
    assert rms_error(anim.points, target_points) < 0.5 * rms_error(loaded.points[None].expand_as(target_points), target_points)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["target"].endswith("target.npz") and config["optim"]["passes"] == "single"
    # a GIF of the same frame count works as a target too
    frames = load_target_frames(tmp_path / "out.gif", loaded, FRAMES, SIZE)
    assert frames.shape == (FRAMES, 3, SIZE, SIZE) and frames.min() < 0.5


def test_animate_cli_target_with_the_defaults(tmp_path):
    """The public interface with everything else left at its default: the LiveSketch network, the
    256-px canvas, and the frame count taken from the target."""
    from sketchmotion import load_sketch

    svg = tmp_path / "small.svg"
    svg.write_text(sketch_to_svg(small_sketch(), coordinates="canvas"))
    loaded = load_sketch(svg)
    target_points = known_motion(loaded, "translate", FRAMES)
    Animation(loaded, target_points, fps=8).save(tmp_path / "target.npz")
    result = CliRunner().invoke(
        app, ["animate", str(svg), "--target", str(tmp_path / "target.npz"), "--steps", "40", "--size", "96",
              "--run-dir", str(tmp_path / "run")],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    anim = Animation.load(tmp_path / "run" / "animation.npz")
    assert anim.num_frames == FRAMES
    start = rms_error(loaded.points[None].expand_as(target_points), target_points)
    assert rms_error(anim.points, target_points) < 0.25 * start
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["motion_kind"] == "livesketch" and config["optim"]["optimizer"] == "tensorwise-adam"
    shown = CliRunner().invoke(app, ["inspect", str(tmp_path / "run"), "--json"])
    assert shown.exit_code == 0, shown.output
    assert json.loads(shown.stdout)["target_rms_px"] == pytest.approx(rms_error(anim.points, target_points), rel=1e-5)


def test_target_errors(tmp_path):
    sketch = small_sketch()
    Animation(sketch, known_motion(sketch, "rotate", 4)).save(tmp_path / "four.npz")
    with pytest.raises(Exception, match="frames"):
        load_target_frames(tmp_path / "four.npz", sketch, FRAMES, SIZE, render=render)
    other = synthetic_sketch(num_strokes=3)
    Animation(other, known_motion(other, "rotate", FRAMES)).save(tmp_path / "other.npz")
    with pytest.raises(Exception, match="another drawing"):
        load_target_frames(tmp_path / "other.npz", sketch, FRAMES, SIZE, render=render)
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(Exception, match="unsupported"):
        load_target_frames(tmp_path / "x.txt", sketch, FRAMES, SIZE)
