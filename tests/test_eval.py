"""Evaluation: CLIP / X-CLIP scores on tiny random models, ``eval`` (one result, manifests, no weights), ``ablate``.

The tiny models are written with ``save_pretrained`` by :mod:`sketchmotion.testing` and loaded
through :mod:`sketchmotion.pretrained`, the path real weights take. Their scores mean nothing;
the tests check plumbing and the properties every model has (range, identity, frame order).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import torch
from sketchmotion_cli.app import app
from typer.testing import CliRunner

from sketchmotion.animation import Animation
from sketchmotion.errors import InputError
from sketchmotion.evaluation.clip_metrics import (
    EVAL_SIZE,
    eval_frames,
    sample_frame_indices,
    sketch_to_video_consistency,
    text_to_video_alignment,
)
from sketchmotion.evaluation.evaluate import aggregate, evaluate, read_manifest, render_animation_frames
from sketchmotion.pretrained import load_clip, load_xclip
from sketchmotion.svg.sketch import Sketch
from sketchmotion.testing import make_tiny_clip, make_tiny_text_to_video, make_tiny_xclip
from sketchmotion.toy_prior.vocabulary import PROMPTS

PROMPT = "a wave rolls to the right"
MOTION_KEYS = {"length_change", "swept_area", "arap_energy", "jitter", "motion_magnitude", "per_frame", "vocabulary"}
SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100" viewBox="0 0 100 100">'
    '<path d="M 10 {y} C 30 {y2} 60 {y2} 90 {y}" stroke="black" fill="none" stroke-width="4"/>'
    '<path d="M 20 80 L 50 60 L 80 80" stroke="black" fill="none" stroke-width="3"/></svg>'
)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("eval-models")
    clip_dir, xclip_dir = make_tiny_clip(folder / "clip"), make_tiny_xclip(folder / "xclip")
    return {"clip_dir": clip_dir, "xclip_dir": xclip_dir, "clip": load_clip(clip_dir, "cpu"), "xclip": load_xclip(xclip_dir, "cpu")}


def _sketch() -> Sketch:
    return Sketch.from_strokes(
        [[[40, 60], [90, 20], [160, 20], [210, 60]], [[50, 200], [100, 150], [150, 230], [200, 180]]], canvas_size=256
    )


def _moving(num_frames: int = 8, seed: int = 0) -> Animation:
    """A sketch moving a lot (so frames differ): a drift plus noise, canvas px."""
    sketch = _sketch()
    gen = torch.Generator().manual_seed(seed)
    drift = torch.linspace(0, 40, num_frames)[:, None, None] * torch.tensor([1.0, 0.3])
    points = sketch.points[None] + drift + 6 * torch.randn(num_frames, sketch.num_points, 2, generator=gen)
    return Animation(sketch, points, fps=8, metadata={"prompt": PROMPT, "preset": "paper"})


@pytest.fixture(scope="module")
def rendered():
    animation = _moving()
    return animation, render_animation_frames(animation), render_animation_frames(Animation.static(animation.sketch, 1))[0]


def test_frames_are_rendered_at_the_eval_size(rendered):
    animation, frames, sketch_image = rendered
    assert frames.shape == (animation.num_frames, EVAL_SIZE, EVAL_SIZE, 3) and frames.dtype == np.uint8
    assert sketch_image.shape == (EVAL_SIZE, EVAL_SIZE, 3)
    assert (frames[:, 0, 0] == 255).all() and frames.min() < 100  # white background, black ink
    wide = np.zeros((2, 50, 100, 3), dtype=np.uint8)  # letterboxed, not cropped
    boxed = eval_frames(wide)
    assert boxed.shape == (2, EVAL_SIZE, EVAL_SIZE, 3)
    assert (boxed[:, 0] == 255).all() and (boxed[:, EVAL_SIZE // 2] == 0).all()


def test_sample_frame_indices_are_uniform():
    assert sample_frame_indices(24) == [1, 4, 7, 10, 13, 16, 19, 22]
    assert sample_frame_indices(8) == list(range(8))
    assert sample_frame_indices(4) == [0, 0, 1, 1, 2, 2, 3, 3]
    with pytest.raises(InputError):
        sample_frame_indices(0)


def test_scores_are_finite_cosines_in_range(models, rendered):
    _, frames, sketch_image = rendered
    consistency = sketch_to_video_consistency(*models["clip"], sketch_image, frames)
    alignment = text_to_video_alignment(*models["xclip"], PROMPT, frames)
    for value in (consistency, alignment):
        assert math.isfinite(value) and -1.0 <= value <= 1.0
    # exactly what the docstrings say: normalised CLIP image embeddings, X-CLIP's logits / logit scale
    model, processor = models["clip"]
    with torch.no_grad():
        features = model.get_image_features(**processor(images=[sketch_image, *frames], return_tensors="pt")).pooler_output
    features = torch.nn.functional.normalize(features.double(), dim=-1)
    assert consistency == pytest.approx(float((features[1:] @ features[0]).mean()), abs=1e-6)
    model, processor = models["xclip"]
    assert processor.image_processor.image_mean == pytest.approx([0.485, 0.456, 0.406])  # X-CLIP's, not CLIP's
    inputs = processor(text=[PROMPT], videos=[list(frames)], return_tensors="pt", padding=True)
    with torch.no_grad():
        out = model(**inputs)
    assert alignment == pytest.approx(float(out.logits_per_video[0, 0] / model.logit_scale.exp()), abs=1e-5)


def test_identical_video_scores_consistency_one(models, rendered):
    _, _, sketch_image = rendered
    video = np.stack([sketch_image] * 5)
    assert sketch_to_video_consistency(*models["clip"], sketch_image, video) == pytest.approx(1.0, abs=1e-5)
    _, frames, _ = rendered
    assert sketch_to_video_consistency(*models["clip"], sketch_image, frames) < 1.0 - 1e-5  # a moving one does not


def test_consistency_ignores_frame_order_alignment_does_not(models, rendered):
    _, frames, sketch_image = rendered
    shuffled = frames[[3, 0, 7, 5, 1, 6, 2, 4]]
    forward = sketch_to_video_consistency(*models["clip"], sketch_image, frames)
    assert sketch_to_video_consistency(*models["clip"], sketch_image, shuffled) == pytest.approx(forward, abs=1e-9)
    assert sketch_to_video_consistency(*models["clip"], sketch_image, frames[::-1]) == pytest.approx(forward, abs=1e-9)
    # X-CLIP's temporal transformer has a position embedding per frame slot: order matters
    aligned = text_to_video_alignment(*models["xclip"], PROMPT, frames)
    assert text_to_video_alignment(*models["xclip"], PROMPT, frames) == aligned  # deterministic
    assert abs(text_to_video_alignment(*models["xclip"], PROMPT, frames[::-1]) - aligned) > 1e-6
    # ... but only the 8 sampled frames count: 24 frames -> 1, 4, ..., 22; frame 0 is never seen
    long_video = np.repeat(frames, 3, axis=0)
    base = text_to_video_alignment(*models["xclip"], PROMPT, long_video)
    unseen, seen = long_video.copy(), long_video.copy()
    unseen[0], seen[1] = 0, 0
    assert text_to_video_alignment(*models["xclip"], PROMPT, unseen) == pytest.approx(base, abs=1e-9)
    assert abs(text_to_video_alignment(*models["xclip"], PROMPT, seen) - base) > 1e-6


def test_evaluate_a_static_animation(tmp_path, models):
    path = Animation(_sketch(), _sketch().points[None].repeat(6, 1, 1), metadata={"prompt": PROMPT}).save(tmp_path / "still.npz")
    result = evaluate(path, clip_model=models["clip_dir"], xclip_model=models["xclip_dir"], device="cpu")
    assert result["sketch_to_video_consistency"] == pytest.approx(1.0, abs=1e-5)
    assert result["motion"]["motion_magnitude"] == 0.0 and result["skipped"] == {}
    assert result["prompt"] == PROMPT and result["frames"]["count"] == 6
    assert result["models"]["clip"]["model"] == str(models["clip_dir"]) and result["models"]["versions"]["transformers"]


def test_aggregate_on_hand_made_numbers():
    rows = [
        {"method": "ours", "sketch_to_video_consistency": 0.8, "text_to_video_alignment": 0.1, "motion": {"jitter": 1.0}},
        {"method": "ours", "sketch_to_video_consistency": 0.9, "text_to_video_alignment": None, "motion": {"jitter": 3.0}},
        {"method": "base", "sketch_to_video_consistency": 0.5, "text_to_video_alignment": 0.2, "motion": None},
        {"method": "base", "sketch_to_video_consistency": 0.7, "text_to_video_alignment": 0.4, "motion": None},
        {"method": "base", "sketch_to_video_consistency": 0.0, "error": "loss became nan"},
    ]
    table = aggregate(rows, order=["base", "ours"])
    assert list(table) == ["base", "ours"]
    assert table["ours"]["count"] == 2 and table["base"]["count"] == 3
    # two runs: the bootstrap's resampled means are 0.8, 0.85, 0.9 (1/4, 1/2, 1/4): the 95 % interval is the runs' range
    assert table["ours"]["sketch_to_video_consistency"] == pytest.approx(
        {"mean": 0.85, "std": 0.05, "ci_low": 0.8, "ci_high": 0.9, "n": 2})
    assert table["ours"]["text_to_video_alignment"] == pytest.approx(
        {"mean": 0.1, "std": 0.0, "ci_low": 0.1, "ci_high": 0.1, "n": 1})  # one run: no spread known
    assert table["ours"]["jitter"] == pytest.approx({"mean": 2.0, "std": 1.0, "ci_low": 1.0, "ci_high": 3.0, "n": 2})
    assert table["base"]["sketch_to_video_consistency"] == pytest.approx(  # error row left out
        {"mean": 0.6, "std": 0.1, "ci_low": 0.5, "ci_high": 0.7, "n": 2})
    assert table["base"]["text_to_video_alignment"] == pytest.approx({"mean": 0.3, "std": 0.1, "ci_low": 0.2, "ci_high": 0.4, "n": 2})
    assert table["base"]["jitter"] == {"mean": None, "std": None, "ci_low": None, "ci_high": None, "n": 0}


def test_read_manifest_resolves_paths_and_names_bad_lines(tmp_path):
    (tmp_path / "a.svg").write_text(SVG.format(y=30, y2=10))
    (tmp_path / "sub").mkdir()
    manifest = tmp_path / "sub" / "m.jsonl"
    manifest.write_text('# comment\n{"sketch": "../a.svg", "prompt": "p", "method": "x"}\n\n')
    [entry] = read_manifest(manifest, require=("sketch",))
    assert entry.sketch == tmp_path / "sub" / ".." / "a.svg" and entry.method == "x" and entry.line == 2
    mapping = tmp_path / "prompts.json"
    mapping.write_text(json.dumps({"a.svg": "a prompt"}))
    assert read_manifest(mapping, require=("sketch", "prompt"))[0].prompt == "a prompt"
    manifest.write_text('{"sketch": "../a.svg"}\n{"result": "missing.npz"}\n')
    with pytest.raises(InputError, match=r"m.jsonl:2: result not found"):
        read_manifest(manifest, require=())
    manifest.write_text("{not json\n")
    with pytest.raises(InputError, match=r"m.jsonl:1: not a JSON line"):
        read_manifest(manifest)


def _run(*args: str):
    return CliRunner().invoke(app, list(args), env={"COLUMNS": "200"})  # the whole table on one line per row


def _one_error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    return lines[0]


@pytest.fixture
def run_folder(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    _moving().save(folder / "animation.npz")
    (folder / "config.json").write_text(json.dumps({"sketch": "in.svg", "prompt": PROMPT, "preset": "paper"}))
    return folder


def test_eval_json_has_every_number_and_the_models(tmp_path, models, run_folder):
    out = tmp_path / "scores.json"
    result = _run("eval", str(run_folder), "--json", str(out), "--clip-model", str(models["clip_dir"]),
                  "--xclip-model", str(models["xclip_dir"]), "--device", "cpu")
    assert result.exit_code == 0, result.output
    assert "Sketch-to-video consistency" in result.stdout and "Jitter" in result.stdout
    data = json.loads(out.read_text())
    assert {"sketch_to_video_consistency", "text_to_video_alignment", "motion", "models", "skipped"} <= set(data)
    assert -1 <= data["sketch_to_video_consistency"] <= 1 and -1 <= data["text_to_video_alignment"] <= 1
    assert set(data["motion"]) == MOTION_KEYS and data["skipped"] == {} and data["prompt"] == PROMPT
    assert data["models"]["clip"]["model"] == str(models["clip_dir"]) and data["models"]["xclip"]["loaded"]
    assert data["models"]["versions"]["torch"] == torch.__version__


def test_eval_without_weights_still_reports_motion(tmp_path, monkeypatch, run_folder):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    out = tmp_path / "scores.json"
    result = _run("eval", str(run_folder), "--json", str(out), "--clip-model", "nobody/no-such-clip",
                  "--xclip-model", "nobody/no-such-xclip", "--device", "cpu")
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["sketch_to_video_consistency"] is None and data["text_to_video_alignment"] is None
    assert "not available offline" in data["skipped"]["text_to_video_alignment"]
    assert "nobody/no-such-clip" in data["skipped"]["sketch_to_video_consistency"]
    assert set(data["motion"]) == MOTION_KEYS and data["motion"]["motion_magnitude"] > 0
    vocabulary = data["motion"]["vocabulary"]  # the model-free judge's reading (issue 27)
    assert set(vocabulary["scores"]) == set(PROMPTS) and vocabulary["best"] in PROMPTS
    assert vocabulary["scores"][vocabulary["best"]] == max(vocabulary["scores"].values())
    assert data["models"]["xclip"] == {**data["models"]["xclip"], "model": "nobody/no-such-xclip", "loaded": False}
    assert "skipped" in result.stdout


def test_eval_of_a_video_and_bad_inputs(tmp_path, models):
    from sketchmotion.writers import write_outputs

    sketch_path = tmp_path / "in.svg"
    sketch_path.write_text(SVG.format(y=30, y2=10))
    gif = write_outputs(_moving(), [tmp_path / "clip.gif"], size=96)[0]
    assert "--sketch and --prompt" in _one_error_line(_run("eval", str(gif)))
    assert _run("eval", str(gif), "--sketch", str(sketch_path)).exit_code == 2
    assert "not found" in _one_error_line(_run("eval", str(tmp_path / "nothing.npz")))
    assert "not both" in _one_error_line(_run("eval", str(gif), "--manifest", str(sketch_path)))
    assert _run("eval").exit_code == 2
    out = tmp_path / "video.json"
    result = _run("eval", str(gif), "--sketch", str(sketch_path), "--prompt", PROMPT, "--json", str(out),
                  "--clip-model", str(models["clip_dir"]), "--xclip-model", str(models["xclip_dir"]), "--device", "cpu")
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["motion"] is None and "control points" in data["skipped"]["motion"]
    assert -1 <= data["sketch_to_video_consistency"] <= 1 and data["frames"]["count"] == 8


def test_eval_manifest_aggregates_per_method(tmp_path, models):
    for index, name in enumerate(("a", "b", "c")):
        _moving(seed=index).save(tmp_path / f"{name}.npz")
    manifest = tmp_path / "runs.jsonl"
    manifest.write_text("".join(json.dumps({"result": f"{name}.npz", "method": method}) + "\n"
                                for name, method in (("a", "ours"), ("b", "ours"), ("c", "base"))))
    out = tmp_path / "table.json"
    result = _run("eval", "--manifest", str(manifest), "--json", str(out), "--clip-model", str(models["clip_dir"]),
                  "--xclip-model", str(models["xclip_dir"]), "--device", "cpu")
    assert result.exit_code == 0, result.output
    assert "ours" in result.stdout and "base" in result.stdout and "±" in result.stdout
    data = json.loads(out.read_text())
    assert list(data["methods"]) == ["ours", "base"] and len(data["runs"]) == 3
    ours = [run["text_to_video_alignment"] for run in data["runs"] if run["method"] == "ours"]
    assert data["methods"]["ours"]["text_to_video_alignment"]["mean"] == pytest.approx(np.mean(ours))
    assert data["methods"]["ours"]["text_to_video_alignment"]["std"] == pytest.approx(np.std(ours))
    assert data["methods"]["base"]["jitter"]["std"] == 0.0 and data["methods"]["base"]["count"] == 1


def test_ablate_end_to_end_and_resumable(tmp_path, models, monkeypatch):
    from sketchmotion.ablation import AblationSettings, RunStatus, read_manifest as read, run_config, run_state
    from sketchmotion import pretrained

    loads = []
    real_load = pretrained.load_text_to_video
    monkeypatch.setattr(pretrained, "load_text_to_video", lambda *a, **k: loads.append(a) or real_load(*a, **k))

    t2v = make_tiny_text_to_video(tmp_path / "t2v")
    for name, y in (("arc", 30), ("wave", 50)):
        (tmp_path / f"{name}.svg").write_text(SVG.format(y=y, y2=y - 20))
    manifest = tmp_path / "sketches.jsonl"
    manifest.write_text(json.dumps({"sketch": "arc.svg", "prompt": "an arc bends"}) + "\n"
                        + json.dumps({"sketch": "wave.svg", "prompt": "a wave rolls"}) + "\n")
    out = tmp_path / "ablation"
    args = ["ablate", str(manifest), "--out", str(out), "--presets", "livesketch,paper", "--steps", "1", "--frames", "4",
            "--size", "32", "--model", str(t2v), "--device", "cpu", "--clip-model", str(models["clip_dir"]),
            "--xclip-model", str(models["xclip_dir"])]
    first = _run(*args)
    assert first.exit_code == 0, first.output
    assert "livesketch" in first.stdout and "paper" in first.stdout and "4 animated" in first.stdout
    assert len(loads) == 1  # one model load for the 4 runs (2 prompts: the text encoder is kept)
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert [(row["method"], row["name"], row["status"], row["mode"]) for row in rows] == [
        ("livesketch", "arc", "done", "animated"), ("livesketch", "wave", "done", "animated"),
        ("paper", "arc", "done", "animated"), ("paper", "wave", "done", "animated"),
    ]
    for row in rows:
        assert -1 <= row["sketch_to_video_consistency"] <= 1 and set(row["motion"]) == MOTION_KEYS
        assert (out / row["result"] / "animation.npz").is_file()
    stamps = {row["result"]: os.stat(out / row["result"] / "animation.npz").st_mtime_ns for row in rows}

    second = _run(*args)
    assert second.exit_code == 0, second.output
    assert "0 animated, 0 resumed, 4 finished earlier" in second.stdout
    assert all(os.stat(out / r / "animation.npz").st_mtime_ns == t for r, t in stamps.items())
    again = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert [row["sketch_to_video_consistency"] for row in again] == [row["sketch_to_video_consistency"] for row in rows]

    # an interrupted run (checkpoint, no animation) is resumed; another configuration starts over
    (out / "paper" / "wave" / "animation.npz").unlink()
    third = _run(*args)
    assert third.exit_code == 0, third.output
    assert "0 animated, 1 resumed, 3 finished earlier" in third.stdout
    entry = read(manifest, require=("sketch",))[0]
    same = run_config(entry, "paper", AblationSettings(steps=1, num_frames=4, render_size=32, model=str(t2v), device="cpu"))
    assert run_state(out / "paper" / "arc", same) is RunStatus.SKIPPED
    same.optim.steps = 2
    assert run_state(out / "paper" / "arc", same) is RunStatus.ANIMATED
    # the optimiser and the fit are part of a run's identity
    other = run_config(entry, "paper", AblationSettings(steps=1, num_frames=4, render_size=32, model=str(t2v), device="cpu",
                                                        optimizer="tensorwise-adam", fit="viewbox"))
    assert other.optim.optimizer == "tensorwise-adam" and other.fit == "viewbox"
    assert run_state(out / "paper" / "arc", other) is RunStatus.ANIMATED
    # results.jsonl is itself an eval manifest
    table = _run("eval", "--manifest", str(out / "results.jsonl"), "--clip-model", str(models["clip_dir"]),
                 "--xclip-model", str(models["xclip_dir"]), "--device", "cpu")
    assert table.exit_code == 0, table.output
    assert "livesketch" in table.stdout and "4 results" in table.stdout


def test_ablate_bad_input_is_one_red_line(tmp_path):
    manifest = tmp_path / "m.jsonl"
    (tmp_path / "a.svg").write_text(SVG.format(y=30, y2=10))
    manifest.write_text(json.dumps({"sketch": "a.svg", "prompt": "p"}) + "\n")
    assert "unknown preset" in _one_error_line(_run("ablate", str(manifest), "--out", str(tmp_path / "o"), "--presets", "paper,bogus"))
    manifest.write_text(json.dumps({"sketch": "a.svg"}) + "\n")
    assert "missing prompt" in _one_error_line(_run("ablate", str(manifest), "--out", str(tmp_path / "o")))
    manifest.write_text(json.dumps({"sketch": "a.svg", "prompt": "p"}) + "\n" + json.dumps({"sketch": "./a.svg", "prompt": "q"}) + "\n")
    assert "both make runs named" in _one_error_line(_run("ablate", str(manifest), "--out", str(tmp_path / "o")))
