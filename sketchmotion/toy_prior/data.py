"""Synthetic training clips for the toy prior: drawings of every style moving in the vocabulary's ways.

A clip is a drawing placed on the canvas (its frame 0) and moved by one motion of
:data:`~sketchmotion.toy_prior.vocabulary.MOTIONS` (the pure deformations of
:mod:`sketchmotion.geometry.deformations`, applied to its control points), then drawn by the
project's own rasterizer, the renderer SDS sees at run time.

The recipe (all in canvas px of a 256-px canvas; frame fraction ``s = f / (F - 1)``):

* **drawings**: the sketches of ``examples/`` and of corpus folders (thin LiveSketch sketches,
  outline icons on a 24-unit grid, filled icons on a 16-unit grid, which the reader draws as
  1-px outlines of their fills, as every run sees them), less the held-out ones
  (:data:`HELD_OUT`); random drawings of 1-60 strokes; and, for :data:`SCENE_FRACTION` of the
  clips, scenes of 2-3 such drawings side by side (several separate objects);
* **placement** of frame 0: the drawing's longer side ``U[0.45, 0.95]`` of the canvas, its centre
  within ``±6 %`` of the canvas centre; stroke widths either the drawing's own scaled with it times
  ``U[0.8, 1.5]``, or (half of the clips) one width for all strokes, log-uniform on 1-24 px;
* **translate**: ``s · D · direction``, ``D ~ U[0.2, 0.35]`` of the canvas; **rotate**: ``s · Θ``
  about the box centre, ``Θ ~ U[60°, 150°]``; **scale**: ``k^s``, ``k ~ U[1.5, 2.0]`` (growing) or
  ``U[0.5, 0.67]`` (shrinking);
* **sway** ``A ~ U[0.15, 0.25]`` of the canvas; **wave** ``A ~ U[0.08, 0.12]``; **flap**
  ``Θ ~ U[20°, 35°]``; **bounce** ``H ~ U[0.15, 0.25]`` (issue 27's ranges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from ..geometry.deformations import LOCAL_KINDS, deform, similarity_affines
from ..geometry.procrustes import procrustes_similarity
from ..render import rasterize
from ..svg.reader import load_sketch
from ..svg.sketch import Sketch
from .vocabulary import MOTIONS, Motion

CANVAS = 256
HELD_OUT: dict[str, tuple[str, ...]] = {
    "sketch": ("horse.svg", "wine_glass.svg",  # examples/ (always present: the tests use them)
               "horse_svg.svg", "wine1_scaled1.svg",  # the corpus's drawings of the same subjects
               "fish_scaled1.svg", "penguin_scaled1.svg", "runner1_scaled1.svg"),
    "outline-icon": ("heart.svg", "home.svg", "star.svg", "truck.svg", "rocket-launch.svg", "bug-ant.svg"),
    "filled-icon": ("heart-fill.svg", "car-front-fill.svg", "trophy-fill.svg", "rocket-takeoff-fill.svg",
                    "bug-fill.svg", "house-door-fill.svg"),
    "scene": ("kite_and_ball.svg",),
}
"""Drawing file names never used in training, per style: the checks and the bench evaluate on them
(heroicons-outline and bootstrap-icons are the icon sets of ``../shared/sketches``)."""
HELD_OUT_NAMES = frozenset(name for names in HELD_OUT.values() for name in names)

SCENE_FRACTION = 0.2
"""Fraction of clips whose drawing is a scene of 2-3 separate drawings."""
MAX_WIDTH = 24.0
"""Widest stroke of a training clip, canvas px (bold icons come out ~21 px on a 256 canvas)."""
_PLACEMENT_SIZE = (0.45, 0.95)
_PLACEMENT_JITTER = 0.06
_WIDTH_FACTOR = (0.8, 1.5)
_UNIFORM_WIDTH = (1.0, MAX_WIDTH)
AMPLITUDES: dict[str, tuple[float, float]] = {
    "translate": (0.2 * CANVAS, 0.35 * CANVAS),
    "rotate": (math.radians(60.0), math.radians(150.0)),
    "grow": (1.5, 2.0),
    "shrink": (0.5, 0.67),
    "sway": (0.15 * CANVAS, 0.25 * CANVAS),
    "wave": (0.08 * CANVAS, 0.12 * CANVAS),
    "flap": (math.radians(20.0), math.radians(35.0)),
    "bounce": (0.15 * CANVAS, 0.25 * CANVAS),
}
"""Amplitude range of each kind of motion (canvas px, radians or final scale factor)."""


def style_of(path: Path) -> str:
    """The style of a drawing file: its :data:`HELD_OUT` style by name, else by its folder
    (``outline-icon`` for heroicons, ``filled-icon`` for bootstrap-icons, else ``sketch``)."""
    for style, names in HELD_OUT.items():
        if path.name in names:
            return style
    folder = path.parent.name.lower()
    return "outline-icon" if "heroicons" in folder else "filled-icon" if "bootstrap" in folder else "sketch"


@dataclass
class SketchShape:
    """A drawing reduced to what a clip needs: points ``(P, 2)`` canvas px, segments ``(S, 4)``,
    segment widths ``(S,)`` px, the file it came from ("" for random drawings) and its style."""

    points: torch.Tensor
    segments: torch.Tensor
    widths: torch.Tensor
    name: str = ""
    style: str = "random"

    @classmethod
    def of(cls, sketch: Sketch, name: str = "", style: str = "sketch") -> "SketchShape":
        return cls(sketch.points.float(), sketch.segments, sketch.segment_widths.float(), name, style)


def motion_affines(motion: Motion, amount: torch.Tensor, num_frames: int) -> torch.Tensor:
    """Per-frame affine maps ``(B, F, 2, 3)`` of a whole-drawing motion about the drawing's centre
    (:func:`~sketchmotion.geometry.deformations.similarity_affines`); ``amount (B,)``: displacement
    px (translate), unsigned total angle in radians (rotate) or the final scale factor (scale)."""
    if motion.kind == "rotate":
        amount = motion.sign * amount
    return similarity_affines(motion.kind, amount, num_frames, motion.direction)


def _range(motion: Motion) -> tuple[float, float]:
    if motion.kind == "scale":
        return AMPLITUDES["grow" if motion.sign > 0 else "shrink"]
    return AMPLITUDES[motion.kind]


def sample_amount(motion: Motion, count: int, generator: torch.Generator, local_floor: float = 1.0) -> torch.Tensor:
    """``(count,)`` magnitudes of ``motion`` drawn uniformly from :data:`AMPLITUDES`.

    ``local_floor < 1``: a local motion's magnitude is further multiplied by a factor drawn
    uniformly from ``[local_floor, 1]`` (clips from barely moving to the full motion, so that the
    prior learns the way from the still drawing toward it, where SDS starts; one more draw of the
    generator for local motions only, so ``1.0`` draws exactly what it always did)."""
    low, high = _range(motion)
    u = torch.rand(count, generator=generator, dtype=torch.float64)
    amount = low + (high - low) * u
    if local_floor < 1.0 and motion.kind in LOCAL_KINDS:
        amount = amount * (local_floor + (1.0 - local_floor) * torch.rand(count, generator=generator, dtype=torch.float64))
    return amount.float()


def motion_clip(motion: Motion, points: torch.Tensor, amount: torch.Tensor, num_frames: int) -> torch.Tensor:
    """The clip ``(B, F, P, 2)`` px of still drawings ``points (B, P, 2)`` moved by ``motion`` with
    magnitudes ``amount (B,)`` (unsigned, as :func:`sample_amount` draws them)."""
    signed = motion.sign * amount if motion.kind == "rotate" else amount
    return deform(motion.kind, points, signed, num_frames, direction=motion.direction)


def _uniform(generator: torch.Generator, count: int = 1) -> torch.Tensor:
    return torch.rand(count, generator=generator, dtype=torch.float64).float()


def place(shape: SketchShape, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Frame-0 placement: ``(points (P, 2), centre (2,), widths (S,))`` in canvas px."""
    points = shape.points
    low, high = points.min(0).values, points.max(0).values
    extent = float((high - low).max().clamp_min(1e-3))
    u = _uniform(generator, 5)
    size = (_PLACEMENT_SIZE[0] + (_PLACEMENT_SIZE[1] - _PLACEMENT_SIZE[0]) * u[0]) * CANVAS
    centre = CANVAS / 2 + (u[1:3] - 0.5) * 2 * _PLACEMENT_JITTER * CANVAS
    scale = size / extent
    placed = (points - (low + high) / 2) * scale + centre
    if u[3] < 0.5:
        widths = shape.widths * scale * (_WIDTH_FACTOR[0] + (_WIDTH_FACTOR[1] - _WIDTH_FACTOR[0]) * u[4])
    else:
        low_w, high_w = (math.log(w) for w in _UNIFORM_WIDTH)
        widths = torch.full_like(shape.widths, math.exp(low_w + (high_w - low_w) * float(u[4])))
    return placed, centre, widths.clamp(1.0, MAX_WIDTH)


