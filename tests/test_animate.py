"""`sketchmotion animate` end to end on a tiny random text-to-video model (no weights needed)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.errors import NonFiniteLossError
from sketchmotion.guidance.base import GuidanceResult
from sketchmotion.motion import build_motion_model
from sketchmotion.optim import OptimConfig, RunConfig, apply_preset, optimise
from sketchmotion.pipeline import Interrupted, animate
from sketchmotion.svg.sketch import Sketch
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
HORSE = ROOT / "examples" / "horse.svg"
SCENE = ROOT / "examples" / "kite_and_ball.svg"
"""59 points in two objects: the resume tests' runs checkpoint every step, and the horse's 203
points make each checkpoint of its LiveSketch network 3.4x larger."""
runner = CliRunner()


@pytest.fixture(scope="module")
def tiny_model(shared_tiny_model) -> Path:
    """Written by the public command a user (or an external check) runs (tests/conftest.py)."""
    return shared_tiny_model


def _cli(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_animate_end_to_end_through_cli(tiny_model, tmp_path):
    run_dir = tmp_path / "run"
    gif, svg, npz_out = tmp_path / "out.gif", tmp_path / "out.svg", tmp_path / "frames"
    result = _cli("animate", HORSE, "a galloping horse", "--model", tiny_model, "--steps", 3, "--frames", 8,
                  "--size", 64, "--device", "cpu", "--run-dir", run_dir, "-o", gif, "-o", svg, "-o", f"{npz_out}/",
                  "--export-size", 64)
    assert result.exit_code == 0, result.output
    for path in (gif, svg, npz_out / "frame_0007.png", run_dir / "config.json", run_dir / "animation.npz", run_dir / "checkpoint.pt"):
        assert path.exists(), path
    anim = Animation.load(run_dir / "animation.npz")
    assert anim.num_frames == 8 and anim.metadata["prompt"] == "a galloping horse"
    # motion happened: frames differ from the input and from each other
    displacement = (anim.points - anim.sketch.points[None]).norm(dim=-1)
    assert displacement.max() > 1e-3
    assert (anim.points[1:] - anim.points[:-1]).abs().max() > 1e-4
    history = json.loads((run_dir / "history.json").read_text())
    assert len(history) == 3
    for row in history:
        assert all(torch.isfinite(torch.tensor(v)) for v in row.values())
        assert {"sds", "length", "area", "arap"} <= row.keys()
    config = json.loads((run_dir / "config.json").read_text())
    assert config["optim"]["steps"] == 3 and config["preset"] == "paper"
    assert config["prior_family"] == "modelscope"  # detected from the folder and recorded
    for picture in ("losses.png", "motion.png", "filmstrip.png"):
        assert (run_dir / picture).stat().st_size > 0
    # inspect of a run folder summarises it and rewrites the pictures on request
    (run_dir / "motion.png").unlink()
    shown = _cli("inspect", run_dir, "--json", "--pictures")
    assert shown.exit_code == 0, shown.output
    facts = json.loads(shown.stdout)
    assert facts["steps_done"] == 3 and facts["prompt"] == "a galloping horse"
    assert facts["motion_metrics"]["motion_magnitude"] > 0
    assert (run_dir / "motion.png").exists()
    assert _cli("inspect", tmp_path).exit_code == 2  # a folder that is not a run


def test_animate_optimizer_and_fit_options(tiny_model, tmp_path):
    run_dir = tmp_path / "run"
    result = _cli("animate", HORSE, "a galloping horse", "--model", tiny_model, "--steps", 2, "--frames", 4,
                  "--size", 32, "--device", "cpu", "--run-dir", run_dir, "--optimizer", "tensorwise-adam",
                  "--fit", "viewbox", "--canvas", 128)
    assert result.exit_code == 0, result.output
    config = json.loads((run_dir / "config.json").read_text())
    assert config["optim"]["optimizer"] == "tensorwise-adam" and config["fit"] == "viewbox"
    anim = Animation.load(run_dir / "animation.npz")
    assert anim.sketch.mapping.scale == 0.5  # the horse's 256 viewBox on a 128-px canvas
    state = torch.load(run_dir / "checkpoint.pt", weights_only=False)
    assert all(isinstance(group["step"], int) for group in state["opt_local"]["state"].values())


def test_shared_components_give_the_same_run(tiny_model, tmp_path):
    """animate(..., components=...) (what ablate does) equals a run that loads the model itself."""
    from sketchmotion.pretrained import load_text_to_video

    own = animate(_small_config(tiny_model, steps=2), run_dir=tmp_path / "own")
    components = load_text_to_video(tiny_model, "cpu")
    shared = animate(_small_config(tiny_model, steps=2), run_dir=tmp_path / "shared", components=components)
    again = animate(_small_config(tiny_model, steps=2), run_dir=tmp_path / "again", components=components)
    assert torch.equal(own.animation.points, shared.animation.points)
    assert torch.equal(own.animation.points, again.animation.points)  # the text encoder was kept for the next run
    assert json.loads((tmp_path / "shared" / "config.json").read_text())["guidance"]["keep_text_encoder"] is False


def _small_config(tiny_model: Path, preset: str = "paper", steps: int = 4) -> RunConfig:
    config = apply_preset(RunConfig(sketch=str(SCENE), prompt="a kite and a ball", model=str(tiny_model), device="cpu"), preset)
    config.optim.steps, config.optim.num_frames, config.optim.render_size = steps, 4, 32
    config.optim.checkpoint_every = 1
    return config


def test_interrupt_then_resume_is_bit_for_bit(tiny_model, tmp_path):
    straight = animate(_small_config(tiny_model), run_dir=tmp_path / "straight")

    def interrupt_at_two(info):
        if info.step == 2:
            os.kill(os.getpid(), signal.SIGINT)  # what Ctrl-C sends: the loop finishes the step and saves

    with pytest.raises(Interrupted):
        animate(_small_config(tiny_model), run_dir=tmp_path / "cut", progress=interrupt_at_two)
    partial = Animation.load(tmp_path / "cut" / "animation.npz")
    assert partial.metadata["steps"] == 2
    result = _cli("animate", "--resume", tmp_path / "cut")
    assert result.exit_code == 0, result.output
    resumed = Animation.load(tmp_path / "cut" / "animation.npz")
    assert resumed.metadata["steps"] == 4
    assert torch.equal(resumed.points, straight.animation.points)


def test_paper_schedule_end_to_end_ctrl_c_exits_130_and_resumes_bit_for_bit(tiny_model, tmp_path, monkeypatch):
    """--schedule paper (the refinement MLP after each update) through the CLI: a run cut by Ctrl-C
    exits 130 and, resumed, equals a straight run (the refiner's state is in the checkpoint)."""
    import sketchmotion.pipeline as pipeline

    args = [SCENE, "a kite and a ball", "--model", tiny_model, "--schedule", "paper", "--steps", 4, "--frames", 4,
            "--size", 32, "--device", "cpu", "--checkpoint-every", 1, "--seed", 3]
    straight = _cli("animate", *args, "--run-dir", tmp_path / "straight")
    assert straight.exit_code == 0, straight.output
    history = json.loads((tmp_path / "straight" / "history.json").read_text())
    assert len(history) == 4 and all({"fidelity", "length", "area", "arap", "sds"} <= row.keys() for row in history)
    config = json.loads((tmp_path / "straight" / "config.json").read_text())
    assert config["optim"]["regularizer_schedule"] == "paper" and config["optim"]["seed"] == 3
    assert torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=False)["refiner"] is not None

    real_optimise = pipeline.optimise

    def ctrl_c_at_two(*a, callback=None, **k):
        def step(info):
            callback(info)
            if info.step == 2:
                os.kill(os.getpid(), signal.SIGINT)  # what Ctrl-C sends: the loop finishes the step and saves
        return real_optimise(*a, callback=step, **k)

    monkeypatch.setattr(pipeline, "optimise", ctrl_c_at_two)
    cut = _cli("animate", *args, "--run-dir", tmp_path / "cut")
    assert cut.exit_code == 130, cut.output
    assert "interrupted at step 2/4" in cut.output and "--resume" in cut.output
    monkeypatch.setattr(pipeline, "optimise", real_optimise)
    resumed = _cli("animate", "--resume", tmp_path / "cut")
    assert resumed.exit_code == 0, resumed.output
    assert torch.equal(Animation.load(tmp_path / "cut" / "animation.npz").points,
                       Animation.load(tmp_path / "straight" / "animation.npz").points)


