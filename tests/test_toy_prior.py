"""The shipped toy prior: it has learned its prompts, and SDS through it moves sketches the prompted way.

These are the oracle for every text-driven claim: a correct SDS step moves a held-out sketch in
the prompted direction; the same run with the unconditional and conditional halves of
classifier-free guidance swapped must not.
"""

from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.evaluation.global_motion import global_motion
from sketchmotion.pretrained import TOY_MODEL, TOY_MODEL_DIR, load_text_to_video, model_defaults
from sketchmotion.toy_prior.data import HELD_OUT_NAMES
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
SCENE = ROOT / "examples" / "kite_and_ball.svg"
"""The held-out scene (59 points): the toy runs below cost a third of the horse's (203 points)."""
pytestmark = [
    pytest.mark.skipif(not (TOY_MODEL_DIR / "model_index.json").is_file(), reason="toy prior weights not built"),
    pytest.mark.xdist_group("toy-prior"),  # one worker runs the module's toy runs once (make test: --dist loadgroup)
]


@pytest.fixture(scope="module")
def toy():
    return load_text_to_video(TOY_MODEL, device="cpu")


def test_toy_prior_is_small_safetensors_in_the_modelscope_layout():
    files = [p for p in TOY_MODEL_DIR.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) <= 20 * 2**20
    assert {p.parent.name for p in files if p.suffix == ".safetensors"} == {"unet", "vae", "text_encoder"}
    record = model_defaults(TOY_MODEL_DIR)
    assert record["num_frames"] == 8 and record["size"] == 64 and "horse.svg" in record["held_out"]["sketch"]
    assert "moving left" in record["vocabulary"]


@pytest.mark.parametrize("clips", [pytest.param(16, id="16-clips"), pytest.param(48, id="48-clips", marks=pytest.mark.slow)])
def test_toy_prior_classifies_held_out_clips(toy, clips):
    """The denoising-classification check on fresh clips of the held-out drawings (chance: 1/12).
    16 clips in the default run (48 UNet calls of 16 clips: ~20 s of a worker), 48 in make test-slow;
    bench/toy_prior.py measures 96."""
    from sketchmotion.toy_prior.check import classify_clips, encode_clips
    from sketchmotion.toy_prior.data import load_shapes, make_clips

    shapes = load_shapes([ROOT / "examples"], held_out=True)
    assert {s.name for s in shapes} == {"horse.svg", "wine_glass.svg", "kite_and_ball.svg"} and HELD_OUT_NAMES >= {s.name for s in shapes}
    coverage, labels = make_clips(shapes, clips, num_frames=8, size=64, generator=torch.Generator().manual_seed(7), random_fraction=0.0)
    assert len(set(labels.tolist())) >= min(clips, 12) * 3 // 4  # most of the vocabulary is asked
    latents = encode_clips(toy.vae, coverage)[0] * toy.vae.config.scaling_factor
    accuracy = classify_clips(toy.unet, toy.text_encoder, toy.tokenizer, toy.scheduler, latents, labels, seed=7)
    assert accuracy >= 0.85, accuracy


def _animate(tmp_path: Path, prompt: str, name: str, *options: str) -> tuple[Animation, str]:
    result = CliRunner().invoke(app, ["animate", str(SCENE), prompt, "--model", "toy", "--run-dir", str(tmp_path / name),
                                      "-o", str(tmp_path / f"{name}.gif"), *options])
    assert result.exit_code == 0, result.output
    assert (tmp_path / f"{name}.gif").is_file()
    return Animation.load(tmp_path / name / "animation.npz"), result.output, tmp_path / name


