"""Do the toy judges judge? The measurements behind their tests and their README numbers.

All three go through the judges' own processors on :data:`~sketchmotion.evaluation.clip_metrics.EVAL_SIZE`
(224) px pictures, the path of ``sketchmotion eval``, and use the evaluation's own score functions:

* :func:`xclip_top1`: zero-shot over the whole vocabulary, the fraction of clips whose best prompt
  by :func:`~sketchmotion.evaluation.clip_metrics.text_to_video_alignments` is their own;
* :func:`clip_auc`: the AUC of the sketch-to-video consistency
  (:func:`~sketchmotion.evaluation.clip_metrics.sketch_to_video_consistency`'s number) of a still
  drawing with its own moved clip against the same still with other drawings' clips;
* :func:`distortion_curve`: the consistency of a still drawing with itself under a random smooth
  non-rigid distortion (:func:`smooth_distortion`) of growing size, a response CLIP was never
  trained for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import torch

from ..evaluation.clip_metrics import EVAL_SIZE, clip_image_embeddings, text_to_video_alignments
from ..toy_prior.data import SketchShape, place, render_clip
from ..toy_prior.vocabulary import MOTIONS, PROMPTS, Motion
from .data import JudgeClips, coverage_to_rgb, judge_clips

DISTORTION_WAVELENGTH = 64.0
"""Wavelength (canvas px) of :func:`smooth_distortion`'s random field: a quarter of the canvas."""


def roc_auc(positives: torch.Tensor, negatives: torch.Tensor) -> float:
    """The probability that a random positive scores above a random negative (ties count half):
    the area under the ROC curve (Mann-Whitney U / (n_pos n_neg)). ``(n,)`` and ``(m,)`` floats."""
    positives, negatives = positives.double().flatten(), negatives.double().flatten()
    if positives.numel() == 0 or negatives.numel() == 0:
        raise ValueError("the AUC needs at least one positive and one negative")
    greater = (positives[:, None] > negatives[None, :]).double().sum()
    ties = (positives[:, None] == negatives[None, :]).double().sum()
    return float((greater + 0.5 * ties) / (positives.numel() * negatives.numel()))


def smooth_distortion(points: torch.Tensor, amplitude: float, generator: torch.Generator, *,
                      wavelength: float = DISTORTION_WAVELENGTH, modes: int = 4) -> torch.Tensor:
    """``points (P, 2)`` canvas px displaced by a random smooth field, RMS displacement ``amplitude`` px.

    The field is a sum of ``modes`` plane waves per axis, ``cos(k . x + phi)`` with random
    directions, ``|k| = 2 pi / wavelength`` and random phases, scaled so that the root mean square
    of the displacement over the points is exactly ``amplitude``: a bend of the drawing that no
    similarity undoes, unlike any motion of the vocabulary.
    """
    if amplitude == 0:
        return points.clone()
    angle = 2 * math.pi * torch.rand(2, modes, generator=generator, dtype=torch.float64)
    phase = 2 * math.pi * torch.rand(2, modes, generator=generator, dtype=torch.float64)
    k = (2 * math.pi / wavelength) * torch.stack([angle.cos(), angle.sin()], -1)  # (2 axes, modes, 2)
    field = torch.cos(torch.einsum("amd,pd->apm", k, points.double()) + phase[:, None, :]).sum(-1).T  # (P, 2)
    field = field - field.mean(0)  # no net shift: a translation is not a distortion
    rms = field.pow(2).sum(-1).mean().sqrt().clamp_min(1e-12)
    return (points.double() + field * (amplitude / rms)).to(points.dtype)


def _rgb(coverage: torch.Tensor):
    return coverage_to_rgb(coverage).numpy()