def test_missing_model_is_one_clear_line(tmp_path):
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf")}
    proc = subprocess.run(
        [sys.executable, "-m", "sketchmotion_cli", "animate", str(HORSE), "a horse", "--model", "someone/not-a-model",
         "--steps", "1", "--run-dir", str(tmp_path / "run")],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "loading" not in line]
    message = " ".join(lines)
    assert "someone/not-a-model" in message and "--model" in message
    assert "0/1" not in proc.stderr  # the step bar never started
    assert not (tmp_path / "run").exists()  # a failed load leaves no run folder behind


def test_offline_flag_fails_at_once_without_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    result = _cli("animate", HORSE, "a horse", "--model", "someone/not-a-model", "--offline", "--steps", "1",
                  "--run-dir", tmp_path / "run")
    assert result.exit_code == 2
    assert "someone/not-a-model" in result.output and "Traceback" not in result.output


def test_bad_inputs_exit_2(tmp_path, tiny_model):
    assert _cli("animate", tmp_path / "nope.svg", "x").exit_code == 2
    assert _cli("animate", HORSE).exit_code == 2  # no prompt, no target
    assert _cli("animate", HORSE, "x", "-o", tmp_path / "out.xyz", "--model", tiny_model).exit_code == 2
    assert _cli("animate", HORSE, "x", "--t-min", 500, "--t-max", 400).exit_code == 2