def _motion(animation: Animation) -> dict[str, float]:
    return global_motion(animation.points, animation.points[0]).last()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """"moving left" at the toy's own settings (80 steps); the other two at 40 steps, which moved the
    scene 42 px right and turned it 112-121 degrees (one and two threads) when this was written,
    against the tests' 10 px and 5 degrees."""
    folder = tmp_path_factory.mktemp("toy-runs")
    steps = {"moving left": (), "moving right": ("--steps", "40"), "spinning clockwise": ("--steps", "40")}
    return {prompt: _animate(folder, prompt, prompt.replace(" ", "-"), *options) for prompt, options in steps.items()}


def test_animate_with_the_toy_uses_its_own_defaults(runs):
    import json

    animation, output, run_dir = runs["moving left"]
    assert "own settings" in output and animation.num_frames == 8
    config = json.loads((run_dir / "config.json").read_text())
    record = model_defaults(TOY_MODEL_DIR)
    assert config["optim"]["num_frames"] == 8 and config["optim"]["render_size"] == 64
    for section in ("optim", "guidance", "motion"):
        for key, value in record.get(section, {}).items():
            assert config[section][key] == value, (section, key)


def test_moving_left_and_right_move_the_held_out_scene_apart(runs):
    left, right = _motion(runs["moving left"][0]), _motion(runs["moving right"][0])
    assert left["dx"] < -10 and right["dx"] > 10, (left, right)
    assert abs(left["dx"]) > abs(left["dy"]) and abs(right["dx"]) > abs(right["dy"])


def test_spinning_clockwise_turns_clockwise_on_screen(runs):
    assert _motion(runs["spinning clockwise"][0])["angle"] > 5


@pytest.mark.slow  # one more 80-step toy run (~60 s of a worker): kept out of the default run's 10 minutes
def test_swapped_guidance_halves_move_the_wrong_way(tmp_path, monkeypatch, runs):
    """The oracle can fail: swap ε_u and ε_c (a test hook on the guidance function) and "moving right" must not go right."""
    import sketchmotion.guidance.prior as prior

    original = prior.classifier_free_guidance  # the prior's SDS direction calls it
    monkeypatch.setattr(prior, "classifier_free_guidance", lambda uncond, cond, scale: original(cond, uncond, scale))
    swapped = _motion(_animate(tmp_path, "moving right", "swapped")[0])
    assert swapped["dx"] < 0.25 * _motion(runs["moving right"][0])["dx"], swapped


@pytest.mark.parametrize("prompt, method", [("swaying", "sds"), ("bouncing", "video")])
def test_local_prompts_are_in_the_vocabulary_and_run_with_either_method(tmp_path, prompt, method):
    """The public API of issue 27 (``animate SKETCH "swaying" --model toy``, also ``--method video``), a
    few steps: the prompt is known (no warning) and the run writes its GIF and a judged motion."""
    from sketchmotion.evaluation import judge_motion

    out = tmp_path / "out.gif"
    result = CliRunner().invoke(app, ["animate", str(SCENE), prompt, "--model", "toy", "--method", method, "--steps", "3",
                                      "--run-dir", str(tmp_path / "run"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "outside its vocabulary" not in result.output and out.is_file()
    verdict = judge_motion(Animation.load(tmp_path / "run" / "animation.npz").points)
    assert prompt in verdict["scores"] and verdict["best"] in verdict["scores"]


def test_words_outside_the_vocabulary_warn_once_and_still_run(tmp_path):
    result = CliRunner().invoke(app, ["animate", str(SCENE), "a horse moving right", "--model", "toy", "--steps", "2",
                                      "--run-dir", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    assert result.output.count("outside its vocabulary") == 1 and "'horse'" in result.output


def test_missing_real_model_mentions_the_toy(tmp_path):
    result = CliRunner().invoke(app, ["animate", str(HORSE), "a galloping horse", "--model", str(tmp_path / "nowhere/"), "--offline"])
    assert result.exit_code == 2
    offline = CliRunner().invoke(app, ["animate", str(HORSE), "a galloping horse", "--offline", "--model", "someone/not-cached-model"])
    assert offline.exit_code == 2 and "--model toy" in offline.output
