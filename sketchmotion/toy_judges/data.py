"""Clips for the toy judges: the toy prior's synthetic world, seen as the evaluation sees a run.

A judged clip is made as the toy prior's training clips are (:mod:`sketchmotion.toy_prior.data`:
a drawing placed on the 256 canvas and moved by one motion of the vocabulary), from a run length
``F`` drawn from :data:`SOURCE_FRAME_COUNTS`, and only the frames the evaluation would give the
judge are drawn: X-CLIP's :data:`~sketchmotion.evaluation.clip_metrics.XCLIP_FRAMES` frames picked
by :func:`~sketchmotion.evaluation.clip_metrics.sample_frame_indices`. So the judges learn the
vocabulary's motions at any run length, with the frame-0 still drawing in the sample or not.

Every clip records the drawing it shows (:attr:`JudgeClips.drawings`): CLIP's contrastive loss
needs to know which frames are of one drawing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from ..evaluation.clip_metrics import XCLIP_FRAMES, sample_frame_indices
from ..toy_prior.data import CANVAS, SCENE_FRACTION, SketchShape, clip_points, random_sketch, render_clip, scene_of
from ..toy_prior.vocabulary import MOTIONS, Motion

SOURCE_FRAME_COUNTS = (8, 12, 16, 24)
"""Run lengths (frames) a judged clip is sampled from: the toy's native 8 and the lengths users ask for."""


@dataclass
class JudgeClips:
    """Judged clips: ``coverage (N, K, H, W)`` uint8 ink 0-255 (K = :data:`XCLIP_FRAMES` frames),
    ``labels (N,)`` long (motion index into the motions they were made with) and ``drawings (N,)``
    long (index into the drawings they were made from; ``-1 - n`` for the n-th clip's random drawing
    or scene, so that no two of them share an id)."""

    coverage: torch.Tensor
    labels: torch.Tensor
    drawings: torch.Tensor

    def __len__(self) -> int:
        return int(self.labels.shape[0])


def clip_frames(shape: SketchShape, motion: Motion, generator: torch.Generator, *, size: int,
                frame_counts: Sequence[int] = SOURCE_FRAME_COUNTS, frames: int = XCLIP_FRAMES,
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One clip of ``shape`` moved by ``motion``, as the judge sees it.

    Returns ``(coverage (frames, size, size) float in [0, 1], points (frames, P, 2) canvas px,
    widths (S,) px)``: the run length drawn from ``frame_counts``, then its ``frames`` evaluation frames.
    """
    num_frames = int(frame_counts[int(torch.randint(len(frame_counts), (1,), generator=generator))])
    points, widths = clip_points(shape, motion, num_frames, generator)
    points = points[sample_frame_indices(num_frames, frames)]
    return render_clip(points, shape.segments, widths, size), points, widths


def judge_clips(
    shapes: Sequence[SketchShape],
    count: int,
    *,
    size: int,
    generator: torch.Generator,
    random_fraction: float = 0.3,
    scene_fraction: float = SCENE_FRACTION,
    motions: Sequence[Motion] = MOTIONS,
    frame_counts: Sequence[int] = SOURCE_FRAME_COUNTS,
) -> JudgeClips:
    """``count`` judged clips, motion classes balanced, at ``size`` px (see the module docstring).

    The drawings are chosen as the toy prior's clips choose them
    (:func:`~sketchmotion.toy_prior.data.make_clips`): a scene of 2-3 drawings side by side with
    probability ``scene_fraction``; else a random drawing with probability ``random_fraction``
    (always when ``shapes`` is empty); else one of ``shapes``, its style drawn uniformly first.
    A scene or a random drawing is a drawing of its own (a new id). Runs on the caller's torch
    threads (one is fastest for the rasterizer's small calls).
    """
    coverage = torch.empty(count, XCLIP_FRAMES, size, size, dtype=torch.uint8)
    labels = (torch.arange(count) % len(motions))[torch.randperm(count, generator=generator)]
    drawings = torch.empty(count, dtype=torch.long)
    styles = sorted({shape.style for shape in shapes})
    by_style = [[index for index, shape in enumerate(shapes) if shape.style == style] for style in styles]

    def one() -> tuple[SketchShape, int | None]:
        if not shapes or float(torch.rand(1, generator=generator)) < random_fraction:
            return random_sketch(generator), None
        pool = by_style[int(torch.randint(len(by_style), (1,), generator=generator))]
        index = pool[int(torch.randint(len(pool), (1,), generator=generator))]
        return shapes[index], index

    for clip_idx in range(count):
        if float(torch.rand(1, generator=generator)) < scene_fraction:
            parts = [one()[0] for _ in range(int(torch.randint(2, 4, (1,), generator=generator)))]
            shape, drawing = scene_of(parts, generator), None
        else:
            shape, drawing = one()
        drawings[clip_idx] = -1 - clip_idx if drawing is None else drawing
        ink, _, _ = clip_frames(shape, motions[int(labels[clip_idx])], generator, size=size, frame_counts=frame_counts)
        coverage[clip_idx] = (ink * 255).round().to(torch.uint8)
    return JudgeClips(coverage, labels, drawings)


def coverage_to_rgb(coverage: torch.Tensor) -> torch.Tensor:
    """``(..., H, W)`` ink (uint8 0-255 or float in [0, 1]) -> ``(..., H, W, 3)`` uint8 RGB, black ink
    over white: the pictures the evaluation hands the processors."""
    if coverage.dtype == torch.uint8:
        rgb = 255 - coverage
    else:
        rgb = ((1.0 - coverage.float().clamp(0.0, 1.0)) * 255.0).round().to(torch.uint8)
    return rgb.unsqueeze(-1).expand(*rgb.shape, 3).contiguous()


def normalised_pixels(coverage: torch.Tensor, mean: Sequence[float], std: Sequence[float]) -> torch.Tensor:
    """``(..., H, W)`` uint8 ink -> ``(..., 3, H, W)`` float: the model input a processor gives for the
    same pictures at the same size (white background, ``(rgb / 255 - mean) / std`` per channel)."""
    white = (255.0 - coverage.float()) / 255.0
    mean_t = torch.tensor(mean, dtype=torch.float32).view(3, 1, 1)
    std_t = torch.tensor(std, dtype=torch.float32).view(3, 1, 1)
    return (white.unsqueeze(-3) - mean_t) / std_t


__all__ = ["CANVAS", "SOURCE_FRAME_COUNTS", "JudgeClips", "clip_frames", "coverage_to_rgb", "judge_clips", "normalised_pixels"]
