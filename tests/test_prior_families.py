"""Prior families (issue 17): ModelScope, AnimateDiff and Wan 2.1 behind one VideoPrior.

Each family's tiny random model is written in its real folder layout by
``python -m sketchmotion.testing tiny-model DIR --family F`` and loaded back through the loader a
user's model takes; each guides a short run end to end from the CLI and resumes bit for bit. The
flow-matching direction is checked against a hand computation on a hand-made 2-parameter model.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.errors import Interrupted
from sketchmotion.guidance import GuidanceConfig, SDSGuidance
from sketchmotion.guidance.prior import FlowVideoPrior, classifier_free_guidance, flow_alpha_bar, letterbox
from sketchmotion.pretrained import load_text_to_video
from sketchmotion.pretrained.families import FAMILIES, detect_family, valid_frame_counts
from sketchmotion import testing as tiny_models
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
runner = CliRunner()


@pytest.fixture(scope="module")
def family_dirs(tmp_path_factory):
    """One tiny model per family, written by the documented command (in-process)."""
    root = tmp_path_factory.mktemp("families")
    folders = {}
    for family in FAMILIES:
        folder = root / family
        assert tiny_models.main(["tiny-model", str(folder), "--family", family]) == 0
        folders[family] = folder
    return folders


def test_each_family_is_written_in_its_layout_and_detected(family_dirs):
    denoisers = {"modelscope": "unet", "animatediff": "unet", "wan": "transformer"}
    for family, folder in family_dirs.items():
        assert detect_family(folder) == family
        assert (folder / denoisers[family] / "config.json").is_file()
        components = load_text_to_video(folder, "cpu")
        assert components.family == family
        described = components.describe()
        assert described["family"] == family
    assert (family_dirs["animatediff"] / "motion_adapter" / "config.json").is_file()
    wan = json.loads((family_dirs["wan"] / "vae" / "config.json").read_text())
    assert wan["_class_name"] == "AutoencoderKLWan" and len(wan["latents_mean"]) == 16


def _args(folder, run_dir, steps=3):
    # the field network (0.2 M parameters) keeps these runs cheap; the prior is what differs per family
    return ["animate", str(HORSE), "a galloping horse", "--model", str(folder), "--frames", "5", "--size", "64",
            "--steps", str(steps), "--motion", "field", "--device", "cpu", "--seed", "2", "--run-dir", str(run_dir)]


@pytest.mark.parametrize("family", ["animatediff", "wan"])  # modelscope: tests/test_animate.py does the same
def test_each_family_guides_a_run_from_the_cli_and_resumes_bit_for_bit(family_dirs, family, tmp_path):
    from sketchmotion.optim import RunConfig
    from sketchmotion.pipeline import animate

    folder = family_dirs[family]
    straight = runner.invoke(app, _args(folder, tmp_path / "straight"))
    assert straight.exit_code == 0, straight.output
    config = json.loads((tmp_path / "straight" / "config.json").read_text())
    assert config["prior_family"] == family
    history = json.loads((tmp_path / "straight" / "history.json").read_text())
    assert len(history) == 3 and all(row["sds"] > 0 for row in history)
    animation = Animation.load(tmp_path / "straight" / "animation.npz")
    assert animation.metadata["prior"]["family"] == family and animation.metadata["prior"]["model"] == str(folder)
    assert animation.metadata["prior"]["classes"]["unet"] == {"animatediff": "UNetMotionModel", "wan": "WanTransformer3DModel"}[family]
    moved = animation.points
    assert moved.shape[0] == 5 and (moved[1:] - moved[:1]).abs().max() > 0

    def interrupt_at_two(info):
        if info.step == 2:
            os.kill(os.getpid(), signal.SIGINT)  # what Ctrl-C sends: the loop finishes the step and saves

    cut = RunConfig.load(tmp_path / "straight" / "config.json")
    with pytest.raises(Interrupted):
        animate(cut, run_dir=tmp_path / "cut", progress=interrupt_at_two)
    resumed = runner.invoke(app, ["animate", "--resume", str(tmp_path / "cut")])
    assert resumed.exit_code == 0, resumed.output
    assert torch.equal(Animation.load(tmp_path / "cut" / "animation.npz").points, moved)


def test_frame_counts_a_family_cannot_take_fail_in_one_line_naming_the_nearest(family_dirs, tmp_path):
    args = _args(family_dirs["wan"], tmp_path / "run")
    args[args.index("--frames") + 1] = "8"
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert "4k + 1" in result.output and "--frames 5 or 9" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "run").exists()
    assert valid_frame_counts("wan", 9) == [9] and valid_frame_counts("wan", 12) == [9, 13]
    assert valid_frame_counts("animatediff", 40, max_frames=32) == [32] and valid_frame_counts("modelscope", 7) == [7]


def test_the_family_option_overrides_detection(family_dirs, tmp_path):
    args = _args(family_dirs["wan"], tmp_path / "run") + ["--prior-family", "modelscope"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "WanTransformer3DModel" in result.output or "unet/ is missing" in result.output


class _TwoParameterVelocity(torch.nn.Module):
    """``v = a z_τ + b mean(text)``: a hand-made flow model with two parameters."""

    def __init__(self):
        super().__init__()
        self.a = torch.nn.Parameter(torch.tensor(0.7))
        self.b = torch.nn.Parameter(torch.tensor(-1.3))
        self.config = SimpleNamespace(patch_size=(1, 2, 2))
        self.seen = []

    def forward(self, hidden_states, timestep, encoder_hidden_states, return_dict=False):
        self.seen.append(timestep)
        text = encoder_hidden_states.mean(dim=(1, 2)).view(-1, 1, 1, 1, 1)
        return (self.a * hidden_states + self.b * text,)


def test_flow_matching_direction_equals_the_hand_computed_one():
    unet = _TwoParameterVelocity()
    vae = SimpleNamespace(config=SimpleNamespace(z_dim=2, latents_mean=[0.0, 0.0], latents_std=[1.0, 1.0],
                                                  scale_factor_temporal=4, scale_factor_spatial=8, block_out_channels=(1,) * 4))
    components = SimpleNamespace(unet=unet, vae=vae, scheduler=SimpleNamespace(config=SimpleNamespace(num_train_timesteps=1000)),
                                 family="wan", model_id="hand-made", defaults={})
    prior = FlowVideoPrior(components)
    generator = torch.Generator().manual_seed(0)
    z = torch.randn(1, 2, 3, 2, 2, generator=generator)
    eps = torch.randn(1, 2, 3, 2, 2, generator=generator)
    text = torch.tensor([[[0.5]], [[2.0]]])  # [negative, prompt]: means 0.5 and 2.0
    t = torch.tensor([300])
    noisy = prior.add_noise(z, eps, t)
    branches = prior.predict_branches(noisy, t, text)
    (gradient, residual), = prior.directions(z, eps, t, branches, [7.5], "1-alpha_bar")

    tau = 0.3
    z_tau = (1 - tau) * z + tau * eps
    v_u, v_c = 0.7 * z_tau - 1.3 * 0.5, 0.7 * z_tau - 1.3 * 2.0
    v_hat = v_u + 7.5 * (v_c - v_u)
    sigma2 = tau ** 2 / ((1 - tau) ** 2 + tau ** 2)
    expected = (1 - tau) * sigma2 * (v_hat - (eps - z))
    assert torch.allclose(noisy, z_tau, atol=1e-6)
    assert torch.allclose(gradient, expected, atol=1e-5) and torch.allclose(residual, v_hat - (eps - z), atol=1e-5)
    assert float(unet.seen[0][0]) == 300.0  # the transformer sees t = 1000 τ
    # the weighting makes it LiveSketch's ε direction of the equivalent model: ε̂ - ε = (1 - τ)(v̂ - v)
    eps_hat = z_tau + (1 - tau) * v_hat
    assert torch.allclose(gradient, (1 - flow_alpha_bar(torch.tensor(tau))) * (eps_hat - eps), atol=1e-5)


def test_guidance_on_v_equals_the_guided_prediction_of_the_tiny_wan(family_dirs):
    guidance = SDSGuidance.from_pretrained(family_dirs["wan"], "a galloping horse", device="cpu")
    generator = torch.Generator().manual_seed(5)
    z = torch.randn(1, 16, 3, 4, 4, generator=generator)
    eps = torch.randn(1, 16, 3, 4, 4, generator=generator)
    t = torch.tensor([600])
    _, residual = guidance.latent_gradient(z, t, eps, 5.0)
    v_hat = residual + (eps - z)
    noisy = 0.4 * z + 0.6 * eps
    uncond, cond = guidance.text_embeddings.chunk(2)
    with torch.no_grad():
        v_u = guidance.unet(hidden_states=noisy, timestep=t.float(), encoder_hidden_states=uncond, return_dict=False)[0]
        v_c = guidance.unet(hidden_states=noisy, timestep=t.float(), encoder_hidden_states=cond, return_dict=False)[0]
    assert torch.allclose(v_hat, classifier_free_guidance(v_u, v_c, 5.0), atol=1e-4)


def test_non_square_models_see_the_sketch_letter_boxed(family_dirs):
    components = load_text_to_video(family_dirs["modelscope"], "cpu")
    components.model_id = "cerspense/zeroscope_v2_576w"  # a known hub model: 576 x 320 native frames
    guidance = SDSGuidance(components, "a galloping horse", config=GuidanceConfig(augment=False))
    assert guidance.frame_shape == (320, 576)
    frames = torch.zeros(2, 3, 64, 64)  # all ink
    draws = guidance.sample_draws(frames, torch.Generator().manual_seed(0))
    prepared = guidance.prepare_frames(frames, draws)
    assert prepared.shape == (2, 3, 320, 576)
    assert torch.allclose(prepared[..., :100], torch.ones(()))  # white bars left and right, nothing cropped
    assert prepared[..., 150:420].max() < 0.01
    assert draws.noise.shape == (1, 4, 2, 40, 72)
    boxed = letterbox(torch.zeros(1, 3, 10, 10), 10, 20)
    assert boxed.shape[-2:] == (10, 20) and boxed[..., :5].min() == 1.0


@pytest.mark.parametrize("family", ["animatediff", "wan"])
def test_each_family_samples_a_seeded_clip_for_the_video_method(family_dirs, family):
    from sketchmotion.guidance.generate import GenerationConfig, VideoGenerator

    components = load_text_to_video(family_dirs[family], "cpu")
    sampler = VideoGenerator(components, "a galloping horse", config=GenerationConfig(strength=0.5, steps=4))
    still = torch.ones(5, 3, 64, 64)
    still[:, :, 20:40, 20:40] = 0.0
    first = sampler.sample(still, torch.Generator().manual_seed(1))
    again = sampler.sample(still, torch.Generator().manual_seed(1))
    side = 32 if family == "wan" else 64  # the tiny models' native frames
    assert first.shape == (5, 3, side, side) and torch.isfinite(first).all()
    assert torch.equal(first, again)


def test_estimate_counts_each_family(family_dirs):
    from sketchmotion.estimate import estimate_run
    from sketchmotion.optim import RunConfig

    def estimate(model, frames):
        config = RunConfig().with_overrides({"sketch": str(HORSE), "prompt": "x", "model": str(model), "optim.num_frames": frames,
                                             "optim.render_size": 64, "motion_kind": "field"})
        return estimate_run(config, dtype="float32")

    counts = {}
    for family, folder in family_dirs.items():
        result = estimate(folder, 5)
        assert result.family == family and result.flops_per_step["total"] > 0 and result.unet_call > 0
        counts[family] = result.parameters["unet"]
    loaded = load_text_to_video(family_dirs["wan"], "cpu")
    assert counts["wan"] == sum(p.numel() for p in loaded.unet.parameters())
    wan = estimate_run(RunConfig().with_overrides({"sketch": str(HORSE), "prompt": "x", "model": "Wan-AI/Wan2.1-T2V-1.3B-Diffusers",
                                                   "optim.num_frames": 5, "motion_kind": "field"}), dtype="float16")
    assert wan.frame_shape == [480, 832] and wan.memory["chunked"] is None  # a causal VAE has no chunked mode
    assert 1.3e9 < wan.parameters["unet"] < 1.5e9 and 5.5e9 < wan.parameters["text_encoder"] < 5.9e9