def xclip_top1(model: Any, processor: Any, clips: JudgeClips, prompts: Sequence[str] = PROMPTS) -> tuple[float, torch.Tensor]:
    """``(top-1 accuracy, alignments (N, len(prompts)))`` of clips ``(N, K, H, W)`` uint8 whose
    ``labels`` index ``prompts``: each clip against every prompt, the best one its guess."""
    scores = torch.tensor([text_to_video_alignments(model, processor, list(prompts), _rgb(clip)) for clip in clips.coverage])
    return float((scores.argmax(1) == clips.labels).float().mean()), scores


@dataclass
class ConsistencyPairs:
    """Consistencies of still drawings with their own clips (``same (N,)``) and with other drawings'
    clips (``other (M,)``), and their AUC."""

    same: torch.Tensor
    other: torch.Tensor

    @property
    def auc(self) -> float:
        return roc_auc(self.same, self.other)


def clip_auc(model: Any, processor: Any, shapes: Sequence[SketchShape], *, clips_per_drawing: int, seed: int,
             motions: Sequence[Motion] | None = None, size: int = EVAL_SIZE) -> ConsistencyPairs:
    """Each drawing moved ``clips_per_drawing`` times by ``motions`` (default: the whole-drawing,
    rigid ones): the consistency of each clip's still frame 0 with its own clip (same) and with the
    clip of the same index of every other drawing (other). Clips of 8 frames (frame 0 the still drawing).

    The consistencies are :func:`~sketchmotion.evaluation.clip_metrics.sketch_to_video_consistency`'s
    (the mean over frames of the cosine of L2-normalised embeddings), from one embedding per picture.
    """
    motions = list(motions or [motion for motion in MOTIONS if motion.kind in ("translate", "rotate", "scale")])
    generator = torch.Generator().manual_seed(seed)
    made = [judge_clips([shape], clips_per_drawing, size=size, generator=generator, random_fraction=0.0, scene_fraction=0.0,
                        motions=motions, frame_counts=(8,)) for shape in shapes]
    coverage = torch.stack([clips.coverage for clips in made])  # (D, C, 8, H, W)
    embedded = clip_image_embeddings(model, processor, _rgb(coverage.flatten(0, 2)))
    embedded = embedded.view(*coverage.shape[:3], -1)  # (D, C, 8, E)
    # consistency[d, c, e]: still of drawing d's clip c against drawing e's clip c
    consistency = torch.einsum("dcx,ecfx->dcef", embedded[:, :, 0], embedded).mean(-1)
    same = consistency.diagonal(dim1=0, dim2=2).T  # (D, C): each still against its own clip
    other = consistency.permute(0, 2, 1)[~torch.eye(len(made), dtype=torch.bool)]  # (D (D-1), C)
    return ConsistencyPairs(same.flatten().float(), other.flatten().float())


def distortion_curve(model: Any, processor: Any, shapes: Sequence[SketchShape], amplitudes: Sequence[float], *,
                     draws: int, seed: int, size: int = EVAL_SIZE) -> torch.Tensor:
    """Mean consistency ``(len(amplitudes),)`` of each drawing's still picture with itself distorted by
    :func:`smooth_distortion` of each RMS amplitude (canvas px), over ``draws`` placements and fields
    per drawing: the same field scaled up along the curve. One picture per (drawing, draw,
    amplitude), scored as a one-frame video (the cosine of the two normalised embeddings)."""
    generator = torch.Generator().manual_seed(seed)
    pictures = []  # per (drawing, draw): the still, then one picture per amplitude
    for shape in shapes:
        for _ in range(draws):
            placed, _, widths = place(shape, generator)
            field_seed = int(torch.randint(2**31 - 1, (1,), generator=generator))
            bent = [smooth_distortion(placed, float(amplitude), torch.Generator().manual_seed(field_seed)) for amplitude in amplitudes]
            pictures.append(render_clip(torch.stack([placed, *bent]), shape.segments, widths, size))
    stack = torch.stack(pictures)  # (N, 1 + A, H, W)
    embedded = clip_image_embeddings(model, processor, _rgb(stack.flatten(0, 1))).view(*stack.shape[:2], -1)
    return torch.einsum("nx,nax->na", embedded[:, 0], embedded[:, 1:]).mean(0)
