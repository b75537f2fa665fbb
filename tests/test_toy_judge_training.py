"""Training the toy judges (sketchmotion.toy_judges): seeded, resumable exactly, checkpoints that refuse foreign files;
the measurement helpers (AUC, the random non-rigid distortion). Tiny configs: seconds, not the shipped runs."""

from __future__ import annotations

import os

import pytest
import torch
from safetensors.torch import load_file

from sketchmotion.errors import InputError
from sketchmotion.testing import main as cli_main
from sketchmotion.toy_judges.check import roc_auc, smooth_distortion
from sketchmotion.toy_judges.data import coverage_to_rgb, judge_clips, normalised_pixels
from sketchmotion.toy_judges.models import CLIP_MEAN, CLIP_STD
from sketchmotion.toy_judges.train import clip_config, state_dir, train_judge, xclip_config
from sketchmotion.toy_prior.vocabulary import MOTIONS

from conftest import EXAMPLES

TINY = dict(steps=4, train_clips=16, eval_clips=len(MOTIONS), batch=4, warmup=2, eval_every=2, width=16, layers=1,
            projection=16, text_width=16, text_frozen_steps=3, sources=[str(EXAMPLES)])


def _weights(folder):
    return load_file(str(folder / "model.safetensors"))


@pytest.mark.parametrize("make", [xclip_config, clip_config], ids=["xclip", "clip"])
def test_a_stopped_run_resumes_to_the_same_weights(tmp_path, make):
    config = make(**TINY, patch=16)
    whole = train_judge(tmp_path / "whole", config, log=lambda message: None)
    assert whole is not None and (whole / "config.json").is_file() and (whole / "preprocessor_config.json").is_file()
    assert train_judge(tmp_path / "parts", config, until_step=2, log=lambda message: None) is None
    assert (state_dir(tmp_path / "parts") / "checkpoint.pt").is_file()
    parts = train_judge(tmp_path / "parts", config, resume=True, log=lambda message: None)
    first, second = _weights(whole), _weights(parts)
    assert first.keys() == second.keys()
    assert all(torch.equal(first[name], second[name]) for name in first)
    # another configuration never resumes this run's checkpoint
    with pytest.raises(InputError, match="another configuration"):
        train_judge(tmp_path / "parts", make(**{**TINY, "lr": 0.5}, patch=16), resume=True, log=lambda message: None)


def test_a_checkpoint_is_never_unpickled(tmp_path):
    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {tmp_path / 'pwned'}",))

    config = xclip_config(**TINY, patch=16)
    checkpoint = state_dir(tmp_path / "judge") / "checkpoint.pt"
    checkpoint.parent.mkdir()
    torch.save({"config": "x", "evil": Payload()}, checkpoint)
    with pytest.raises(InputError, match="cannot read"):
        train_judge(tmp_path / "judge", config, resume=True, log=lambda message: None)
    assert not (tmp_path / "pwned").exists()
    with pytest.raises(InputError, match="nothing to resume"):
        train_judge(tmp_path / "other", config, resume=True, log=lambda message: None)


def test_training_command_stops_and_resumes(tmp_path, capsys):
    args = ["train-toy-xclip", str(tmp_path / "judge"), "--steps", "2", "--clips", "8", "--sources", str(EXAMPLES)]
    assert cli_main(args + ["--until-step", "1"]) == 0
    assert "--resume" in capsys.readouterr().out
    assert cli_main(args + ["--resume"]) == 0
    assert (tmp_path / "judge" / "model.safetensors").is_file()
    assert cli_main(["train-toy-clip", str(tmp_path / "nothing"), "--resume", "--sources", str(EXAMPLES)]) == 2


def test_judged_clips_show_their_drawing_and_motion():
    generator = torch.Generator().manual_seed(0)
    clips = judge_clips([], 2 * len(MOTIONS), size=32, generator=generator, frame_counts=(8, 24))
    assert clips.coverage.shape == (2 * len(MOTIONS), 8, 32, 32) and clips.coverage.dtype == torch.uint8
    assert sorted(clips.labels.tolist()) == sorted(list(range(len(MOTIONS))) * 2)  # balanced
    assert len(set(clips.drawings.tolist())) == len(clips)  # random drawings: every id distinct
    assert (clips.coverage.float().amax(dim=(2, 3)) > 0).all()  # ink in every frame
    rgb = coverage_to_rgb(clips.coverage[0])
    assert rgb.shape == (8, 32, 32, 3) and int(rgb.min()) < 255 and int(rgb.max()) == 255
    pixels = normalised_pixels(clips.coverage[0], CLIP_MEAN, CLIP_STD)
    white = (1.0 - torch.tensor(CLIP_MEAN)) / torch.tensor(CLIP_STD)
    assert pixels.shape == (8, 3, 32, 32) and torch.allclose(pixels.amax(dim=(0, 2, 3)), white)


def test_smooth_distortion_has_the_asked_size_and_no_net_shift():
    points = torch.rand(200, 2, generator=torch.Generator().manual_seed(1)) * 200 + 28
    assert torch.equal(smooth_distortion(points, 0.0, torch.Generator()), points)
    for amplitude in (2.0, 16.0):
        moved = smooth_distortion(points, amplitude, torch.Generator().manual_seed(5))
        shift = moved.double() - points.double()
        assert shift.pow(2).sum(-1).mean().sqrt() == pytest.approx(amplitude, rel=1e-4)
        assert shift.mean(0).abs().max() < 1e-3
    a, b = (smooth_distortion(points, 4.0, torch.Generator().manual_seed(5)) for _ in range(2))
    assert torch.equal(a, b)
    # the same field scaled: a larger amplitude is the same bend, more of it
    small, large = (smooth_distortion(points, amp, torch.Generator().manual_seed(5)) - points for amp in (2.0, 8.0))
    assert torch.allclose(large, 4 * small, atol=1e-3)


def test_roc_auc_on_hand_made_scores():
    assert roc_auc(torch.tensor([0.9, 0.8]), torch.tensor([0.1, 0.2, 0.3])) == 1.0
    assert roc_auc(torch.tensor([0.1]), torch.tensor([0.9])) == 0.0
    assert roc_auc(torch.tensor([0.5, 0.9]), torch.tensor([0.5, 0.1])) == pytest.approx(0.875)  # one tie counts half
    with pytest.raises(ValueError):
        roc_auc(torch.tensor([]), torch.tensor([0.1]))
