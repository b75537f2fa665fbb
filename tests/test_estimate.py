"""`sketchmotion estimate` and the cost package: FLOPs and memory counted on the meta device."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion.cost import (
    GPUS,
    LiveBytesMode,
    choose_vae_chunk,
    count_flops,
    encoder_graph_bytes,
    encoder_memory,
    measure_memory,
    seconds,
)
from sketchmotion.cost.memory import _meminfo_available, available_memory
from sketchmotion.errors import ConfigError, SVGError
from sketchmotion.estimate import MODELSCOPE_CONFIGS, PASS_KINDS, estimate_run, format_flops, model_configs
from sketchmotion.optim import PASSES, RunConfig
from sketchmotion.optim.model_defaults import apply_model_defaults
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
STEP_KEYS = {"unet", "vae_encode", "vae_backward", "render", "motion", "regularizers", "total"}
runner = CliRunner()


def _config(**settings) -> RunConfig:
    return RunConfig().with_overrides({"sketch": str(HORSE), **settings})


@pytest.fixture(scope="module")
def two_pass() -> object:
    """The default model at 24 frames, 256 px, LiveSketch's two passes, one VAE graph."""
    return estimate_run(_config(**{"optim.passes": "two"}), vae_chunk="all")


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    from sketchmotion.testing import make_tiny_text_to_video

    return make_tiny_text_to_video(tmp_path_factory.mktemp("tiny") / "t2v")


# ---------------------------------------------------------------------------------------------
# the cost package


def test_count_flops_matmul_is_2mnk_and_elementwise_is_optional():
    a, b = torch.empty(3, 5, device="meta"), torch.empty(5, 7, device="meta")
    _, flops = count_flops(torch.mm, a, b)
    assert flops == 2 * 3 * 5 * 7
    x = torch.ones(4, 6)
    _, standard = count_flops(lambda t: (t * 2).exp().view(24).sum(), x)
    _, elementwise = count_flops(lambda t: (t * 2).exp().view(24).sum(), x, elementwise=True)
    assert standard == 0
    assert elementwise == 24 + 24 + 1  # mul, exp, sum: the view counts nothing


def test_seconds_uses_the_tensor_or_fp32_peak():
    h100 = GPUS["H100"]
    assert seconds(h100.tensor_tflops * 1e12 * 0.4, "H100", torch.float16) == pytest.approx(1.0)
    assert seconds(h100.fp32_tflops * 1e12, h100, "float32", utilisation=1.0) == pytest.approx(1.0)
    assert seconds(1e15, "A100", torch.bfloat16) > seconds(1e15, "H100", torch.bfloat16)
    assert set(GPUS) == {"A100", "H100", "L4", "RTX 4090"} and all(gpu.source for gpu in GPUS.values())
    with pytest.raises(ConfigError, match="unknown GPU"):
        seconds(1.0, "V100", torch.float16)
    with pytest.raises(ConfigError, match="utilisation"):
        seconds(1.0, "H100", torch.float16, utilisation=0)


def test_live_bytes_follow_storages_until_they_die():
    x = torch.empty(1000, device="meta")
    with LiveBytesMode() as mode:
        doubled = x * 2
        view = doubled.view(10, 100)  # a view adds nothing
        assert mode.live == 4000
        del doubled  # the view keeps the storage alive
        assert mode.live == 4000
        del view
        assert mode.live == 0
        summed = (x * 3).sum()
    assert mode.peak == 4004  # x * 3 (4000 bytes) is alive while its sum (4) is made
    assert summed.shape == ()


def test_measure_memory_counts_what_a_graph_holds():
    x = torch.empty(256, 256, device="meta", requires_grad=True)

    def forward():
        return (x.exp() * 2).sum()

    loss, count = measure_memory(forward)
    assert count.end >= 256 * 256 * 4  # exp's output is saved for the backward
    assert count.saved >= 256 * 256 * 4
    _, no_graph = measure_memory(lambda: forward().detach())
    assert no_graph.end < count.end


