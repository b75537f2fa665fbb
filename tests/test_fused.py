"""The fused guidance pass and the encoder-graph plans: the same gradients as LiveSketch's two passes
with the same draws, from one UNet call; one graph = chunked re-encoding; the accelerator paths run
on a CPU. Tiny random models written by ``sketchmotion.testing``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from sketchmotion.guidance import GuidanceConfig, SDSGuidance
from sketchmotion.guidance.base import GuidanceResult, guide_at_scales
from sketchmotion.guidance.sds import prepare_for_speed, unet_autocast_dtype, use_sdpa_attention
from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig
from sketchmotion.motion import build_motion_model
from sketchmotion.motion.config import MotionConfig
from sketchmotion.optim import OptimConfig, optimise
from sketchmotion.svg.reader import load_sketch
from sketchmotion.testing import TINY_FRAME_SIZE

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
PROMPT = "a galloping horse"


@pytest.fixture(scope="module")
def tiny_dir(shared_tiny_model) -> Path:
    return shared_tiny_model


def make_guidance(folder: Path, **config) -> SDSGuidance:
    return SDSGuidance.from_pretrained(folder, PROMPT, device="cpu", config=GuidanceConfig(**config))


def random_frames(count: int = 6, size: int = TINY_FRAME_SIZE, seed: int = 0) -> torch.Tensor:
    return torch.rand(count, 3, size, size, generator=torch.Generator().manual_seed(seed)).requires_grad_(True)


def _frame_gradient(guidance: SDSGuidance, frames: torch.Tensor, result: GuidanceResult) -> torch.Tensor:
    return torch.autograd.grad(result.loss, frames, retain_graph=True)[0]


@pytest.mark.parametrize("vae_chunk", ["all", 2])
def test_scales_from_one_call_equal_separate_steps(tiny_dir, vae_chunk):
    guidance = make_guidance(tiny_dir, vae_chunk=vae_chunk)
    frames = random_frames()
    draws = guidance.sample_draws(frames, torch.Generator().manual_seed(1))
    calls = []
    forward = guidance.unet.forward
    guidance.unet.forward = lambda *args, **kwargs: calls.append(1) or forward(*args, **kwargs)
    fused = guidance.guide_scales(frames, draws, [30.0, 40.0])
    assert len(calls) == 1  # one guided UNet call gives both scales
    for scale, result in zip((30.0, 40.0), fused):
        alone = guidance.guide(frames, draws, scale)
        assert result.terms == alone.terms
        expected = _frame_gradient(guidance, frames, alone)
        got = _frame_gradient(guidance, frames, result)
        assert expected.abs().max() > 0
        assert (got - expected).abs().max() <= 1e-6 * expected.abs().max() + 1e-9
    local, global_ = (_frame_gradient(guidance, frames, result) for result in fused)
    assert not torch.allclose(local, global_)  # the scales differ, so do the gradients


def test_one_graph_equals_chunked_reencoding(tiny_dir):
    frames = random_frames(7)
    gradients = {}
    for chunk in ("all", 3, 1, "auto"):
        guidance = make_guidance(tiny_dir, vae_chunk=chunk)
        draws = guidance.sample_draws(frames, torch.Generator().manual_seed(2))
        gradients[chunk] = _frame_gradient(guidance, frames, guidance.guide(frames, draws, 30.0))
    for chunk in (3, 1, "auto"):
        assert (gradients[chunk] - gradients["all"]).abs().max() < 1e-5, chunk


def test_auto_keeps_one_graph_when_memory_allows_and_falls_back_on_out_of_memory(tiny_dir, monkeypatch):
    guidance = make_guidance(tiny_dir)  # vae_chunk="auto"
    assert guidance.vae_chunk_for(6, TINY_FRAME_SIZE) is None  # a tiny VAE fits anywhere: no extra encode
    frames = random_frames()
    draws = guidance.sample_draws(frames, torch.Generator().manual_seed(3))
    expected = _frame_gradient(guidance, frames, guidance.guide(frames, draws, 30.0))

    original = guidance._encoder_graph

    def out_of_memory_for_all_frames(pixels, posterior):
        if pixels.shape[0] == 6:
            raise torch.OutOfMemoryError("CUDA out of memory (simulated)")
        return original(pixels, posterior)

    monkeypatch.setattr(guidance, "_encoder_graph", out_of_memory_for_all_frames)
    got = _frame_gradient(guidance, frames, guidance.guide(frames, draws, 30.0))
    chunk = guidance.vae_chunk_for(6, TINY_FRAME_SIZE)
    assert chunk is not None and 1 <= chunk < 6
    assert guidance.notes and "did not fit" in guidance.notes[0]
    assert (got - expected).abs().max() < 1e-5


def _run(tiny_dir: Path, passes: str, monkeypatch, steps: int = 1, lr: float = 0.0, regularize: bool = True):
    """One short optimisation; returns (final points, {param name: [grad at each optimizer step]})."""
    sketch = load_sketch(HORSE, canvas_size=256)
    torch.manual_seed(0)
    model = build_motion_model("livesketch", sketch, 4, MotionConfig(seed=0))
    guidance = make_guidance(tiny_dir, vae_chunk="all")
    fixed = {}
    original = guidance.sample_draws

    def same_draws(frames, generator=None):  # every pass of the run sees the first pass's draws
        if "draws" not in fixed:
            fixed["draws"] = original(frames, generator)
        return fixed["draws"]

    monkeypatch.setattr(guidance, "sample_draws", same_draws)
    names = {id(param): name for name, param in model.named_parameters()}
    grads: dict[str, list[torch.Tensor]] = {}
    adam_step = torch.optim.Adam.step

    def recording_step(self, *args, **kwargs):
        for group in self.param_groups:
            for param in group["params"]:
                if param.grad is not None:
                    grads.setdefault(names[id(param)], []).append(param.grad.clone())
        return adam_step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", recording_step)
    regularizers = [LengthAreaLoss(sketch, LossConfig()), ARAPLoss(sketch, LossConfig())] if regularize else []
    config = OptimConfig(steps=steps, num_frames=4, render_size=32, passes=passes, lr_local=lr, lr_global=lr,
                         constant_lr=True, checkpoint_every=1000)
    result = optimise(sketch, model, guidance, regularizers, config)
    return result, grads, model


def test_fused_pass_gives_each_path_the_gradient_of_its_own_pass(tiny_dir, monkeypatch):
    """Fused = LiveSketch's two passes with the same draws at the same pose (learning rate 0, so the
    local update does not move the pose the global pass sees)."""
    _, two, model = _run(tiny_dir, "two", monkeypatch)
    monkeypatch.undo()
    fused_result, fused, _ = _run(tiny_dir, "fused", monkeypatch)
    local = {name for name, param in model.named_parameters() if any(param is p for p in model.local_parameters())}
    assert local and set(fused) - local
    for name, grad in fused.items():
        # two passes: the local optimiser steps after pass 1, the global one after pass 2
        reference = two[name][0]
        assert len(grad) == 1
        assert torch.allclose(grad[0], reference, rtol=1e-5, atol=1e-7 * reference.abs().max().item() + 1e-12), name
    history = fused_result.history[0]
    assert {"sds", "sds_global", "length", "arap"} <= history.keys()


def test_fused_run_moves_the_sketch_and_differs_from_single(tiny_dir, monkeypatch):
    fused, _, _ = _run(tiny_dir, "fused", monkeypatch, steps=3, lr=0.01)
    monkeypatch.undo()
    single, _, _ = _run(tiny_dir, "single", monkeypatch, steps=3, lr=0.01)
    assert torch.isfinite(fused.points).all()
    assert (fused.points[1:] - fused.points[:-1]).abs().max() > 1e-4
    assert not torch.allclose(fused.points, single.points)  # the global path follows scale 40, not 30


def test_guidance_without_at_scales_is_called_per_scale_and_a_target_once():
    calls = []

    def plain(frames, step, *, guidance_scale=None, generator=None):
        calls.append(guidance_scale)
        return GuidanceResult(loss=frames.sum() * guidance_scale, terms={"x": 1.0})

    results = guide_at_scales(plain, torch.ones(2, 3, 4, 4), 0, (30.0, 40.0))
    assert calls == [30.0, 40.0] and [float(r.loss) for r in results] == [30.0 * 96, 40.0 * 96]

    from sketchmotion.guidance.target import TargetVideoGuidance

    target = TargetVideoGuidance(torch.ones(2, 3, 16, 16))
    evaluated = []
    original = TargetVideoGuidance.__call__
    TargetVideoGuidance.__call__ = lambda self, *a, **k: evaluated.append(1) or original(self, *a, **k)
    try:
        results = guide_at_scales(target, torch.ones(2, 3, 16, 16), 0, (30.0, 40.0))
    finally:
        TargetVideoGuidance.__call__ = original
    assert len(evaluated) == 1 and results[0] is results[1]


def test_accelerator_paths_run_on_a_cpu(tiny_dir):
    from diffusers.models.attention_processor import AttnProcessor, AttnProcessor2_0

    plain = make_guidance(tiny_dir, vae_chunk="all")
    frames = random_frames(4)
    draws = plain.sample_draws(frames, torch.Generator().manual_seed(4))
    expected = _frame_gradient(plain, frames, plain.guide(frames, draws, 30.0))

    fast = make_guidance(tiny_dir, vae_chunk="all", channels_last=True, compile=True, compile_backend="eager",
                         unet_autocast="bfloat16")
    assert fast.autocast_dtype == torch.bfloat16 and fast.channels_last
    assert fast.unet._compiled_call_impl is not None and fast.vae.encoder._compiled_call_impl is not None
    conv = next(m for m in fast.vae.modules() if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    got = _frame_gradient(fast, frames, fast.guide(frames, draws, 30.0))
    assert torch.isfinite(got).all()
    cosine = torch.nn.functional.cosine_similarity(got.flatten(), expected.flatten(), dim=0)
    assert cosine > 0.9  # bfloat16 UNet: close to, not equal to, the float32 gradient

    # SDPA: plain processors are switched; the default (already SDPA) is left alone
    fast.unet.set_attn_processor(AttnProcessor())
    assert use_sdpa_attention(fast.unet) > 0
    assert {type(p) for p in fast.unet.attn_processors.values()} == {AttnProcessor2_0}
    assert use_sdpa_attention(fast.unet) == 0
    prepare_for_speed(fast.unet, fast.vae, compile=True, compile_backend="eager")  # idempotent


def test_unet_autocast_choice():
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert unet_autocast_dtype("auto", cpu, torch.float32) is None
    assert unet_autocast_dtype("auto", cuda, torch.float16) is None  # half weights run in half already
    assert unet_autocast_dtype("bfloat16", cpu, torch.float32) == torch.bfloat16
    assert unet_autocast_dtype("off", cuda, torch.float32) is None
    from sketchmotion.errors import ConfigError

    with pytest.raises(ConfigError):
        GuidanceConfig(vae_chunk=0)
    with pytest.raises(ConfigError):
        GuidanceConfig(vae_chunk="some")
    with pytest.raises(ConfigError):
        GuidanceConfig(unet_autocast="int8")


def test_cli_fused_run_and_bad_options(tiny_dir, tmp_path):
    from typer.testing import CliRunner

    from sketchmotion_cli.app import app

    runner = CliRunner()
    run_dir = tmp_path / "run"
    args = ["animate", str(HORSE), PROMPT, "--model", str(tiny_dir), "--steps", "2", "--frames", "4", "--size", "32",
            "--device", "cpu", "--run-dir", str(run_dir)]
    done = runner.invoke(app, [*args, "--passes", "fused", "--vae-chunk", "2", "--autocast", "off"])
    assert done.exit_code == 0, done.output
    config = json.loads((run_dir / "config.json").read_text())
    assert config["optim"]["passes"] == "fused" and config["guidance"]["vae_chunk"] == 2
    history = json.loads((run_dir / "history.json").read_text())
    assert len(history) == 2 and "sds_global" in history[0]
    for bad, option in (("--vae-chunk", "zero"), ("--autocast", "int8")):
        failed = runner.invoke(app, [*args[:-2], "--run-dir", str(tmp_path / "bad"), bad, option])
        assert failed.exit_code == 2 and "Traceback" not in failed.output and option in failed.output
        assert not (tmp_path / "bad").exists()
