"""Generate, then fit (``--method video``): a clip sampled once from the prior by SDEdit from the
still sketch, written into the run folder, and the strokes fitted to it; through the shipped toy
prior the prompt's direction comes out, a resumed run never samples again."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.errors import ConfigError
from sketchmotion.evaluation.global_motion import global_motion
from sketchmotion.guidance.generate import GenerationConfig, VideoGenerator
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
SCENE = ROOT / "examples" / "kite_and_ball.svg"
runner = CliRunner()


def test_video_method_moves_a_held_out_scene_the_prompted_way_and_resumes_without_sampling(tmp_path, monkeypatch):
    """On the held-out kite and ball (59 points; its fit costs a third of the horse's 203): seeds
    0, 1, 2 moved it 32, 52 and 38 px left when this test was written."""
    run_dir = tmp_path / "run"
    gif = tmp_path / "out.gif"
    done = runner.invoke(app, ["animate", str(SCENE), "moving left", "--model", "toy", "--method", "video", "--seed", "0",
                               "--steps", "60", "--device", "cpu", "--run-dir", str(run_dir), "-o", str(gif)])
    assert done.exit_code == 0, done.output
    assert "guided denoiser calls" in done.output
    for name in ("generated.npz", "generated.mp4", "generated.png", "animation.npz", "filmstrip.png"):
        assert (run_dir / name).stat().st_size > 0, name
    assert gif.stat().st_size > 0
    with np.load(run_dir / "generated.npz") as data:
        frames = data["frames"]
    assert frames.shape == (8, 64, 64, 3) and frames.dtype == np.uint8
    config = json.loads((run_dir / "config.json").read_text())
    assert config["method"] == "video" and config["optim"]["passes"] == "single"  # a target fit, as --target
    animation = Animation.load(run_dir / "animation.npz")
    assert global_motion(animation.points, animation.points[0]).last()["dx"] < -5

    # a resumed run reads the clip from the run folder: it never samples again
    monkeypatch.setattr(VideoGenerator, "sample", lambda *args, **kwargs: pytest.fail("sampled again on resume"))
    resumed = runner.invoke(app, ["animate", "--resume", str(run_dir), "--steps", "62"])
    assert resumed.exit_code == 0, resumed.output
    assert "read from" in resumed.output


def test_sampling_is_seeded_and_conditioned_on_the_still_sketch():
    from sketchmotion.pipeline import still_clip
    from sketchmotion.pretrained import load_text_to_video
    from sketchmotion.svg.reader import load_sketch

    components = load_text_to_video("toy", "cpu")
    generator = VideoGenerator(components, "moving right", config=GenerationConfig(strength=0.5, steps=10))
    assert generator.unet_calls == 5 and generator.frame_size == 64
    still = still_clip(load_sketch(HORSE), 8, 64)
    first = generator.sample(still, torch.Generator().manual_seed(3))
    again = generator.sample(still, torch.Generator().manual_seed(3))
    other = generator.sample(still, torch.Generator().manual_seed(4))
    assert first.shape == (8, 3, 64, 64) and 0 <= float(first.min()) and float(first.max()) <= 1
    assert torch.equal(first, again) and not torch.equal(first, other)
    # at a low strength the clip stays close to the still sketch; from pure noise it does not
    weak = VideoGenerator(components, "moving right", config=GenerationConfig(strength=0.1, steps=10, sampler="dpm"))
    near = (weak.sample(still, torch.Generator().manual_seed(3)) - still).abs().mean()
    far = (VideoGenerator(components, "moving right", config=GenerationConfig(strength=1.0, steps=10))
           .sample(still, torch.Generator().manual_seed(3)) - still).abs().mean()
    assert near < far


def test_the_first_frame_is_anchored_at_the_sketch():
    """With anchor_first (the default) the clip's first frame is the still sketch's VAE round trip,
    however strongly the others were noised; without it the first frame is sampled too."""
    from sketchmotion.pipeline import still_clip
    from sketchmotion.pretrained import load_text_to_video
    from sketchmotion.svg.reader import load_sketch

    components = load_text_to_video("toy", "cpu")
    still = still_clip(load_sketch(HORSE), 8, 64)
    with torch.no_grad():
        latents = components.vae.encode(still[:1] * 2 - 1).latent_dist.mean
        round_trip = ((components.vae.decode(latents).sample + 1) / 2).clamp(0, 1)[0]
    for sampler in ("ddim", "dpm"):
        anchored = VideoGenerator(components, "spinning clockwise", config=GenerationConfig(strength=1.0, steps=6, sampler=sampler))
        clip = anchored.sample(still, torch.Generator().manual_seed(0))
        assert (clip[0] - round_trip).abs().max() < 1e-3, sampler
        assert (clip[1:] - round_trip).abs().mean() > 0.02  # the other frames were sampled
    free = VideoGenerator(components, "spinning clockwise", config=GenerationConfig(strength=1.0, steps=6, anchor_first=False))
    assert (free.sample(still, torch.Generator().manual_seed(0))[0] - round_trip).abs().mean() > 0.02


def test_no_anchor_first_reaches_the_run_config(tmp_path):
    run_dir = tmp_path / "run"
    done = runner.invoke(app, ["animate", str(HORSE), "moving left", "--model", "toy", "--method", "video", "--no-anchor-first",
                               "--sample-steps", "4", "--steps", "1", "--device", "cpu", "--run-dir", str(run_dir),
                               "-o", str(tmp_path / "out.gif")])
    assert done.exit_code == 0, done.output
    config = json.loads((run_dir / "config.json").read_text())
    assert config["generation"]["anchor_first"] is False and config["generation"]["steps"] == 4


def test_bad_generation_settings(tmp_path):
    with pytest.raises(ConfigError, match="strength"):
        GenerationConfig(strength=0.0)
    with pytest.raises(ConfigError, match="sampler"):
        GenerationConfig(sampler="euler")
    for options, message in ((["--method", "clip"], "--method"), (["--sampler", "euler"], "--sampler")):
        done = runner.invoke(app, ["animate", str(HORSE), "moving left", "--model", "toy", *options,
                                   "--run-dir", str(tmp_path / "bad")])
        assert done.exit_code == 2 and message in done.output and "Traceback" not in done.output
    done = runner.invoke(app, ["animate", str(HORSE), "--model", "toy", "--method", "video", "--object", "x=y"])
    assert done.exit_code == 2


def test_estimate_counts_the_video_method_at_a_tenth_of_sds_or_less(tmp_path):
    from sketchmotion.estimate import estimate_run
    from sketchmotion.optim import RunConfig

    base = {"sketch": str(HORSE), "prompt": "a galloping horse"}
    sds = estimate_run(RunConfig().with_overrides(base), vae_chunk="all")
    video = estimate_run(RunConfig().with_overrides({**base, "method": "video"}), vae_chunk="all")
    assert video.method == "video" and video.generation["unet_calls"] == 20
    assert video.generation["unet"] == 20 * sds.unet_call
    assert video.flops_per_step["unet"] == 0 and video.flops_per_step["total"] > 0
    assert video.flops_per_animation <= 0.1 * sds.flops_per_animation
    out = tmp_path / "video.json"
    done = runner.invoke(app, ["estimate", str(HORSE), "--method", "video", "--json", str(out)])
    assert done.exit_code == 0, done.output
    assert json.loads(out.read_text())["generation"]["unet_calls"] == 20
