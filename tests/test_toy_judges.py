"""The shipped toy judges judge: the toy X-CLIP reads the vocabulary's motions of held-out drawings, the toy CLIP tells
a drawing from another whatever the vocabulary does to it, and its consistency falls as a random non-rigid
distortion grows (measured: nothing in its training asked for it). Loaded by name, as ``--clip-model toy`` does,
and scored through their processors on 224 px pictures, the path of ``sketchmotion eval``."""

from __future__ import annotations

import json

import pytest
import torch
from sketchmotion_cli.app import app
from typer.testing import CliRunner

from sketchmotion.animation import Animation
from sketchmotion.batch import BatchSettings
from sketchmotion.evaluation.clip_metrics import EVAL_SIZE
from sketchmotion.pretrained import (
    DEFAULT_CLIP,
    DEFAULT_XCLIP,
    TOY_CLIP_DIR,
    TOY_MODEL_DIR,
    TOY_XCLIP_DIR,
    load_eval_model,
    resolve_model_source,
)
from sketchmotion.svg.reader import load_sketch
from sketchmotion.toy_judges.check import clip_auc, distortion_curve, xclip_top1
from sketchmotion.toy_judges.data import judge_clips
from sketchmotion.toy_judges.models import IMAGENET_MEAN, JUDGE_SIZE
from sketchmotion.toy_prior.data import load_shapes
from sketchmotion.toy_prior.vocabulary import MOTIONS, PROMPTS

from conftest import EXAMPLES, SHARED

SEED = 2026
"""Held-out clips' seed (the judges trained from seeds 11 and 12, on other drawings)."""


@pytest.fixture(scope="module")
def judges():
    return {kind: load_eval_model(kind, "toy", "cpu") for kind in ("clip", "xclip")}


@pytest.fixture(scope="module")
def held_out():
    folders = [EXAMPLES] + sorted(p for p in (SHARED / "sketches").glob("*") if p.is_dir())
    return load_shapes(folders, held_out=True)


def test_toy_names_the_shipped_judges_in_the_real_layouts(judges):
    assert resolve_model_source("toy", layout="clip").path == TOY_CLIP_DIR
    assert resolve_model_source("toy", layout="xclip").path == TOY_XCLIP_DIR
    assert resolve_model_source("toy").path == TOY_MODEL_DIR  # the prior is still the prior
    size = sum(f.stat().st_size for folder in (TOY_CLIP_DIR, TOY_XCLIP_DIR) for f in folder.iterdir())
    assert size < 10 * 2**20
    clip, xclip = judges["clip"], judges["xclip"]
    assert type(clip.model).__name__ == "CLIPModel" and type(xclip.model).__name__ == "XCLIPModel"
    assert clip.model.config.vision_config.image_size == xclip.model.config.vision_config.image_size == JUDGE_SIZE
    assert xclip.model.config.vision_config.num_frames == 8
    assert list(xclip.processor.image_processor.image_mean) == pytest.approx(IMAGENET_MEAN)
    for loaded in (clip, xclip):
        record = json.loads((loaded.source.path / "sketchmotion.json").read_text())
        assert record["vocabulary"] == list(PROMPTS) and record["held_out"]
        assert loaded.processor.image_processor.crop_size["height"] == JUDGE_SIZE
    # ablate / batch --model toy pick them; a real prior keeps the paper's
    assert (BatchSettings(model="toy").clip_model, BatchSettings(model="toy").xclip_model) == ("toy", "toy")
    assert (BatchSettings().clip_model, BatchSettings().xclip_model) == (DEFAULT_CLIP, DEFAULT_XCLIP)
    assert BatchSettings(model="toy", clip_model="my/clip").clip_model == "my/clip"


def test_toy_xclip_ranks_the_prompted_motion_first_on_held_out_drawings(judges, held_out):
    clips = judge_clips(held_out, 4 * len(MOTIONS), size=EVAL_SIZE, generator=torch.Generator().manual_seed(SEED),
                        random_fraction=0.0, scene_fraction=0.0)
    accuracy, scores = xclip_top1(judges["xclip"].model, judges["xclip"].processor, clips)
    assert scores.shape == (len(clips), len(PROMPTS))
    assert accuracy >= 0.9, f"zero-shot top-1 {accuracy:.2f} over {len(PROMPTS)} prompts"


def test_toy_clip_tells_a_drawing_from_another_under_rigid_motion(judges, held_out):
    pairs = clip_auc(judges["clip"].model, judges["clip"].processor, held_out, clips_per_drawing=3, seed=SEED)
    assert len(pairs.same) == 3 * len(held_out) and len(pairs.other) == 3 * len(held_out) * (len(held_out) - 1)
    assert pairs.auc >= 0.95, f"AUC {pairs.auc:.3f}"


def test_toy_clip_consistency_falls_as_a_random_distortion_grows(judges, held_out):
    amplitudes = (0.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # RMS px of the 256 canvas
    curve = distortion_curve(judges["clip"].model, judges["clip"].processor, held_out, amplitudes, draws=2, seed=SEED)
    assert curve[0] == pytest.approx(1.0, abs=1e-6)
    assert (curve[1:] < curve[:-1]).all(), f"not monotonic: {curve.tolist()}"


def test_eval_with_the_toy_judges_reads_the_motion_and_records_the_judges(tmp_path):
    sketch = load_sketch(EXAMPLES / "horse.svg")
    shift = torch.linspace(0.0, 70.0, 8)[:, None, None] * torch.tensor([1.0, 0.0])
    path = Animation(sketch, sketch.points[None] + shift, metadata={"prompt": "moving right"}).save(tmp_path / "right.npz")
    runner = CliRunner()
    scores = {}
    for prompt in ("moving right", "moving left"):
        out = tmp_path / f"{prompt}.json"
        result = runner.invoke(app, ["eval", str(path), "--prompt", prompt, "--clip-model", "toy", "--xclip-model", "toy",
                                     "--device", "cpu", "--json", str(out)])
        assert result.exit_code == 0, result.output
        data = json.loads(out.read_text())
        assert data["skipped"] == {} and 0.0 < data["sketch_to_video_consistency"] <= 1.0
        scores[prompt] = data["text_to_video_alignment"]
        for kind, folder in (("clip", TOY_CLIP_DIR), ("xclip", TOY_XCLIP_DIR)):
            assert data["models"][kind]["model"] == "toy" and data["models"][kind]["path"] == str(folder)
    assert scores["moving right"] > scores["moving left"]


@pytest.mark.slow  # two toy runs of one step and their evaluations: ~45 s on a loaded 2-core machine
def test_ablate_with_the_toy_prior_is_scored_by_the_toy_judges(tmp_path):
    manifest = tmp_path / "runs.jsonl"
    manifest.write_text(json.dumps({"sketch": str(EXAMPLES / "horse.svg"), "prompt": "swaying"}) + "\n")
    out = tmp_path / "ablation"
    result = CliRunner().invoke(app, ["ablate", str(manifest), "--presets", "livesketch,paper", "--model", "toy",
                                      "--steps", "1", "--device", "cpu", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "95 % bootstrap interval" in result.stdout and "±" in result.stdout
    for preset in ("livesketch", "paper"):
        cached = json.loads((out / preset / "horse" / "eval.json").read_text())
        assert cached["evaluation"]["skipped"] == {}
        assert cached["request"]["models"] == {"clip": ["toy", None], "xclip": ["toy", None]}
