"""Synthetic training clips for the toy prior: sketches moving in the vocabulary's known ways.

A clip is a sketch placed on the canvas (its frame 0) and moved by one motion of
:data:`~sketchmotion.toy_prior.vocabulary.MOTIONS`, as per-frame affine maps applied to its
control points, then drawn by the project's own rasterizer, the renderer SDS sees at run time.

The recipe (all in canvas px of a 256-px canvas; frame fraction ``s = f / (F - 1)``):

* **placement** of frame 0: the drawing's longer side ``U[0.55, 0.9]`` of the canvas, its centre
  within ``±6 %`` of the canvas centre (SDS starts from a content-fitted, centred sketch);
  stroke widths scaled with the drawing, times ``U[0.8, 1.5]``;
* **translate**: ``s · D · direction`` with ``D ~ U[0.2, 0.35]`` of the canvas;
* **rotate**: ``s · Θ`` about the drawing's centre, ``Θ ~ U[60°, 150°]`` (clockwise on screen
  for a positive sign: y points down);
* **scale**: ``k^s`` about the centre, ``k ~ U[1.5, 2.0]`` (growing) or ``U[0.5, 0.67]`` (shrinking).

Sources: the sketches of ``examples/`` and of a corpus folder, less the held-out ones
(:data:`HELD_OUT`), and random sketches of 3-10 cubic strokes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from ..render import rasterize
from ..svg.reader import load_sketch
from ..svg.sketch import Sketch
from .vocabulary import MOTIONS, Motion

CANVAS = 256
HELD_OUT = (
    "horse.svg", "wine_glass.svg",  # examples/ (always present: the tests use them)
    "horse_svg.svg", "wine1_scaled1.svg",  # the corpus's drawings of the same subjects
    "fish_scaled1.svg", "penguin_scaled1.svg", "runner1_scaled1.svg",
)
"""Sketch file names never used in training: the checks and the bench evaluate on them."""

_PLACEMENT_SIZE = (0.55, 0.9)
_PLACEMENT_JITTER = 0.06
_WIDTH_FACTOR = (0.8, 1.5)
_TRANSLATE = (0.2, 0.35)
_ROTATE_DEG = (60.0, 150.0)
_GROW = (1.5, 2.0)
_SHRINK = (0.5, 0.67)


@dataclass
class SketchShape:
    """A sketch reduced to what a clip needs: points ``(P, 2)`` canvas px, segments ``(S, 4)``,
    segment widths ``(S,)`` px, and the file it came from ("" for random sketches)."""

    points: torch.Tensor
    segments: torch.Tensor
    widths: torch.Tensor
    name: str = ""

    @classmethod
    def of(cls, sketch: Sketch, name: str = "") -> "SketchShape":
        return cls(sketch.points.float(), sketch.segments, sketch.segment_widths.float(), name)


def motion_affines(motion: Motion, amount: torch.Tensor, num_frames: int) -> torch.Tensor:
    """Per-frame affine maps of one motion, about the drawing's centre.

    Args:
        motion: the vocabulary motion.
        amount: ``(B,)`` float, the motion's magnitude: displacement in canvas px (translate),
            total angle in radians, unsigned (rotate), or the final scale factor (scale).
        num_frames: ``F``.

    Returns:
        ``(B, F, 2, 3)`` float: ``x_f = A[:, :2] (x - c) + c + A[:, 2]`` for centre ``c``.
    """
    frac = torch.linspace(0.0, 1.0, num_frames, dtype=amount.dtype, device=amount.device)[None, :]
    affine = amount.new_zeros(amount.shape[0], num_frames, 2, 3)
    eye = torch.eye(2, dtype=amount.dtype, device=amount.device)
    if motion.kind == "translate":
        affine[..., :2] = eye
        direction = torch.tensor(motion.direction, dtype=amount.dtype, device=amount.device)
        affine[..., 2] = (frac * amount[:, None])[..., None] * direction
    elif motion.kind == "rotate":
        angle = motion.sign * frac * amount[:, None]
        cos, sin = angle.cos(), angle.sin()
        affine[..., 0, 0], affine[..., 0, 1] = cos, -sin
        affine[..., 1, 0], affine[..., 1, 1] = sin, cos
    elif motion.kind == "scale":
        factor = amount[:, None] ** frac
        affine[..., 0, 0] = factor
        affine[..., 1, 1] = factor
    else:
        raise ValueError(f"unknown motion kind {motion.kind!r}")
    return affine


def sample_amount(motion: Motion, count: int, generator: torch.Generator) -> torch.Tensor:
    """``(count,)`` magnitudes of ``motion`` drawn from the recipe's ranges (see module docstring)."""
    u = torch.rand(count, generator=generator, dtype=torch.float64)
    if motion.kind == "translate":
        low, high = (v * CANVAS for v in _TRANSLATE)
    elif motion.kind == "rotate":
        low, high = (math.radians(v) for v in _ROTATE_DEG)
    else:
        low, high = _GROW if motion.sign > 0 else _SHRINK
    return (low + (high - low) * u).float()


