"""Schedule, presets and run-config round trip (no model needed)."""

import json
import math

import pytest

from sketchmotion.errors import ConfigError
from sketchmotion.optim import PRESETS, RunConfig, apply_preset, apply_target_defaults, livesketch_lr_factor


def test_schedule_warms_up_then_decays_to_final_ratio():
    assert livesketch_lr_factor(0, 1000) == pytest.approx(0.1)
    assert livesketch_lr_factor(100, 1000) == pytest.approx(math.exp(math.log(0.002) * 0.9 + math.log(0.0008) * 0.1) / 0.002)
    assert livesketch_lr_factor(1000, 1000) == pytest.approx(0.0008 / 0.002)
    values = [livesketch_lr_factor(s, 1000) for s in range(0, 100, 10)]
    assert values == sorted(values)  # warm-up is monotone
    assert livesketch_lr_factor(500, 1000) > livesketch_lr_factor(900, 1000)
    assert livesketch_lr_factor(50, 1000, delay_steps=0) == pytest.approx(math.exp(math.log(0.002) * 0.95 + math.log(0.0008) * 0.05) / 0.002)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_set_the_ablation_weights(preset):
    cfg = apply_preset(RunConfig(), preset)
    la = cfg.losses.lambda_length > 0 and cfg.losses.lambda_area > 0
    arap = cfg.losses.lambda_arap > 0
    expected = {"paper": (True, True), "livesketch": (False, False), "no-la": (False, True), "no-arap": (True, False), "fast": (True, True)}
    assert (la, arap) == expected[preset]
    if preset == "paper":
        assert (cfg.losses.lambda_length, cfg.losses.lambda_area, cfg.losses.lambda_arap) == (0.1, 1e-5, 0.1)
        assert cfg.optim.steps == 1000 and cfg.optim.num_frames == 24 and cfg.optim.render_size == 256
        assert (cfg.optim.lr_local, cfg.optim.lr_global) == (0.005, 1e-4)
        assert (cfg.optim.guidance_scale_local, cfg.optim.guidance_scale_global) == (30.0, 40.0)
    if preset == "fast":
        assert cfg.optim.passes == "single" and cfg.optim.steps < 1000
    assert cfg.optim.optimizer == "adam"  # LiveSketch's optimiser for every SDS preset


def test_target_defaults_per_network():
    live = apply_target_defaults(RunConfig(motion_kind="livesketch")).optim
    field = apply_target_defaults(RunConfig(motion_kind="field")).optim
    assert live.passes == field.passes == "single" and live.lr_global == field.lr_global == 0.01
    assert (live.optimizer, live.lr_local) == ("tensorwise-adam", 0.01)
    assert (field.optimizer, field.lr_local) == ("adam", 0.005)
    bad = RunConfig()
    bad.optim.optimizer = "sgd"
    with pytest.raises(ConfigError, match="optimizer"):
        bad.optim.validate()


def test_unknown_preset_and_bad_values():
    with pytest.raises(ConfigError):
        apply_preset(RunConfig(), "nope")
    cfg = RunConfig()
    cfg.optim.num_frames = 1
    with pytest.raises(ConfigError):
        cfg.optim.validate()


def test_run_config_round_trip(tmp_path):
    cfg = apply_preset(RunConfig(sketch="a.svg", prompt="a horse"), "no-arap")
    cfg.optim.steps = 7
    cfg.save(tmp_path / "config.json")
    back = RunConfig.load(tmp_path / "config.json")
    # a relative path of a config.json is relative to its folder (animate itself writes absolute ones)
    assert back.to_dict() == {**cfg.to_dict(), "sketch": str(tmp_path / "a.svg")}


def test_presets_are_data_and_every_one_sets_the_loss_weights():
    for name, preset in PRESETS.items():
        assert preset.description
        cfg = RunConfig()
        cfg.losses.lambda_arap = 7.0  # a preset sets all three weights, whatever was there
        apply_preset(cfg, name)
        assert cfg.preset == name and cfg.losses.lambda_arap in (0.0, 0.1)
    assert PRESETS["fast"].settings()["optim.steps"] == 200


def test_with_overrides_orders_preset_target_then_fields():
    base = RunConfig()
    cfg = base.with_overrides({"preset": "fast", "optim.steps": 30, "losses.lambda_arap": None, "sketch": "a.svg"}, prompt="p")
    assert (cfg.preset, cfg.optim.steps, cfg.optim.passes, cfg.sketch, cfg.prompt) == ("fast", 30, "single", "a.svg", "p")
    assert cfg.losses.lambda_arap == 0.1  # None keeps the preset's value
    assert base.optim.steps == 1000 and base.preset == "paper"  # a copy: the original is left as it was
    target = base.with_overrides({"target": "t.gif", "optim.lr_local": 0.5})
    assert target.optim.optimizer == "tensorwise-adam" and target.optim.lr_local == 0.5  # --target's defaults, then the value
    assert base.with_overrides({"optim.adam_betas": [0.8, 0.9]}).optim.adam_betas == (0.8, 0.9)
    with pytest.raises(ConfigError, match="optim.stepz, colour"):
        base.with_overrides({"optim.stepz": 3, "colour": "red"})
    with pytest.raises(ConfigError, match="unknown preset"):
        base.with_overrides(preset="nope")


def test_unknown_keys_in_a_saved_config_are_named(tmp_path):
    data = RunConfig(sketch="a.svg").to_dict()
    data["optim"]["warmup"] = 3
    data["colour"] = "red"
    (tmp_path / "config.json").write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"config.json.*colour, optim\.warmup"):
        RunConfig.load(tmp_path / "config.json")
    (tmp_path / "config.json").write_text(json.dumps({"sketch": "a.svg", "optim": {"steps": 3}}))
    assert RunConfig.load(tmp_path / "config.json").optim.steps == 3  # keys left out keep their defaults
    (tmp_path / "config.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="not a JSON object"):
        RunConfig.load(tmp_path / "config.json")