def clip_points(shape: SketchShape, motion: Motion, num_frames: int, generator: torch.Generator, local_floor: float = 1.0):
    """One clip's control points ``(F, P, 2)`` canvas px and its segment widths ``(S,)``
    (``local_floor``: see :func:`sample_amount`)."""
    placed, _, widths = place(shape, generator)
    amount = sample_amount(motion, 1, generator, local_floor)
    return motion_clip(motion, placed[None], amount, num_frames)[0], widths


def render_clip(points: torch.Tensor, segments: torch.Tensor, widths: torch.Tensor, size: int) -> torch.Tensor:
    """Ink coverage ``(F, size, size)`` in [0, 1] of a clip (the project's rasterizer, no gradient)."""
    with torch.no_grad():
        return rasterize(points, segments, widths, size, canvas_size=CANVAS)


def random_sketch(generator: torch.Generator) -> SketchShape:
    """A random drawing: 1-60 strokes (log-uniform count) of 1-3 chained cubics inside the canvas,
    widths 2-5 px (placement rescales them)."""
    def uniform(*shape):
        return torch.rand(*shape, generator=generator, dtype=torch.float64).numpy()

    num_strokes = int(math.exp(uniform(1)[0] * math.log(60.5)))
    strokes, widths = [], []
    for _ in range(num_strokes):
        num_segments = int(1 + uniform(1)[0] * 3)
        start = 40 + uniform(2) * 176
        steps = (uniform(3 * num_segments, 2) - 0.5) * 70
        ctrl = np.concatenate([start[None], start + np.cumsum(steps, axis=0)]).clip(8, CANVAS - 8)
        strokes.append(ctrl)
        widths.append(2 + 3 * uniform(1)[0])
    return SketchShape.of(Sketch.from_strokes(strokes, canvas_size=CANVAS, widths=widths), name="", style="random")


