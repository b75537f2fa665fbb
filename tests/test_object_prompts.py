"""A prompt per object: compositional SDS through the shipped toy prior (each object, rendered alone,
follows its own prompt; swapping the prompts swaps the directions), the CLI's ``--object``
checks, one text-encoder run per distinct prompt, and two objects moving apart recovered with the
full method once each object has its own affine and mesh."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.svg.objects import assign_objects
from sketchmotion_cli.app import app

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "kite_and_ball.svg"
runner = CliRunner()


def _object_dx(run_dir: Path) -> dict[str, float]:
    """Mean horizontal displacement (canvas px) of each object's points, first frame to last."""
    animation = Animation.load(run_dir / "animation.npz")
    sketch = assign_objects(animation.sketch, "groups")
    return {
        obj.id: float((animation.points[-1, sketch.point_object == index] - animation.points[0, sketch.point_object == index])[:, 0].mean())
        for index, obj in enumerate(sketch.objects)
    }


def _animate(tmp_path: Path, name: str, *options: str):
    run_dir = tmp_path / name
    done = runner.invoke(app, ["animate", str(SCENE), "--model", "toy", "--steps", "40", "--device", "cpu",
                               "--run-dir", str(run_dir), *options])
    return done, run_dir


@pytest.mark.slow  # two toy runs of a two-object scene (~35 s); the cheap per-object checks stay in the default run
def test_each_object_follows_its_own_prompt_and_swapping_swaps(tmp_path):
    done, run_dir = _animate(tmp_path, "apart", "--object", "kite=moving left", "--object", "ball=moving right")
    assert done.exit_code == 0, done.output
    config = json.loads((run_dir / "config.json").read_text())
    assert config["object_prompts"] == {"kite": "moving left", "ball": "moving right"}
    moved = _object_dx(run_dir)
    assert moved["kite"] < -3 and moved["ball"] > 3, moved
    history = json.loads((run_dir / "history.json").read_text())
    assert {"sds_kite", "sds_ball"} <= history[0].keys() and "sds" not in history[0]  # no scene prompt

    done, swapped_dir = _animate(tmp_path, "swapped", "--object", "kite=moving right", "--object", "ball=moving left")
    assert done.exit_code == 0, done.output
    swapped = _object_dx(swapped_dir)
    assert swapped["kite"] > 3 and swapped["ball"] < -3, swapped


@pytest.mark.parametrize(
    "options, message",
    [
        (["--object", "nope=moving left"], "kite, ball"),  # names the objects it has
        (["--object", "kite"], "ID=PROMPT"),
        (["--object", "kite=moving left"], "ball"),  # ball has no prompt and there is no scene prompt
        (["--object", "kite=a", "--object", "kite=b"], "twice"),
        (["--objects", "clusters", "--object", "kite=moving left"], "--objects"),
    ],
)
def test_bad_object_options_fail_in_one_line(tmp_path, options, message):
    done, run_dir = _animate(tmp_path, "bad", *options)
    assert done.exit_code == 2, done.output
    assert message in done.output and "Traceback" not in done.output
    assert not run_dir.exists()


def test_text_encoder_runs_once_per_distinct_prompt(monkeypatch):
    from sketchmotion.guidance import prior
    from sketchmotion.optim import GuidedView, RunConfig
    from sketchmotion.pipeline import build_guidance
    from sketchmotion.svg.reader import load_sketch

    monkeypatch.setenv("SKETCHMOTION_CACHE_DIR", "off")  # every prompt encoded here, none taken from the cache
    calls = []
    original = prior.encode_prompts  # the prior's text path calls it
    monkeypatch.setattr(prior, "encode_prompts", lambda *args, **kwargs: calls.append(args[2]) or original(*args, **kwargs))
    config = RunConfig().with_overrides({
        "sketch": str(SCENE), "prompt": "moving left", "model": "toy", "device": "cpu",
        "object_prompts": {"kite": "moving left", "ball": "moving right"},
    })
    sketch = assign_objects(load_sketch(SCENE), "groups")
    views = build_guidance(config, sketch, torch.device("cpu"), lambda message: None)
    assert [view.name for view in views] == [None, "kite", "ball"] and all(isinstance(v, GuidedView) for v in views)
    assert [prompts[1] for prompts in calls] == ["moving left", "moving right"]
    assert views[0].guidance is views[1].guidance  # the scene and the kite share one guidance
    kite = sketch.objects[0]
    assert set(views[1].segments.tolist()) == {s for s in range(sketch.num_segments) if int(sketch.segment_stroke[s]) in kite.strokes}


def test_two_objects_moving_apart_are_recovered_with_the_full_method(tmp_path):
    """Target-video recovery (the answer is known): the kite moves left, the ball right, 30 px apart
    at the end. With one object the mesh spanning both holds them together under ARAP; with a mesh
    and an affine per object the full method (``paper``) follows them (``bench/objects.py``)."""
    from sketchmotion.evaluation.recovery import rms_error
    from sketchmotion.optim import RunConfig
    from sketchmotion.pipeline import animate
    from sketchmotion.svg.reader import load_sketch

    sketch = assign_objects(load_sketch(SCENE, fit="viewbox"), "groups")
    time_ = torch.linspace(0.0, 1.0, 8)[:, None, None]
    direction = torch.where(sketch.point_object == 0, -1.0, 1.0)[None, :, None] * torch.tensor([1.0, 0.0])
    target = Animation(load_sketch(SCENE, fit="viewbox"), sketch.points[None] + 15.0 * direction * time_)
    target.save(tmp_path / "target.npz")
    errors = {}
    for objects in ("none", "groups"):
        config = RunConfig().with_overrides({
            "sketch": str(SCENE), "target": str(tmp_path / "target.npz"), "device": "cpu", "preset": "paper",
            "motion_kind": "field", "objects": objects, "fit": "viewbox", "optim.steps": 150, "optim.num_frames": 8,
            "optim.render_size": 128, "optim.checkpoint_every": 1000,
        })
        result = animate(config, run_dir=tmp_path / objects)
        errors[objects] = rms_error(result.animation.points, target.points)
    assert errors["groups"] < 0.5 < errors["none"], errors  # the bar: within 3 canvas px
