"""DeferredGuidance: a run of no steps holds it instead of a loaded prior; it builds the real
guidance on its first call and then answers exactly as the real one."""

from __future__ import annotations

import torch

from sketchmotion.guidance.base import GuidanceResult, guide_at_scales
from sketchmotion.guidance.deferred import DeferredGuidance


class _Scaled:
    """A guidance whose loss is the frames' mean times the scale (no at_scales: called per scale)."""

    model = {"model": "built", "classes": {"unet": "X"}}

    def __call__(self, frames, step, *, guidance_scale=None, generator=None):
        return GuidanceResult(frames.mean() * (guidance_scale or 1.0), {"step": float(step)})


def test_deferred_guidance_builds_once_on_first_use_and_answers_as_the_real_one():
    builds = []

    def build():
        builds.append(1)
        return _Scaled()

    deferred = DeferredGuidance(build, {"model": "toy", "revision": None, "family": "modelscope"})
    assert not deferred.built and deferred.model == {"model": "toy", "revision": None, "family": "modelscope"} and not builds
    frames = torch.rand(3, 3, 8, 8)
    eager = guide_at_scales(_Scaled(), frames, 2, [1.0, 7.5])
    lazy = guide_at_scales(deferred, frames, 2, [1.0, 7.5])
    assert [r.loss.item() for r in lazy] == [r.loss.item() for r in eager] and lazy[1].terms == {"step": 2.0}
    assert deferred(frames, 3, guidance_scale=2.0).loss.item() == _Scaled()(frames, 3, guidance_scale=2.0).loss.item()
    assert builds == [1] and deferred.built and deferred.model["classes"] == {"unet": "X"}


def test_optimise_of_no_steps_returns_the_first_output_without_optimiser_or_checkpoint(tmp_path):
    from sketchmotion.evaluation.recovery import synthetic_sketch
    from sketchmotion.motion import build_motion_model
    from sketchmotion.optim import OptimConfig, optimise

    sketch = synthetic_sketch()
    model = build_motion_model("livesketch", sketch, 4)
    with torch.no_grad():
        expected = model().points.float()

    def never(*args, **kwargs):
        raise AssertionError("a run of no steps called its guidance")

    result = optimise(sketch, model, never, [], OptimConfig(steps=0, num_frames=4, render_size=32), run_dir=tmp_path)
    assert result.step == 0 and result.history == [] and not result.interrupted
    assert torch.equal(result.points, expected) and not (tmp_path / "checkpoint.pt").exists()