def scene_of(parts: Sequence[SketchShape], generator: torch.Generator) -> SketchShape:
    """A scene of separate drawings side by side: each part scaled to ``U[0.6, 1]`` of its cell of
    a row (or column, at random) across the canvas, offset a little across it; one shape, widths
    kept."""
    count = len(parts)
    along = int(_uniform(generator)[0] < 0.5)  # 0: a row (cells along x), 1: a column
    cell = CANVAS / count
    points, segments, widths, offset = [], [], [], 0
    for index, part in enumerate(parts):
        low, high = part.points.min(0).values, part.points.max(0).values
        u = _uniform(generator, 2)
        scale = (0.6 + 0.4 * float(u[0])) * cell / float((high - low).max().clamp_min(1e-3))
        centre = torch.full((2,), CANVAS / 2.0)
        centre[along] = cell * (index + 0.5)
        centre[1 - along] += (float(u[1]) - 0.5) * 0.3 * CANVAS
        points.append((part.points - (low + high) / 2) * scale + centre)
        segments.append(part.segments + offset)
        widths.append(part.widths * scale)
        offset += part.points.shape[0]
    return SketchShape(torch.cat(points), torch.cat(segments), torch.cat(widths),
                       name="+".join(part.name or "random" for part in parts), style="scene")


def load_shapes(folders: Sequence[Path], *, held_out: bool = False) -> list[SketchShape]:
    """Drawings of ``folders`` (``*.svg``, sorted): the training ones, or only :data:`HELD_OUT`'s;
    each with its :func:`style_of`.

    Files the reader refuses are skipped (the corpus is real-world SVG).
    """
    from ..errors import SketchMotionError

    shapes = []
    for folder in folders:
        for path in sorted(Path(folder).glob("*.svg")):
            if (path.name in HELD_OUT_NAMES) != held_out:
                continue
            try:
                sketch = load_sketch(path, canvas_size=CANVAS)
            except SketchMotionError:
                continue
            if sketch.num_segments:
                shapes.append(SketchShape.of(sketch, path.name, style_of(path)))
    return shapes


def _pick(by_style: list[list[SketchShape]], generator: torch.Generator) -> SketchShape:
    """A drawing of a style drawn uniformly (styles are balanced, whatever each folder holds)."""
    pool = by_style[int(torch.randint(len(by_style), (1,), generator=generator))]
    return pool[int(torch.randint(len(pool), (1,), generator=generator))]