def test_encoder_graph_is_linear_in_frames_and_halves_in_fp16(tiny_model):
    config = json.loads((tiny_model / "vae" / "config.json").read_text())
    one = encoder_graph_bytes(config, 1, 64, torch.float32)
    four = encoder_graph_bytes(config, 4, 64, torch.float32)
    assert four == pytest.approx(4 * one, rel=0.01)
    assert encoder_graph_bytes(config, 4, 64, torch.float16) == pytest.approx(four / 2, rel=0.05)
    memory = encoder_memory(config, 4, 64, torch.float32)
    assert memory.no_grad_peak < memory.graph_held <= memory.graph_peak


def test_the_real_vae_graph_is_about_0_85_gb_per_frame_in_fp32():
    per_frame = encoder_graph_bytes(model_configs("ali-vilab/text-to-video-ms-1.7b").vae, 1, 256, torch.float32)
    assert 0.7e9 < per_frame < 1.0e9  # FACTS.md: ~0.85 GB per frame


def test_encoder_graph_bytes_takes_a_loaded_vae(tiny_model):
    from diffusers import AutoencoderKL

    vae = AutoencoderKL.from_pretrained(tiny_model / "vae")
    assert encoder_graph_bytes(vae, 2, 64, vae.dtype) == encoder_graph_bytes(dict(vae.config), 2, 64, torch.float32)


@pytest.mark.parametrize(
    ("frames", "per_frame", "available", "expected"),
    [
        (24, 100, 10_000, None),  # 2400 < 8000: one graph
        (24, 1000, 10_000, 7),  # 8000 budget: 7 frames (7000) fit strictly below it, 8 do not
        (24, 1000, 12_500, 9),  # 10000 budget: 10 x 1000 is not strictly below: 9
        (24, 100_000, 10_000, 1),  # not even one frame fits: at least 1
        (24, 1000, None, None),  # unknown memory: nothing to plan against
        (24, 0, 10, None),
        (4, 1000, 4_900, 3),
        (1, 1000, 10, 1),
    ],
)
def test_choose_vae_chunk(frames, per_frame, available, expected):
    assert choose_vae_chunk(frames, per_frame, available) == expected


def test_choose_vae_chunk_fraction_and_bad_input():
    assert choose_vae_chunk(10, 100, 1000, fraction=1.0) == 9
    assert choose_vae_chunk(10, 100, 1001, fraction=1.0) is None
    for args in ((0, 1, 1), (2, -1, 1), (2, 1, -1)):
        with pytest.raises(ConfigError):
            choose_vae_chunk(*args)
    with pytest.raises(ConfigError, match="fraction"):
        choose_vae_chunk(2, 1, 1, fraction=0)


def test_available_memory(tmp_path):
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       16000000 kB\nMemAvailable:    8000000 kB\n")
    assert _meminfo_available(meminfo) == 8_000_000 * 1024
    assert _meminfo_available(tmp_path / "missing") is None
    if Path("/proc/meminfo").is_file():
        assert available_memory("cpu") > 0
    assert available_memory("meta") is None


# ---------------------------------------------------------------------------------------------
# the shipped configs of the default model


def test_shipped_configs_build_the_published_sizes(two_pass):
    params = two_pass.parameters
    assert params["unet"] == pytest.approx(1_411e6, rel=1e-3)
    assert params["vae"] == pytest.approx(84e6, rel=0.01)
    assert params["vae_encoder"] == pytest.approx(34e6, rel=0.01)
    assert params["text_encoder"] == pytest.approx(340e6, rel=0.01)
    from diffusers import DDIMScheduler

    scheduler = DDIMScheduler.from_pretrained(MODELSCOPE_CONFIGS, subfolder="scheduler")
    assert scheduler.config.beta_schedule == "scaled_linear" and scheduler.config.num_train_timesteps == 1000


