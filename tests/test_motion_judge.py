"""The model-free motion judge: each detector accepts synthetic clips of its own motion and rejects
every other motion of the vocabulary (a confusion matrix over drawings of every style)."""

from pathlib import Path

import pytest
import torch

from sketchmotion.errors import InputError
from sketchmotion.evaluation.motion_judge import judge_motion
from sketchmotion.toy_prior.data import (HELD_OUT_NAMES, load_shapes, motion_clip, place, random_sketch, sample_amount,
                                         scene_of)
from sketchmotion.toy_prior.vocabulary import MOTIONS, PROMPTS

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT.parent / "shared" / "sketches"


def _drawings():
    """Held-out drawings of every style present (examples/ always; the icon sets when ../shared is here),
    a random drawing and a scene of two."""
    folders = [ROOT / "examples"] + [CORPUS / name for name in ("heroicons-outline", "bootstrap-icons") if (CORPUS / name).is_dir()]
    shapes = load_shapes(folders, held_out=True)
    generator = torch.Generator().manual_seed(11)
    shapes.append(random_sketch(generator))
    shapes.append(scene_of([shapes[0], random_sketch(generator)], generator))
    return shapes


def confusion(num_frames: int, repeats: int, noise: float, seed: int = 0):
    """``(best (M, M), accepted (M, M))`` counts: rows the true motion, columns the prompt read."""
    generator = torch.Generator().manual_seed(seed)
    count = len(MOTIONS)
    best, accepted = torch.zeros(count, count, dtype=torch.long), torch.zeros(count, count, dtype=torch.long)
    for shape in _drawings():
        for row, motion in enumerate(MOTIONS):
            for _ in range(repeats):
                placed, _, _ = place(shape, generator)
                clip = motion_clip(motion, placed[None], sample_amount(motion, 1, generator), num_frames)[0]
                clip[1:] += noise * torch.randn(clip[1:].shape, generator=generator)
                verdict = judge_motion(clip)
                best[row, PROMPTS.index(verdict["best"])] += 1
                accepted[row] += torch.tensor([verdict["scores"][p] >= 1.0 for p in PROMPTS])
    return best, accepted


def test_each_detector_accepts_its_own_motion_and_rejects_every_other():
    best, accepted = confusion(num_frames=8, repeats=2, noise=1.0)
    runs = best.sum(dim=1, keepdim=True).float()
    rate = accepted.float() / runs
    print("\naccepted (rows: true motion; columns: " + ", ".join(PROMPTS) + ")\n" + str((rate * 100).round().int()))
    assert (best.diagonal().float() / runs[:, 0] >= 0.95).all(), best
    assert (rate.diagonal() >= 0.95).all(), rate
    assert (rate - torch.diag(rate.diagonal()) <= 0.05).all(), rate


def test_still_and_tiny_motions_are_accepted_by_no_detector():
    horse = load_shapes([ROOT / "examples"], held_out=True)[0]
    still = horse.points[None].repeat(8, 1, 1)
    assert all(score < 1.0 for score in judge_motion(still)["scores"].values())
    nudged = still.clone()
    nudged[1:, :, 0] -= torch.linspace(0, 5, 8)[1:, None]  # 5 px of a 256 canvas: under the 10 % threshold
    assert all(score < 1.0 for score in judge_motion(nudged)["scores"].values())


def test_thresholds_follow_the_canvas_size():
    horse = load_shapes([ROOT / "examples"], held_out=True)[0]
    clip = motion_clip(MOTIONS[0], horse.points[None], torch.tensor([40.0]), 8)[0]  # 40 px left
    assert judge_motion(clip, canvas_size=256)["scores"]["moving left"] >= 1.0
    assert judge_motion(clip, canvas_size=512)["scores"]["moving left"] < 1.0


def test_bad_points_are_an_input_error():
    with pytest.raises(InputError):
        judge_motion(torch.zeros(1, 5, 2))
    with pytest.raises(InputError):
        judge_motion(torch.zeros(4, 5))


def test_held_out_names_are_kept_out_of_training():
    training = load_shapes([ROOT / "examples"])
    assert training and not {shape.name for shape in training} & HELD_OUT_NAMES
