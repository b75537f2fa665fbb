"""The toy prior's vocabulary, tokenizer, clip recipe and the global-motion measure (no weights)."""

import json
import math
from pathlib import Path

import pytest
import torch

from sketchmotion.evaluation.global_motion import global_motion
from sketchmotion.geometry.deformations import WHOLE_KINDS
from sketchmotion.toy_prior.data import motion_affines, random_sketch, render_clip, clip_points
from sketchmotion.toy_prior.vocabulary import MOTIONS, PROMPTS, WORDS, build_tokenizer, motion_of, unknown_words


def test_every_vocabulary_word_is_one_token_and_prompts_differ():
    tokenizer = build_tokenizer()
    ids = [tuple(tokenizer(prompt).input_ids) for prompt in PROMPTS]
    assert len(set(ids)) == len(PROMPTS)
    for word in WORDS:
        assert len(tokenizer(word, add_special_tokens=False).input_ids) == 1
    # counterclockwise is not cut by clockwise's merges, nor swaying by waving's
    assert tokenizer("spinning counterclockwise").input_ids != tokenizer("spinning clockwise").input_ids
    assert len(tokenizer("spinning counterclockwise").input_ids) == 4
    assert len(tokenizer("swaying").input_ids) == 3


def test_the_first_editions_tokens_keep_their_ids():
    """The shipped first-edition tokenizer's words map to the same ids in the grown one, so a fine-tune
    from it keeps every trained embedding row (the new words' rows are appended)."""
    from transformers import CLIPTokenizer

    from sketchmotion.testing import toy_model_path
    from sketchmotion.toy_prior.vocabulary import FIRST_EDITION_PROMPTS, word_level_vocab

    shipped = json.loads((toy_model_path() / "tokenizer" / "vocab.json").read_text())
    grown = word_level_vocab()[0]
    first = CLIPTokenizer.from_pretrained(toy_model_path() / "tokenizer")
    if len(shipped) < len(grown):  # the shipped prior is still the first edition
        assert all(grown[token] == index for token, index in shipped.items())
        assert [first(p).input_ids for p in FIRST_EDITION_PROMPTS] == [build_tokenizer()(p).input_ids for p in FIRST_EDITION_PROMPTS]
    else:
        assert shipped == grown


def test_unknown_words_and_motion_lookup():
    assert unknown_words("Moving LEFT") == []
    assert unknown_words("a horse moving left, a horse") == ["a", "horse"]
    assert motion_of("  Spinning   clockwise ").sign == 1
    assert motion_of("a galloping horse") is None


@pytest.mark.parametrize("motion", [m for m in MOTIONS if m.kind in WHOLE_KINDS], ids=lambda m: m.prompt)
def test_motion_affines_move_points_the_named_way(motion):
    generator = torch.Generator().manual_seed(0)
    shape = random_sketch(generator)
    points, _ = clip_points(shape, motion, 8, generator)
    measured = global_motion(points, points[0]).last()
    if motion.kind == "translate":
        dx, dy = motion.direction
        assert measured["dx"] * dx + measured["dy"] * dy > 0.2 * 256 * 0.99
        assert abs(measured["dx"] * dy - measured["dy"] * dx) < 1e-3
    elif motion.kind == "rotate":
        assert motion.sign * measured["angle"] >= 60 - 1e-3
    else:
        assert (measured["scale"] > 1.49) if motion.sign > 0 else (measured["scale"] < 0.68)