def test_default_model_counts_match_facts(two_pass):
    """FACTS.md: UNet call 14.67 TFLOP, VAE encoder forward 6.55, forward + input-backward 13.14."""
    assert two_pass.unet_call == pytest.approx(14.67e12, rel=0.01)
    steps = two_pass.flops_by_mode["one_graph"]
    forward = steps["vae_encode"] / 2
    assert forward == pytest.approx(6.55e12, rel=0.01)
    assert forward + steps["vae_backward"] / 2 == pytest.approx(13.14e12, rel=0.01)
    assert steps["total"] == pytest.approx(2 * (14.67e12 + 13.14e12), rel=0.01)  # LiveSketch's 55.6
    assert two_pass.frame_size == 256 and two_pass.latent_size == 32 and two_pass.tokens == 77


def test_json_has_the_documented_keys(two_pass):
    data = json.loads(two_pass.to_json())
    assert set(data["flops_per_step"]) == STEP_KEYS
    assert data["unet_call"] == two_pass.unet_call
    assert data["flops_per_animation"] == data["flops_per_step"]["total"] * data["steps"]
    memory = data["memory"]
    assert {"weights", "peak", "one_graph", "chunked"} <= set(memory)
    assert set(memory["weights"]) == {"unet", "vae", "text_encoder", "resident"}
    assert memory["weights"]["unet"] == two_pass.parameters["unet"] * 2  # fp16
    assert memory["weights"]["resident"] == memory["weights"]["unet"] + memory["weights"]["vae"]
    assert memory["chunked"]["chunk"] == 4
    assert set(data["seconds"]) == set(GPUS)
    assert all(info["vae_mode"] in ("one_graph", "chunked") for info in data["gpus"].values())


def test_sketch_parts_are_counted(two_pass):
    steps = two_pass.flops_per_step
    assert steps["render"] > 0 and steps["motion"] > 0 and steps["regularizers"] > 0
    assert two_pass.regularizers == ["LengthAreaLoss", "ARAPLoss"]
    livesketch = estimate_run(_config(preset="livesketch"), vae_chunk="all")
    assert livesketch.flops_per_step["regularizers"] == 0 and livesketch.regularizers == []


def test_chunked_costs_a_forward_and_saves_memory(two_pass):
    one, chunked = two_pass.flops_by_mode["one_graph"], two_pass.flops_by_mode["chunked"]
    assert chunked["total"] > one["total"]
    assert chunked["vae_encode"] == 2 * one["vae_encode"]
    assert chunked["total"] == pytest.approx(2 * (6.55e12 + 14.67e12 + 13.14e12), rel=0.01)  # FACTS.md: 68.7
    assert two_pass.memory["chunked"]["peak"] < two_pass.memory["one_graph"]["peak"]
    assert two_pass.memory["peak"] == two_pass.memory["one_graph"]["peak"]  # vae_chunk="all"


def test_fused_is_under_0_62_of_two_passes(two_pass):
    fused = estimate_run(_config(**{"optim.passes": "fused"}), vae_chunk="all")
    assert fused.flops_per_step["total"] < 0.62 * two_pass.flops_per_step["total"]
    assert fused.flops_per_step["unet"] == fused.unet_call
    single = estimate_run(_config(**{"optim.passes": "single"}), vae_chunk=4)
    assert single.vae_mode == "chunked" and single.vae_chunk == 4
    assert single.flops_per_step["total"] == pytest.approx(two_pass.flops_by_mode["chunked"]["total"] / 2, rel=1e-6)


def test_paper_schedule_counts_the_regularisers_once_per_refinement_step():
    base = {"model": "toy", "optim.num_frames": 4, "optim.render_size": 64}
    joint = {passes: estimate_run(_config(**base, **{"optim.passes": passes})) for passes in ("two", "fused")}
    paper = {passes: estimate_run(_config(**base, **{"optim.passes": passes, "optim.regularizer_schedule": "paper"}))
             for passes in ("two", "fused")}
    assert joint["fused"].flops_per_step["regularizers"] < joint["two"].flops_per_step["regularizers"]
    assert paper["two"].flops_per_step["regularizers"] == paper["fused"].flops_per_step["regularizers"] > 0
    refine = estimate_run(_config(**base, **{"optim.regularizer_schedule": "paper", "optim.refine_steps": 3}))
    assert refine.flops_per_step["regularizers"] == 3 * paper["two"].flops_per_step["regularizers"]