# ---------------------------------------------------------------- the loop itself, with stand-in guidance
def _line_sketch() -> Sketch:
    return Sketch.from_strokes([[[10, 30], [20, 30], [30, 30], [40, 30]], [[10, 40], [20, 45], [30, 45], [40, 40]]], canvas_size=64)


class _PullRight:
    """Moves ink to the right on the local pass only (the global pass returns an exact zero loss)."""

    def __init__(self, nan_at: int | None = None) -> None:
        self.nan_at = nan_at

    def __call__(self, frames, step, *, guidance_scale=None, generator=None):
        ramp = torch.linspace(1, 0, frames.shape[-1])
        loss = (frames * ramp).mean()
        if guidance_scale == 40.0:
            loss = loss * 0.0
        if self.nan_at is not None and step >= self.nan_at:
            loss = loss * float("nan")
        return GuidanceResult(loss, {"sds": float(loss.detach())})


def test_global_path_is_zeroed_between_passes():
    """LiveSketch never zeroes one optimiser; here a zero-loss global pass must leave the global path unchanged."""
    sketch = _line_sketch()
    model = build_motion_model("livesketch", sketch, 4)
    before = [p.detach().clone() for p in model.global_parameters()]
    config = OptimConfig(steps=2, num_frames=4, render_size=32, passes="two", constant_lr=True, lr_global=0.1)
    optimise(sketch, model, _PullRight(), [], config)
    after = list(model.global_parameters())
    assert all(torch.equal(a, b) for a, b in zip(before, after))
    assert all(p.grad is None for p in model.parameters())


def test_non_finite_loss_stops_and_keeps_last_checkpoint(tmp_path):
    sketch = _line_sketch()
    model = build_motion_model("field", sketch, 4)
    config = OptimConfig(steps=5, num_frames=4, render_size=32, checkpoint_every=1)
    with pytest.raises(NonFiniteLossError, match="step 2"):
        optimise(sketch, model, _PullRight(nan_at=2), [], config, run_dir=tmp_path)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert state["step"] == 2
    assert all(torch.isfinite(v).all() for v in state["model"].values())


def test_the_checkpoint_writer_copies_a_state_unless_it_is_the_last(tmp_path):
    """A periodic checkpoint is a snapshot (the run goes on updating the weights while it is
    written); the last one, of a state nothing updates again, is written without a copy."""
    import torch

    from sketchmotion.runs.folder import CheckpointWriter, load_checkpoint

    weights = torch.ones(4)
    state = {"step": 1, "model": {"w": weights}, "opt_local": {}, "opt_global": {}, "generator": torch.Generator().get_state(),
             "torch_rng": torch.get_rng_state(), "history": [], "refiner": None, "opt_refine": None, "config": None}
    with CheckpointWriter() as writer:
        writer.write(tmp_path / "periodic.pt", state)
        weights.add_(1.0)  # the optimisation's next update, while the file is being written
    assert torch.equal(load_checkpoint(tmp_path / "periodic.pt")["model"]["w"], torch.ones(4))
    from sketchmotion.runs import folder as folder_module

    copies = []
    original = folder_module.snapshot
    try:
        folder_module.snapshot = lambda value, copy=True: copies.append(copy) or original(value, copy)
        with CheckpointWriter() as writer:
            writer.write(tmp_path / "last.pt", state, last=True)
    finally:
        folder_module.snapshot = original
    assert copies and not any(copies) and torch.equal(load_checkpoint(tmp_path / "last.pt")["model"]["w"], torch.full((4,), 2.0))


def test_local_space_from_the_cli(tiny_model, tmp_path):
    """--local-space nonaffine is recorded in config.json and shapes the run's local offsets; a
    name it does not know is one line and exit 2, before anything is written."""
    wine = ROOT / "examples" / "wine_glass.svg"
    run = tmp_path / "run"
    result = _cli("animate", wine, "a wine glass", "--model", tiny_model, "--steps", "2", "--frames", "4", "--size", "64",
                  "--motion", "field", "--device", "cpu", "--local-space", "nonaffine", "--run-dir", run)
    assert result.exit_code == 0, result.output
    assert json.loads((run / "config.json").read_text())["motion"]["local_space"] == "nonaffine"
    bad = runner.invoke(app, ["animate", str(wine), "a wine glass", "--model", str(tiny_model), "--local-space", "rigid",
                              "--run-dir", str(tmp_path / "bad")])
    assert bad.exit_code == 2 and "local_space" in bad.output and "Traceback" not in bad.output, bad.output
    assert not (tmp_path / "bad").exists()
