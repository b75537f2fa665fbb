"""Known motions of a sketch, for proving that the optimiser recovers a motion (target-video guidance).

A target animation is made from the sketch itself with a motion whose control points are known;
the loop is then run with :class:`~sketchmotion.guidance.target.TargetVideoGuidance` on the rendered
target and the recovered control points are compared with the known ones.
"""

from __future__ import annotations

import math

import torch

from ..svg.sketch import Sketch

KNOWN_MOTIONS = ("translate", "rotate", "wave")


def synthetic_sketch(num_strokes: int = 8, canvas_size: int = 128, seed: int = 3, width: float = 2.5) -> Sketch:
    """CLIPasso-like strokes, one random cubic each, in the middle of a ``canvas_size`` canvas.

    Each stroke starts at a uniform point of the central ``60/128`` of the canvas and its three
    further control points follow by Gaussian steps of ``12/128`` of the canvas. The recovery tests
    and ``bench/recovery.py`` use the default (8 strokes, 128 px, seed 3).
    """
    generator = torch.Generator().manual_seed(seed)
    unit = canvas_size / 128.0
    strokes = []
    for _ in range(num_strokes):
        start = (torch.rand(2, generator=generator) * 60 + 34) * unit
        steps = torch.randn(3, 2, generator=generator) * 12 * unit
        strokes.append(torch.cat([start[None], start[None] + steps.cumsum(0)]).numpy())
    return Sketch.from_strokes(strokes, canvas_size=canvas_size, widths=width * unit)


def _rotate(offsets: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate ``offsets (..., 2)`` by ``angle`` (broadcast to ``offsets[..., 0]``), radians, y down."""
    cos, sin = torch.cos(angle), torch.sin(angle)
    x, y = offsets[..., 0], offsets[..., 1]
    return torch.stack([x * cos - y * sin, x * sin + y * cos], dim=-1)


def known_motion(
    sketch: Sketch,
    kind: str,
    num_frames: int = 8,
    *,
    distance: float = 12.0,
    degrees: float = 15.0,
    wave_degrees: float = 25.0,
    stroke_idx: int = 0,
) -> torch.Tensor:
    """Control points ``(F, P, 2)`` (canvas px) of a known motion of ``sketch``.

    * ``translate``: frame ``f`` moved right by ``distance · f / (F − 1)`` px;
    * ``rotate``: frame ``f`` rotated by ``degrees · f / (F − 1)`` about the centre of mass;
    * ``wave``: stroke ``stroke_idx`` swings about its first point by
      ``wave_degrees · sin(2π f / (F − 1))`` while the rest stays still.
    """
    rest = sketch.points
    phase = torch.linspace(0.0, 1.0, num_frames)
    frames = rest[None].repeat(num_frames, 1, 1)
    if kind == "translate":
        return frames + phase[:, None, None] * torch.tensor([distance, 0.0])
    if kind == "rotate":
        centre = rest.mean(dim=0)
        return centre + _rotate(frames - centre, phase[:, None] * math.radians(degrees))
    if kind == "wave":
        idx = torch.tensor(sketch.stroke_point_indices(stroke_idx))
        pivot = rest[idx[0]]
        angle = torch.sin(2 * math.pi * phase) * math.radians(wave_degrees)
        frames[:, idx] = pivot + _rotate(frames[:, idx] - pivot, angle[:, None])
        return frames
    raise ValueError(f"unknown motion {kind!r}; choose one of {KNOWN_MOTIONS}")


def jittered(points: torch.Tensor, sigma: float, seed: int = 0) -> torch.Tensor:
    """``points (F, P, 2)`` plus independent Gaussian jitter of ``sigma`` px per frame and point."""
    generator = torch.Generator().manual_seed(seed)
    return points + sigma * torch.randn(points.shape, generator=generator)


def rms_error(points: torch.Tensor, target: torch.Tensor) -> float:
    """Root-mean-square distance (px) between two ``(F, P, 2)`` point sets."""
    return float((points - target).pow(2).sum(-1).mean().sqrt())


def target_error(animation, target_path) -> float | None:
    """RMS (canvas px of ``animation``) between a run's animation and its target animation ``.npz``.

    ``None`` when the target is not an animation of the same drawing with the same frame count (a
    GIF/MP4 target has no control points to compare with) or is missing.
    """
    from pathlib import Path

    from ..animation import Animation
    from ..errors import SketchMotionError

    path = Path(target_path)
    if path.suffix.lower() != ".npz" or not path.is_file():
        return None
    try:
        target = Animation.load(path)
    except SketchMotionError:
        return None
    if not target.sketch.same_topology(animation.sketch) or target.num_frames != animation.num_frames:
        return None
    scale = animation.sketch.canvas_size / target.sketch.canvas_size
    return rms_error(animation.points, target.points * scale)