def test_every_pass_mode_of_the_optimiser_is_estimated():
    assert "fused" in PASSES
    assert set(PASSES) <= set(PASS_KINDS)


def test_auto_picks_per_gpu_from_its_memory():
    # float32: the graph of 24 frames (~19 GB) fits beside the weights on an 80 GB card, not on a 24 GB one
    config = _config(dtype="float32", motion_kind="field")
    estimate = estimate_run(config, vae_chunk="auto", free_memory=0)
    assert estimate.vae_mode == "chunked" and estimate.vae_chunk == 1
    assert estimate.gpus["H100"]["vae_mode"] == "one_graph" and estimate.gpus["H100"]["vae_chunk"] is None
    assert estimate.gpus["L4"]["vae_mode"] == "chunked" and 1 <= estimate.gpus["L4"]["vae_chunk"] < 24
    assert estimate.gpus["L4"]["fits"]
    assert estimate.seconds["L4"] == estimate.gpus["L4"]["seconds"]
    roomy = estimate_run(config, vae_chunk="auto", free_memory=10**13)
    assert roomy.vae_mode == "one_graph" and roomy.vae_chunk is None
    # float32 weights: 4 bytes a parameter; the UNet runs under bfloat16 autocast (GuidanceConfig.unet_autocast)
    assert estimate.dtype == "float32" and estimate.unet_dtype == "bfloat16"
    assert estimate.memory["weights"]["unet"] == estimate.parameters["unet"] * 4


def test_one_line_and_cpu_warning(two_pass):
    line = two_pass.one_line()
    assert line.startswith(f"estimate: {format_flops(two_pass.flops_per_step['total'])}/step")
    assert "on H100" in line and "on A100" in line and "(40 % util.)" in line and "fp16" in line
    # FACTS.md: a real-size step on our CPU ~10 min a pass (UNet 339 s + VAE ~11 s x 24 frames)
    assert 2 * 500 < two_pass.cpu_seconds_per_step < 2 * 800
    warning = two_pass.cpu_warning()
    assert warning is not None and "min per step" in warning and "days" in warning and "--device cuda" in warning


# ---------------------------------------------------------------------------------------------
# other models


def test_toy_model_uses_its_own_clip_and_tokenizer():
    config, _ = apply_model_defaults(_config(model="toy", prompt="moving right"))
    estimate = estimate_run(config)
    assert (estimate.num_frames, estimate.frame_size, estimate.latent_size, estimate.tokens) == (8, 64, 8, 8)
    assert estimate.steps == 80 and estimate.passes == config.optim.passes
    from diffusers import UNet3DConditionModel

    from sketchmotion.pretrained import TOY_MODEL_DIR

    unet = UNet3DConditionModel.from_pretrained(TOY_MODEL_DIR / "unet")
    assert estimate.parameters["unet"] == sum(p.numel() for p in unet.parameters())
    assert estimate.cpu_warning() is None


def test_local_tiny_model_folder(tiny_model):
    estimate = estimate_run(_config(model=str(tiny_model), **{"optim.num_frames": 4, "optim.render_size": 64}))
    assert estimate.frame_size == 64 and estimate.latent_size == 8
    assert estimate.flops_per_step["unet"] > 0 and estimate.memory["peak"] > 0
    assert estimate.model_source.startswith("folder")


def test_a_folder_without_configs_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="unet/config.json is missing"):
        estimate_run(_config(model=str(tmp_path)))