SHADOWED_KINDS = ("sway", "wave", "flap")
"""Local motions whose rigid part alone is not the motion (a bounce's hops are rigid: it has none)."""


def rigid_part(clip: torch.Tensor) -> torch.Tensor:
    """The whole-drawing part of a clip ``(F, P, 2)`` px: every frame replaced by the similarity
    (rotation, uniform scale, translation) that best maps frame 0 onto it (least squares,
    :func:`~sketchmotion.geometry.procrustes.procrustes_similarity` about the centroids), applied to
    frame 0. A swaying drawing's shadow swings rigidly; a flapping one's bobs up and down and
    narrows; a wave's barely moves."""
    centres = clip.mean(1, keepdim=True)  # (F, 1, 2)
    rest = (clip[0] - centres[0]).expand_as(clip)  # (F, P, 2)
    rotation, scale = procrustes_similarity(rest, clip - centres)  # (F, 2, 2), (F,)
    return scale[:, None, None] * rest @ rotation.transpose(-1, -2) + centres


def make_clips(
    shapes: Sequence[SketchShape],
    count: int,
    *,
    num_frames: int,
    size: int,
    generator: torch.Generator,
    random_fraction: float = 0.3,
    scene_fraction: float = SCENE_FRACTION,
    motions: Sequence[Motion] = MOTIONS,
    weights: Sequence[float] | None = None,
    local_floor: float = 1.0,
    shadow_fraction: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` clips, motion classes in proportion to ``weights`` (balanced when None); local
    motions' magnitudes scaled by ``[local_floor, 1]`` (:func:`sample_amount`).

    ``shadow_fraction > 0``: that fraction of the clips (drawn after the classes) is replaced by
    the :func:`rigid_part` of a sway, wave or flap, labelled ``len(motions)`` (the empty prompt in
    training): the prior then learns that a local motion's rigid part alone is no local motion,
    and the guidance direction (prompt minus empty prompt) keeps the part that is. The default
    draws exactly what it always did.

    Returns ``(coverage (count, F, size, size) uint8 0-255, labels (count,) long)`` (labels index
    ``motions``). A clip's drawing is a scene of 2-3 drawings with probability ``scene_fraction``,
    else a random one with probability ``random_fraction`` (always when ``shapes`` is empty), else
    one of ``shapes``, its style drawn uniformly first.
    """
    weights = torch.ones(len(motions), dtype=torch.float64) if weights is None else torch.tensor(weights, dtype=torch.float64)
    quota = torch.floor(weights / weights.sum() * count).long()
    quota[: count - int(quota.sum())] += 1  # the remainder, one each to the first classes
    labels = torch.repeat_interleave(torch.arange(len(motions)), quota)[:count]
    labels = labels[torch.randperm(count, generator=generator)]
    styles = sorted({shape.style for shape in shapes})
    by_style = [[shape for shape in shapes if shape.style == style] for style in styles]

    def one() -> SketchShape:
        if not shapes or float(torch.rand(1, generator=generator)) < random_fraction:
            return random_sketch(generator)
        return _pick(by_style, generator)

    shadows = [motion for motion in motions if motion.kind in SHADOWED_KINDS]
    if shadow_fraction > 0 and shadows:
        shadowed = torch.rand(count, generator=generator) < shadow_fraction
        labels[shadowed] = len(motions)
    coverage = torch.empty(count, num_frames, size, size, dtype=torch.uint8)
    for clip_idx in range(count):
        if float(torch.rand(1, generator=generator)) < scene_fraction:
            shape = scene_of([one() for _ in range(int(torch.randint(2, 4, (1,), generator=generator)))], generator)
        else:
            shape = one()
        if int(labels[clip_idx]) == len(motions):
            motion = shadows[int(torch.randint(len(shadows), (1,), generator=generator))]
            points, widths = clip_points(shape, motion, num_frames, generator, local_floor)
            points = rigid_part(points)
        else:
            points, widths = clip_points(shape, motions[int(labels[clip_idx])], num_frames, generator, local_floor)
        ink = render_clip(points, shape.segments, widths, size)
        coverage[clip_idx] = (ink * 255).round().to(torch.uint8)
    return coverage, labels


def coverage_to_frames(coverage: torch.Tensor) -> torch.Tensor:
    """``(..., H, W)`` uint8 ink -> ``(..., 3, H, W)`` float RGB in [0, 1], black ink over white."""
    frames = 1.0 - coverage.float() / 255.0
    return frames.unsqueeze(-3).expand(*frames.shape[:-2], 3, *frames.shape[-2:])