def test_global_motion_reads_a_known_similarity():
    rest = torch.tensor([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 8.0]]) + 100
    angle = math.radians(30)
    rotation = torch.tensor([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    centre = rest.mean(0)
    frame = (rest - centre) @ rotation.T * 1.5 + centre + torch.tensor([7.0, -3.0])
    measured = global_motion(torch.stack([rest, frame]), rest)
    assert measured.angle[0].abs() < 1e-9 and measured.scale[0] == pytest.approx(1.0)
    # positive = clockwise on screen (y down): +x turns toward +y
    assert measured.last() == pytest.approx({"dx": 7.0, "dy": -3.0, "angle": 30.0, "scale": 1.5})


def test_clips_render_ink_inside_the_frame():
    generator = torch.Generator().manual_seed(1)
    shape = random_sketch(generator)
    points, widths = clip_points(shape, MOTIONS[0], 8, generator)
    ink = render_clip(points, shape.segments, widths, 64)
    assert ink.shape == (8, 64, 64) and 0 < float(ink.mean()) < 0.5


def test_model_defaults_fill_only_what_nobody_set(tmp_path):
    import json

    from sketchmotion.optim import RunConfig
    from sketchmotion.optim.model_defaults import apply_model_defaults, vocabulary_warning

    folder = tmp_path / "model"
    folder.mkdir()
    (folder / "sketchmotion.json").write_text(json.dumps({
        "num_frames": 8, "size": 64, "optim": {"steps": 80, "lr_global": 0.01}, "guidance": {"augment": False},
        "loss_weight_scale": 0.5, "vocabulary": ["moving left"],
    }))
    base = RunConfig(model=str(folder))
    config, applied = apply_model_defaults(base, given=["optim.steps", "losses.lambda_arap"])
    assert config.optim.num_frames == 8 and config.optim.render_size == 64 and config.optim.lr_global == 0.01
    assert config.optim.steps == base.optim.steps and "optim.steps" not in applied  # the user's value wins
    assert config.guidance.augment is False
    assert config.losses.lambda_length == pytest.approx(0.05) and config.losses.lambda_arap == base.losses.lambda_arap
    fast = base.with_overrides(preset="fast")
    assert apply_model_defaults(fast, preset_chosen=True)[0].optim.steps == 200  # a chosen preset's values win
    assert vocabulary_warning(str(folder), "a cat moving left").count("'cat'") == 1
    assert vocabulary_warning(str(folder), "moving LEFT") is None
    assert apply_model_defaults(RunConfig(), given=[])[1] == {}  # a hub id records nothing
    # a run that fits a clip is weighed by the image loss: the preset's λ stay (the record's scale is for SDS)
    for fitted in (base.with_overrides(method="video"), base.with_overrides(target="motion.npz")):
        config, applied = apply_model_defaults(fitted)
        assert config.losses.lambda_length == base.losses.lambda_length and "losses.lambda_length" not in applied
        assert config.optim.num_frames == 8


def test_ablate_runs_of_the_toy_take_its_native_clip():
    from sketchmotion.ablation import AblationSettings, run_config
    from sketchmotion.evaluation.records import ManifestEntry

    entry = ManifestEntry(result=None, sketch=Path("examples/horse.svg"), prompt="moving left", method=None, line=1)
    config = run_config(entry, "paper", AblationSettings(model="toy"))
    assert (config.optim.num_frames, config.optim.render_size) == (8, 64)
    assert config.losses.lambda_arap == pytest.approx(0.1 / 16)
    assert run_config(entry, "livesketch", AblationSettings(model="toy")).losses.lambda_arap == 0.0
    assert (run_config(entry, "paper", AblationSettings()).optim.num_frames, run_config(entry, "paper", AblationSettings()).optim.render_size) == (24, 256)


@pytest.mark.slow  # ~30-60 s on 2 cores: make test-slow
def test_training_writes_a_loadable_modelscope_folder(tmp_path):
    """A few steps of the real training code: the folder loads through the user's loader, with its record."""
    from sketchmotion.pretrained import load_text_to_video, model_defaults
    from sketchmotion.toy_prior.train import TOY_DEFAULTS, TrainConfig, train_toy_prior

    config = TrainConfig(train_clips=16, eval_clips=8, vae_steps=2, vae_batch=4, decoder_steps=2, decoder_batch=4, steps=3, batch=4,
                         eval_every=1000,
                         sources=[str(Path(__file__).resolve().parents[1] / "examples")])
    folder = train_toy_prior(tmp_path / "toy", config, log=lambda message: None)
    components = load_text_to_video(folder, device="cpu")
    assert components.tokenizer.model_max_length == 8 and components.unet.config.sample_size == 8
    record = model_defaults(folder)
    assert record["optim"] == TOY_DEFAULTS["optim"] and record["training"]["steps"] == 3
    assert 0.0 <= record["training"]["heldout_accuracy"] <= 1.0 and record["training"]["decoder"]["steps"] == 2


def test_decoder_refinement_trains_the_decoder_alone_and_keeps_every_latent():
    """The encoder's weights (so every latent the UNet learned and SDS encodes) stay bit for bit;
    the decoder's reconstruction of the frames it trained on improves."""
    from diffusers import AutoencoderKL

    from sketchmotion.testing import toy_model_path
    from sketchmotion.toy_prior.data import load_shapes, make_clips
    from sketchmotion.toy_prior.train import reconstruction_error, refine_decoder

    generator = torch.Generator().manual_seed(0)
    coverage, _ = make_clips(load_shapes([Path(__file__).resolve().parents[1] / "examples"]), 6, num_frames=4, size=64,
                             generator=generator)
    vae = AutoencoderKL.from_pretrained(toy_model_path() / "vae")
    encoder = {name: p.clone() for name, p in vae.named_parameters() if not name.startswith(("decoder.", "post_quant_conv."))}
    decoder = {name: p.clone() for name, p in vae.named_parameters() if name.startswith("decoder.")}
    before = reconstruction_error(vae, coverage)
    refine_decoder(vae, coverage, steps=30, batch=4, lr=3e-3, generator=generator, log=lambda message: None)
    after = reconstruction_error(vae, coverage)
    params = dict(vae.named_parameters())
    assert all(torch.equal(params[name], value) for name, value in encoder.items())
    assert any(not torch.equal(params[name], value) for name, value in decoder.items())
    assert all(p.requires_grad for p in vae.parameters())  # the freeze is undone
    assert after < 0.95 * before


def test_refine_toy_decoder_command_writes_a_folder_with_only_the_vae_changed(tmp_path):
    from sketchmotion.pretrained import load_text_to_video, model_defaults
    from sketchmotion.testing import main, toy_model_path

    out = tmp_path / "toy"
    examples = str(Path(__file__).resolve().parents[1] / "examples")
    assert main(["refine-toy-decoder", str(out), "--steps", "3", "--clips", "4", "--sources", examples]) == 0
    shipped = toy_model_path()
    for part in ("unet", "text_encoder", "tokenizer", "scheduler"):
        for file in (shipped / part).iterdir():
            assert (out / part / file.name).read_bytes() == file.read_bytes(), file
    record = model_defaults(out)
    assert record["training"]["decoder"]["steps"] == 3 and record["vocabulary"] == model_defaults(shipped)["vocabulary"]
    assert load_text_to_video(out, device="cpu").vae is not None
    assert "_name_or_path" not in json.loads((out / "vae" / "config.json").read_text())


@pytest.mark.slow  # ~50-100 s on 2 cores (the held-out check before and after): make test-slow
def test_finetune_toy_prior_command_changes_the_unet_and_text_encoder_only(tmp_path):
    from sketchmotion.pretrained import load_text_to_video, model_defaults
    from sketchmotion.testing import main, toy_model_path

    out = tmp_path / "toy"
    examples = str(Path(__file__).resolve().parents[1] / "examples")
    assert main(["finetune-toy-prior", str(out), "--steps", "2", "--clips", "8", "--focus-clips", "4", "--sources", examples]) == 0
    shipped = toy_model_path()
    for part in ("vae", "tokenizer", "scheduler"):
        for file in (shipped / part).iterdir():
            assert (out / part / file.name).read_bytes() == file.read_bytes(), file
    assert (out / "unet" / "diffusion_pytorch_model.safetensors").read_bytes() != (shipped / "unet" / "diffusion_pytorch_model.safetensors").read_bytes()
    assert "_name_or_path" not in json.loads((out / "unet" / "config.json").read_text())
    record = model_defaults(out)["training"]["finetune"]
    assert record["steps"] == 2 and record["config"]["focus"] == ["rotate"] and 0 <= record["heldout_accuracy_after"] <= 1
    assert load_text_to_video(out, device="cpu").unet is not None


def test_toy_prior_commands_refuse_a_folder_that_is_not_a_toy_prior(tmp_path, capsys):
    from sketchmotion.testing import main

    for command in ("finetune-toy-prior", "refine-toy-decoder"):
        assert main([command, str(tmp_path / "x"), "--from", str(tmp_path / "missing")]) == 2
        assert "is not a toy-prior folder" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _tiny_config(**changes):
    from sketchmotion.toy_prior.train import TrainConfig

    settings = dict(train_clips=8, eval_clips=4, vae_steps=2, vae_batch=2, decoder_steps=2, decoder_batch=2, steps=4, batch=2,
                    eval_every=1000, checkpoint_every=1, unet_channels=(8, 16), text_width=16,
                    sources=[str(Path(__file__).resolve().parents[1] / "examples")])
    return TrainConfig(**{**settings, **changes})


@pytest.mark.slow  # three tiny runs, ~30 s on 2 idle cores: make test-slow
def test_a_stopped_run_resumes_exactly(tmp_path):
    """Stopped after 2 of 4 steps and resumed, a run ends with the weights of one that never stopped
    (seeded data, weights, optimiser and RNG states from OUT.state/)."""
    from sketchmotion.errors import InputError
    from sketchmotion.pretrained import model_defaults
    from sketchmotion.toy_prior.state import state_dir
    from sketchmotion.toy_prior.train import train_toy_prior

    quiet = lambda message: None  # noqa: E731
    straight = train_toy_prior(tmp_path / "straight", _tiny_config(), log=quiet)
    stopped = train_toy_prior(tmp_path / "stopped", _tiny_config(), log=quiet, until_step=2)
    assert model_defaults(stopped)["training"]["steps"] == 2 and (state_dir(stopped) / "checkpoint.pt").is_file()
    with pytest.raises(InputError, match="other settings"):
        train_toy_prior(stopped, _tiny_config(lr=1e-4), log=quiet, resume=True)
    resumed = train_toy_prior(stopped, _tiny_config(minutes=30.0), log=quiet, resume=True)  # minutes may change
    assert model_defaults(resumed)["training"]["steps"] == 4
    for part in ("unet/diffusion_pytorch_model.safetensors", "text_encoder/model.safetensors"):
        assert (straight / part).read_bytes() == (resumed / part).read_bytes(), part
    with pytest.raises(InputError, match="nothing to resume"):
        train_toy_prior(tmp_path / "never", _tiny_config(), log=quiet, resume=True)


def test_run_state_loads_without_unpickling(tmp_path):
    from sketchmotion.errors import InputError
    from sketchmotion.toy_prior.state import load_state, save_state

    save_state(tmp_path / "ok.pt", {"step": 3, "weights": torch.ones(2), "config": "{}"})
    assert load_state(tmp_path / "ok.pt")["step"] == 3
    torch.save({"evil": Path("x")}, tmp_path / "bad.pt")  # an object weights_only refuses
    with pytest.raises(InputError, match="cannot read"):
        load_state(tmp_path / "bad.pt")


def test_a_fine_tune_grows_the_text_encoder_and_keeps_its_trained_rows():
    from transformers import CLIPTextModel

    from sketchmotion.testing import toy_model_path
    from sketchmotion.toy_prior.state import extend_token_embeddings
    from sketchmotion.toy_prior.vocabulary import word_level_vocab

    encoder = CLIPTextModel.from_pretrained(toy_model_path() / "text_encoder")
    old = encoder.get_input_embeddings().weight.detach().clone()
    size = len(word_level_vocab()[0])
    torch.manual_seed(0)
    added = extend_token_embeddings(encoder, size)
    weight = encoder.get_input_embeddings().weight.detach()
    assert weight.shape[0] == size and added == size - old.shape[0] and encoder.config.vocab_size == size
    assert torch.equal(weight[: old.shape[0]], old)
    if added >= 10:
        assert 0.7 < float(weight[old.shape[0]:].std()) < 1.3  # std 1.0, as a fresh toy encoder's (FACTS)


def test_resume_without_a_run_is_a_one_line_error(tmp_path, capsys):
    from sketchmotion.testing import main

    for command in ("train-toy-prior", "finetune-toy-prior"):
        assert main([command, str(tmp_path / "toy"), "--resume"]) == 2
        assert "nothing to resume" in capsys.readouterr().err
    assert not (tmp_path / "toy").exists()


def test_the_local_amplitude_floor_spans_barely_moving_to_full_and_leaves_the_default_draws_alone():
    """``--local-amplitude-floor F``: a local motion's magnitude times U[F, 1] (one more draw, local
    kinds only); at the default 1.0 every clip is drawn exactly as before."""
    from sketchmotion.toy_prior.data import AMPLITUDES, make_clips, sample_amount

    sway, left = motion_of("swaying"), motion_of("moving left")
    full = sample_amount(sway, 4000, torch.Generator().manual_seed(3))
    floored = sample_amount(sway, 4000, torch.Generator().manual_seed(3), local_floor=0.25)
    low, high = AMPLITUDES["sway"]
    assert full.min() >= low and full.max() <= high
    assert floored.min() < 0.3 * low and floored.max() > 0.9 * high and floored.min() >= 0.25 * low
    assert torch.equal(sample_amount(left, 50, torch.Generator().manual_seed(3), local_floor=0.25),
                       sample_amount(left, 50, torch.Generator().manual_seed(3)))  # whole-drawing motions untouched
    same = [make_clips([], 12, num_frames=4, size=32, generator=torch.Generator().manual_seed(5), **extra)
            for extra in ({}, {"local_floor": 1.0})]
    assert torch.equal(same[0][0], same[1][0]) and torch.equal(same[0][1], same[1][1])


def test_the_rigid_part_of_a_clip_keeps_similarities_and_drops_local_motion():
    """``data.rigid_part``: a whole-drawing clip is its own rigid part; a flap's is the drawing bobbing
    up and down undeformed; ``--shadow-fraction`` labels such clips with the empty prompt's index."""
    from sketchmotion.geometry.deformations import deform
    from sketchmotion.toy_prior.data import make_clips, rigid_part

    points = random_sketch(torch.Generator().manual_seed(2)).points[None] * 0.5 + 60
    for kind, amount in (("rotate", 0.9), ("scale", 1.7), ("translate", 40.0)):
        clip = deform(kind, points, torch.tensor([amount]), 8)[0]
        assert torch.allclose(rigid_part(clip), clip, atol=1e-3), kind
    flap = deform("flap", points, torch.tensor([math.radians(30.0)]), 8)[0]
    shadow = rigid_part(flap)
    assert torch.allclose(rigid_part(shadow), shadow, atol=1e-3)  # a similarity of the drawing per frame
    lift = -(shadow - points[0])[..., 1].mean(1)  # up positive
    assert lift[1:4].min() > 1.0 and lift[4:7].max() < -1.0  # up, then down: the flap's rigid part
    assert (flap - shadow).abs().max() > 5.0  # and the wings' turn is what it leaves out
    coverage, labels = make_clips([], 60, num_frames=4, size=32, generator=torch.Generator().manual_seed(1), shadow_fraction=0.5)
    assert 15 <= int((labels == len(MOTIONS)).sum()) <= 45 and coverage.shape == (60, 4, 32, 32)


def test_the_data_options_out_of_range_are_one_line_errors(tmp_path, capsys):
    from sketchmotion.testing import main

    for option, value in (("--local-amplitude-floor", "0"), ("--local-amplitude-floor", "1.5"), ("--shadow-fraction", "1"),
                          ("--shadow-fraction", "-0.1")):
        assert main(["finetune-toy-prior", str(tmp_path / "out"), option, value]) == 2
        error = capsys.readouterr().err
        assert error.startswith("error: ") and option in error and error.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_merge_toy_priors_averages_the_unet_and_text_encoder_and_keeps_the_rest(tmp_path, capsys):
    """``merge-toy-priors``: (1 - W) A + W B tensor by tensor; VAE, tokenizer, scheduler and run settings
    are A's; W = 0 is A and W = 1 is B exactly; folders that differ (another VAE) or a W outside [0, 1] are one-line errors."""
    import shutil

    from safetensors.torch import load_file, save_file

    from sketchmotion.pretrained import load_text_to_video, model_defaults
    from sketchmotion.testing import main, toy_model_path

    shipped, other = toy_model_path(), tmp_path / "other"
    shutil.copytree(shipped, other)
    unet_file, text_file = Path("unet/diffusion_pytorch_model.safetensors"), Path("text_encoder/model.safetensors")
    for name in (unet_file, text_file):
        weights = load_file(other / name)
        save_file({key: value + 0.01 * torch.randn_like(value) if value.is_floating_point() else value
                   for key, value in weights.items()}, other / name, metadata={"format": "pt"})
    examples = str(Path(__file__).resolve().parents[1] / "examples")
    out = tmp_path / "merged"
    assert main(["merge-toy-priors", str(out), "--from", "toy", "--with", str(other), "--weight", "0.25",
                 "--eval-clips", "4", "--sources", examples]) == 0
    for name in (unet_file, text_file):
        a, b, merged = load_file(shipped / name), load_file(other / name), load_file(out / name)
        for key in a:
            assert torch.allclose(merged[key], 0.75 * a[key] + 0.25 * b[key], atol=1e-6), key
        assert any(not torch.equal(merged[key], a[key]) for key in a)
    for part in ("vae", "tokenizer", "scheduler"):
        for file in (shipped / part).iterdir():
            assert (out / part / file.name).read_bytes() == file.read_bytes(), file
    record, before = model_defaults(out), model_defaults(shipped)
    assert record["optim"] == before["optim"] and record["held_out"] == before["held_out"]
    assert record["training"]["merge"]["weight"] == 0.25 and record["training"]["merge"]["a"] == before["training"]
    assert 0 <= record["training"]["heldout_accuracy"] <= 1 and "merge-toy-priors" in record["training"]["command"]
    assert load_text_to_video(out, device="cpu").unet is not None

    from sketchmotion.toy_prior.merge import average_state_dicts

    a, b = load_file(shipped / unet_file), load_file(other / unet_file)
    assert all(torch.equal(value, a[key]) for key, value in average_state_dicts(a, b, 0.0).items())
    assert all(torch.equal(value, b[key]) for key, value in average_state_dicts(a, b, 1.0).items())
    capsys.readouterr()
    vae_file = other / "vae" / "diffusion_pytorch_model.safetensors"
    save_file({key: value + 1.0 for key, value in load_file(vae_file).items()}, vae_file, metadata={"format": "pt"})
    for weight, message in (("0.5", "different VAEs"), ("1.5", "--weight must be in [0, 1]")):
        assert main(["merge-toy-priors", str(tmp_path / "bad"), "--from", "toy", "--with", str(other), "--weight", weight,
                     "--sources", examples]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "bad").exists()


def test_training_commands_take_the_drawings_of_sources(tmp_path, monkeypatch):
    """``--sources`` reaches the run's config (it once collided with the default sources: a TypeError),
    and without it the default folders are used. ``train_toy_prior`` is replaced by a recorder of
    the config it is handed: what is checked is the command line's config, not a training run
    (the slow test above trains)."""
    import sketchmotion.toy_prior.train as train
    from sketchmotion.testing import main

    seen = []
    monkeypatch.setattr(train, "train_toy_prior", lambda directory, config, **kwargs: seen.append(config) or Path(directory))
    examples = str(Path(__file__).resolve().parents[1] / "examples")
    for command in ("train-toy-prior", "finetune-toy-prior"):
        assert main([command, str(tmp_path / command), "--steps", "2", "--sources", examples]) == 0
        assert main([command, str(tmp_path / f"{command}-default"), "--steps", "2"]) == 0
    assert [config.sources for config in seen[::2]] == [[examples]] * 2
    assert all(examples in config.sources for config in seen[1::2]) and [config.steps for config in seen] == [2] * 4