def test_hub_ids_come_from_the_cache_or_fail_offline(tiny_model, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))
    with pytest.raises(ConfigError, match="unknown offline"):
        model_configs("someone/text-to-video")
    snapshot = tmp_path / "hub" / "models--someone--text-to-video" / "snapshots" / ("0" * 40)
    shutil.copytree(tiny_model, snapshot)
    (tmp_path / "hub" / "models--someone--text-to-video" / "refs").mkdir()
    (tmp_path / "hub" / "models--someone--text-to-video" / "refs" / "main").write_text("0" * 40)
    configs = model_configs("someone/text-to-video")
    assert configs.source.startswith("the Hugging Face cache") and configs.native_frame_size == 64


def test_target_runs_and_bad_sketches_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="target"):
        estimate_run(_config(target="motion.npz"))
    with pytest.raises(SVGError):
        estimate_run(_config(sketch=str(tmp_path / "missing.svg")))


# ---------------------------------------------------------------------------------------------
# the pipeline's line and the CLI


def test_pipeline_logs_one_line_and_the_cpu_warning(tiny_model):
    from sketchmotion.pipeline import estimate_line
    from sketchmotion.svg.reader import load_sketch

    sketch = load_sketch(HORSE)
    line = estimate_line(_config(), sketch, torch.device("cpu"))
    assert line.startswith("estimate: ") and "; on cpu this needs ~" in line and "use a GPU (--device cuda)" in line
    tiny = estimate_line(_config(model=str(tiny_model), **{"optim.num_frames": 4, "optim.render_size": 64}), sketch, torch.device("cpu"))
    assert tiny.startswith("estimate: ") and "on cpu" not in tiny
    assert estimate_line(_config(model="nobody/unknown-model", offline=True), sketch, torch.device("cpu")) is None


def test_cli_writes_the_json(tmp_path):
    out = tmp_path / "estimate.json"
    result = runner.invoke(app, ["estimate", str(HORSE), "--frames", "8", "--passes", "fused", "--vae-chunk", "2", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "UNet" in result.output and "H100" in result.output and "chunks of 2" in result.output
    data = json.loads(out.read_text())
    assert set(data["flops_per_step"]) == STEP_KEYS
    assert data["passes"] == "fused" and data["num_frames"] == 8 and data["vae_chunk"] == 2
    assert not list(tmp_path.glob(".*part*"))  # written atomically


def test_cli_toy_model_applies_its_settings(tmp_path):
    out = tmp_path / "toy.json"
    result = runner.invoke(app, ["estimate", str(HORSE), "--model", "toy", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["num_frames"] == 8


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["estimate", "missing.svg"], "sketch not found"),
        (["estimate", str(HORSE), "--vae-chunk", "some"], "--vae-chunk"),
        (["estimate", str(HORSE), "--utilisation", "1.5"], "--utilisation"),
        (["estimate", str(HORSE), "--model", "nobody/unknown-model"], "unknown offline"),
    ],
)
def test_cli_bad_input_is_one_line(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output
    assert len([line for line in result.output.splitlines() if line.strip()]) == 1


def test_a_small_denoiser_gets_no_estimate_line(tiny_model, tmp_path):
    """Below SMALL_PRIOR_PARAMETERS the line says nothing (the toy: ~0.001 s of an H100) and is not counted."""
    from sketchmotion import pipeline
    from sketchmotion.svg.reader import load_sketch

    sketch = load_sketch(HORSE)
    config = _config(model=str(tiny_model), **{"optim.num_frames": 4, "optim.render_size": 64})
    small = pipeline.SMALL_PRIOR_PARAMETERS
    assert pipeline.estimate_line(config, sketch, torch.device("cpu"), prior_parameters=small - 1) is None
    assert pipeline.estimate_line(config, sketch, torch.device("cpu"), prior_parameters=small).startswith("estimate: ")
    result = runner.invoke(app, ["animate", str(HORSE), "moving right", "--model", str(tiny_model), "--steps", "1", "--frames", "4",
                                 "--size", "64", "--device", "cpu", "--run-dir", str(tmp_path / "run"), "-o", str(tmp_path / "x.svg")])
    assert result.exit_code == 0, result.output
    assert "estimate:" not in result.output and (tmp_path / "x.svg").is_file()