def place(shape: SketchShape, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Frame-0 placement: ``(points (P, 2), centre (2,), widths (S,))`` in canvas px."""
    points = shape.points
    low, high = points.min(0).values, points.max(0).values
    extent = float((high - low).max().clamp_min(1e-3))
    u = torch.rand(4, generator=generator, dtype=torch.float64).float()
    size = (_PLACEMENT_SIZE[0] + (_PLACEMENT_SIZE[1] - _PLACEMENT_SIZE[0]) * u[0]) * CANVAS
    centre = CANVAS / 2 + (u[1:3] - 0.5) * 2 * _PLACEMENT_JITTER * CANVAS
    scale = size / extent
    placed = (points - (low + high) / 2) * scale + centre
    width_factor = _WIDTH_FACTOR[0] + (_WIDTH_FACTOR[1] - _WIDTH_FACTOR[0]) * u[3]
    widths = (shape.widths * scale * width_factor).clamp(1.0, 12.0)
    return placed, centre, widths


def clip_points(shape: SketchShape, motion: Motion, num_frames: int, generator: torch.Generator):
    """One clip's control points ``(F, P, 2)`` canvas px and its segment widths ``(S,)``."""
    placed, centre, widths = place(shape, generator)
    affine = motion_affines(motion, sample_amount(motion, 1, generator), num_frames)[0]  # (F, 2, 3)
    moved = torch.einsum("fij,pj->fpi", affine[..., :2], placed - centre) + centre + affine[:, None, :, 2]
    return moved, widths


def render_clip(points: torch.Tensor, segments: torch.Tensor, widths: torch.Tensor, size: int) -> torch.Tensor:
    """Ink coverage ``(F, size, size)`` in [0, 1] of a clip (the project's rasterizer, no gradient)."""
    with torch.no_grad():
        return rasterize(points, segments, widths, size, canvas_size=CANVAS)


def random_sketch(generator: torch.Generator) -> SketchShape:
    """A random sketch: 3-10 strokes of 1-3 chained cubics inside the canvas, widths 2-5 px."""
    def uniform(*shape):
        return torch.rand(*shape, generator=generator, dtype=torch.float64).numpy()

    num_strokes = int(3 + uniform(1)[0] * 8)
    strokes, widths = [], []
    for _ in range(num_strokes):
        num_segments = int(1 + uniform(1)[0] * 3)
        start = 40 + uniform(2) * 176
        steps = (uniform(3 * num_segments, 2) - 0.5) * 70
        ctrl = np.concatenate([start[None], start + np.cumsum(steps, axis=0)]).clip(8, CANVAS - 8)
        strokes.append(ctrl)
        widths.append(2 + 3 * uniform(1)[0])
    return SketchShape.of(Sketch.from_strokes(strokes, canvas_size=CANVAS, widths=widths), name="")


def load_shapes(folders: Sequence[Path], *, held_out: bool = False) -> list[SketchShape]:
    """Sketches of ``folders`` (``*.svg``, sorted): the training ones, or only :data:`HELD_OUT`.

    Files the reader refuses are skipped (the corpus is real-world SVG).
    """
    from ..errors import SketchMotionError

    shapes = []
    for folder in folders:
        for path in sorted(Path(folder).glob("*.svg")):
            if (path.name in HELD_OUT) != held_out:
                continue
            try:
                sketch = load_sketch(path, canvas_size=CANVAS)
            except SketchMotionError:
                continue
            if sketch.num_segments:
                shapes.append(SketchShape.of(sketch, path.name))
    return shapes


def make_clips(
    shapes: Sequence[SketchShape],
    count: int,
    *,
    num_frames: int,
    size: int,
    generator: torch.Generator,
    random_fraction: float = 0.3,
    motions: Sequence[Motion] = MOTIONS,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` clips with balanced motion classes.

    Returns ``(coverage (count, F, size, size) uint8 0-255, labels (count,) long)``; a clip's
    sketch is a random one with probability ``random_fraction`` (always when ``shapes`` is empty).
    """
    coverage = torch.empty(count, num_frames, size, size, dtype=torch.uint8)
    labels = torch.arange(count) % len(motions)
    labels = labels[torch.randperm(count, generator=generator)]
    for clip_idx in range(count):
        use_random = not shapes or float(torch.rand(1, generator=generator)) < random_fraction
        if use_random:
            shape = random_sketch(generator)
        else:
            shape = shapes[int(torch.randint(len(shapes), (1,), generator=generator))]
        points, widths = clip_points(shape, motions[int(labels[clip_idx])], num_frames, generator)
        ink = render_clip(points, shape.segments, widths, size)
        coverage[clip_idx] = (ink * 255).round().to(torch.uint8)
    return coverage, labels


def coverage_to_frames(coverage: torch.Tensor) -> torch.Tensor:
    """``(..., H, W)`` uint8 ink -> ``(..., 3, H, W)`` float RGB in [0, 1], black ink over white."""
    frames = 1.0 - coverage.float() / 255.0
    return frames.unsqueeze(-3).expand(*frames.shape[:-2], 3, *frames.shape[-2:])
