"""``--min-width``: the guidance sees every stroke at least a pixel of its frames wide (a hairline),
the outputs keep the drawing's own widths, and a run saved before the setting resumes as it was drawn."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion.guidance.base import GuidanceResult
from sketchmotion.motion import build_motion_model
from sketchmotion.optim import OptimConfig, RunConfig, optimise
from sketchmotion.pipeline import still_clip
from sketchmotion.render import rasterize, visible_widths
from sketchmotion.svg.sketch import Sketch
from sketchmotion_cli.app import app

THIN = 0.5
"""Canvas px of the test strokes: a quarter of a pixel of 32-px frames on a 64-px canvas."""


def _thin_sketch() -> Sketch:
    return Sketch.from_strokes([[[10, 30], [20, 30], [30, 30], [40, 30]], [[10, 40], [20, 45], [30, 45], [40, 40]]],
                               canvas_size=64, widths=[THIN, 6.0])


def test_visible_widths_raise_only_what_is_thinner_than_a_pixel():
    widths = torch.tensor([0.25, 1.0, 3.5, 4.0, 12.0], requires_grad=True)
    out = visible_widths(widths, size=64, canvas_size=256, min_width=1.0)  # a pixel of 64 is 4 canvas px
    assert out.tolist() == [4.0, 4.0, 4.0, 4.0, 12.0]
    out.sum().backward()
    assert widths.grad.tolist() == [0.0, 0.0, 0.0, 1.0, 1.0]  # the raised ones are constants
    assert visible_widths(widths, 64, 256, 0.0) is widths
    assert visible_widths(widths, 256, 256, 2.0).tolist() == [2.0, 2.0, 3.5, 4.0, 12.0]


class _Recorder:
    """Keeps the frames the loop gives the guidance; a loss that moves nothing much."""

    def __init__(self) -> None:
        self.frames: list[torch.Tensor] = []

    def __call__(self, frames, step, *, guidance_scale=None, generator=None):
        self.frames.append(frames.detach().clone())
        return GuidanceResult(frames.mean() * 0.0, {"sds": 0.0})


@pytest.mark.parametrize("min_width, drawn", [(1.0, 2.0), (0.0, THIN)])
def test_the_loop_gives_the_guidance_strokes_of_at_least_min_width(min_width, drawn):
    sketch = _thin_sketch()
    recorder = _Recorder()
    config = OptimConfig(steps=1, num_frames=2, render_size=32, passes="single", min_width=min_width)
    model = build_motion_model("livesketch", sketch, 2)
    with torch.no_grad():
        rest = model().points
    optimise(sketch, model, recorder, [], config)
    expected = rasterize(rest, sketch.segments, torch.tensor([drawn, 6.0])[sketch.segment_stroke], 32, canvas_size=64)
    assert torch.allclose(1.0 - recorder.frames[0][:, 0], expected, atol=1e-5)


def test_the_still_clip_of_the_video_method_draws_a_hairline():
    sketch = _thin_sketch()
    faint, hairline = (1.0 - still_clip(sketch, 2, 32, min_width=value)[:, 0] for value in (0.0, 1.0))
    thin_row = slice(14, 16)  # the straight stroke at y = 30 canvas px: row 15 of 32
    assert hairline[:, thin_row].sum() > 2.5 * faint[:, thin_row].sum() > 0
    assert torch.allclose(hairline[:, 18:], faint[:, 18:])  # the 6-px stroke is drawn as it is


def test_a_config_saved_before_the_setting_resumes_at_its_own_widths():
    assert RunConfig().optim.min_width == 1.0
    saved = RunConfig().to_dict()
    del saved["optim"]["min_width"]
    assert RunConfig.from_dict(saved).optim.min_width == 0.0
    saved["optim"]["min_width"] = 2.5
    assert RunConfig.from_dict(saved).optim.min_width == 2.5
    saved["optim"]["min_width"] = 65
    with pytest.raises(Exception, match="min_width"):
        RunConfig.from_dict(saved)


def test_the_cli_records_min_width_and_refuses_one_out_of_range(tmp_path):
    svg = Path(__file__).resolve().parents[1] / "examples" / "horse.svg"
    run = tmp_path / "run"
    result = CliRunner().invoke(app, ["animate", str(svg), "moving right", "--model", "toy", "--steps", "0", "--min-width", "0",
                                      "--run-dir", str(run)])
    assert result.exit_code == 0, result.output
    assert json.loads((run / "config.json").read_text())["optim"]["min_width"] == 0.0
    bad = CliRunner().invoke(app, ["animate", str(svg), "moving right", "--model", "toy", "--min-width", "100",
                                   "--run-dir", str(tmp_path / "bad")])
    assert bad.exit_code == 2 and "--min-width" in bad.output
    assert not (tmp_path / "bad").exists()


def test_every_run_kind_keeps_the_one_setting():
    """SDS, --method video (its sampled still sketch and its fit) and --target draw the same hairline."""
    for overrides in ({"prompt": "moving left"}, {"method": "video", "prompt": "moving left"}, {"target": "clip.gif"}):
        assert RunConfig().with_overrides(overrides).optim.min_width == 1.0, overrides


FILLED_HOUSE = ('<svg xmlns="http://www.w3.org/2000/svg" width="16" height="16" viewBox="0 0 16 16">'
                '<path d="M2 14 V7 L8 2 L14 7 V14 H10 V10 H6 V14 Z" fill="black"/></svg>')
"""A filled icon on a 16-unit grid: the reader draws its 1-canvas-px outline, a quarter of a pixel of the toy's frames."""


@pytest.mark.skipif(not (Path(__file__).resolve().parents[1] / "sketchmotion" / "pretrained" / "toy_model" / "model_index.json").is_file(),
                    reason="toy prior weights not built")
def test_the_toy_prior_moves_a_filled_icon_only_when_it_can_see_it(tmp_path):
    """The oracle of the setting: 40 toy SDS steps of "moving left" on a filled house. Drawn at its own
    quarter-pixel outline the run barely shifts it (and turns it instead); drawn as a hairline it goes left."""
    from sketchmotion import Animation
    from sketchmotion.evaluation.global_motion import global_motion

    svg = tmp_path / "house.svg"
    svg.write_text(FILLED_HOUSE)
    shift = {}
    for min_width in ("0", "1"):
        run = tmp_path / f"run{min_width}"
        result = CliRunner().invoke(app, ["animate", str(svg), "moving left", "--model", "toy", "--steps", "40",
                                          "--min-width", min_width, "--run-dir", str(run)])
        assert result.exit_code == 0, result.output
        points = Animation.load(run / "animation.npz").points
        shift[min_width] = global_motion(points, points[0]).last()["dx"]
    assert shift["1"] < -20 and shift["0"] > -10, shift  # canvas px of a 256-px canvas
