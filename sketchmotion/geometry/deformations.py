"""The motions the toy prior's vocabulary names, as pure deformations of a drawing's control points.

Every function takes the still drawing, ``points (B, P, 2)`` float in canvas px (x before y, y
down), one amplitude per drawing ``(B,)`` and a frame count ``F``, and returns the clip
``(B, F, P, 2)`` canvas px whose frame 0 is the still drawing exactly. Time is the frame fraction
``s = f / (F - 1)``. The local motions are defined over the drawing's frame-0 box (all of its
points, several objects together): ``u`` across it (0 left, 1 right) and ``v`` up it (0 bottom,
1 top). Nothing here knows a drawing's parts; the definitions are those of issue 27:

* whole-drawing: ``translate`` (``s D`` along a direction), ``rotate`` (``s Θ`` about the box
  centre, positive = clockwise on screen), ``scale`` (``k^s`` about the box centre);
* ``sway``: ``dx = A sin(2 pi s) v^2``: the bottom stays, the top swings right then left, one period;
* ``wave``: ``dy = -A sin(pi s) sin(2 pi (u - s))``: one wavelength across the box travelling
  right, one period, its envelope ``sin(pi s)`` still at both ends;
* ``flap``: the halves left and right of the box's vertical mid-line ``m`` turn about it,
  mirror-symmetric, by ``theta = Θ sin(2 pi s)`` (up, then down): ``x' = m + (x - m) cos theta``,
  ``y' = y - |x - m| sin theta``;
* ``bounce``: the drawing hops twice, height ``H |sin(2 pi s)|``, squashed about its bottom at
  the landings: height times ``1 - q (1 - |sin 2 pi s|)^2 min(1, 4 s)``, width times
  ``1 + q/2 (...)`` (no squash at frame 0: the clip starts at the still drawing).
"""

from __future__ import annotations

import math
from typing import Callable

import torch

BOUNCE_SQUASH = 0.1
"""Fraction by which a bouncing drawing's height shrinks at a landing (``q`` above)."""

LOCAL_KINDS = ("sway", "wave", "flap", "bounce")
"""Kinds of motion defined over the frame-0 box (the drawing deforms or hops)."""
WHOLE_KINDS = ("translate", "rotate", "scale")
"""Kinds of motion that are one similarity of the whole drawing per frame."""


def frame_fraction(num_frames: int, like: torch.Tensor) -> torch.Tensor:
    """``s = f / (F - 1)``: ``(F,)`` in [0, 1] of ``like``'s dtype and device (``[0]`` for one frame)."""
    return torch.linspace(0.0, 1.0, num_frames, dtype=like.dtype, device=like.device) if num_frames > 1 \
        else torch.zeros(1, dtype=like.dtype, device=like.device)


def frame_box(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Box coordinates of the still drawing ``points (B, P, 2)`` px: ``(u (B, P), v (B, P), box (B, 4))``,
    ``box = (x_left, y_top, x_right, y_bottom)`` px; a flat side counts as 1 px wide."""
    low, high = points.min(dim=1).values, points.max(dim=1).values
    size = (high - low).clamp_min(1.0)
    u = (points[..., 0] - low[:, None, 0]) / size[:, None, 0]
    v = (high[:, None, 1] - points[..., 1]) / size[:, None, 1]
    return u, v, torch.cat([low, high], dim=1)


def _centre(points: torch.Tensor) -> torch.Tensor:
    """``(B, 1, 1, 2)`` centre of each drawing's box."""
    box = frame_box(points)[2]
    return ((box[:, :2] + box[:, 2:]) / 2)[:, None, None, :]


def similarity_affines(kind: str, amount: torch.Tensor, num_frames: int,
                       direction: tuple[float, float] = (1.0, 0.0)) -> torch.Tensor:
    """Per-frame affine maps of a whole-drawing motion, about the drawing's centre ``c``.

    Args:
        kind: ``translate``, ``rotate`` or ``scale``.
        amount: ``(B,)`` float: distance px (translate, along ``direction``, a unit ``(x, y)``
            vector, y down), signed total angle in radians (rotate, + = clockwise on screen) or the
            final scale factor (scale).
        num_frames: ``F``.

    Returns:
        ``(B, F, 2, 3)``: ``x_f = A[..., :2] (x - c) + c + A[..., 2]``.
    """
    s = frame_fraction(num_frames, amount)[None, :]
    affine = amount.new_zeros(amount.shape[0], num_frames, 2, 3)
    eye = torch.eye(2, dtype=amount.dtype, device=amount.device)
    if kind == "translate":
        affine[..., :2] = eye
        unit = torch.tensor(direction, dtype=amount.dtype, device=amount.device)
        affine[..., 2] = (s * amount[:, None])[..., None] * unit
    elif kind == "rotate":
        angle = s * amount[:, None]
        cos, sin = angle.cos(), angle.sin()
        affine[..., 0, 0], affine[..., 0, 1] = cos, -sin
        affine[..., 1, 0], affine[..., 1, 1] = sin, cos
    elif kind == "scale":
        factor = amount[:, None] ** s
        affine[..., 0, 0] = factor
        affine[..., 1, 1] = factor
    else:
        raise ValueError(f"not a whole-drawing motion: {kind!r}")
    return affine


def _whole(kind: str) -> Callable[..., torch.Tensor]:
    def deform(points: torch.Tensor, amount: torch.Tensor, num_frames: int,
               direction: tuple[float, float] = (1.0, 0.0)) -> torch.Tensor:
        affine = similarity_affines(kind, amount, num_frames, direction)  # (B, F, 2, 3)
        centre = _centre(points)
        rel = points[:, None] - centre
        return torch.einsum("bfij,bfpj->bfpi", affine[..., :2], rel.expand(-1, num_frames, -1, -1)) \
            + centre + affine[:, :, None, :, 2]
    deform.__doc__ = f"The ``{kind}`` clip ``(B, F, P, 2)`` px of ``points (B, P, 2)`` (see :func:`similarity_affines`)."
    return deform


translate = _whole("translate")
rotate = _whole("rotate")
scale = _whole("scale")


def sway(points: torch.Tensor, amplitude: torch.Tensor, num_frames: int, **_: object) -> torch.Tensor:
    """Swaying clip ``(B, F, P, 2)`` px: ``dx = A sin(2 pi s) v^2``, ``amplitude`` A ``(B,)`` px."""
    _, v, _ = frame_box(points)
    s = frame_fraction(num_frames, points)
    dx = amplitude[:, None, None] * torch.sin(2 * math.pi * s)[None, :, None] * (v ** 2)[:, None, :]
    out = points[:, None].repeat(1, num_frames, 1, 1)
    out[..., 0] = out[..., 0] + dx
    return out


def wave(points: torch.Tensor, amplitude: torch.Tensor, num_frames: int, **_: object) -> torch.Tensor:
    """Waving clip ``(B, F, P, 2)`` px: ``dy = -A sin(pi s) sin(2 pi (u - s))`` (up on screen for
    positive values), one wavelength across the box travelling right; ``amplitude`` A ``(B,)`` px."""
    u, _, _ = frame_box(points)
    s = frame_fraction(num_frames, points)[None, :, None]
    dy = -amplitude[:, None, None] * torch.sin(math.pi * s) * torch.sin(2 * math.pi * (u[:, None, :] - s))
    out = points[:, None].repeat(1, num_frames, 1, 1)
    out[..., 1] = out[..., 1] + dy
    return out


def flap(points: torch.Tensor, amplitude: torch.Tensor, num_frames: int, **_: object) -> torch.Tensor:
    """Flapping clip ``(B, F, P, 2)`` px: both halves turn about the box's vertical mid-line by
    ``theta = Θ sin(2 pi s)`` (tips up first), mirror-symmetric; ``amplitude`` Θ ``(B,)`` radians."""
    box = frame_box(points)[2]
    mid = ((box[:, 0] + box[:, 2]) / 2)[:, None, None]  # (B, 1, 1)
    theta = amplitude[:, None, None] * torch.sin(2 * math.pi * frame_fraction(num_frames, points))[None, :, None]
    offset = points[:, None, :, 0] - mid  # (B, 1, P)
    out = points[:, None].repeat(1, num_frames, 1, 1)
    out[..., 0] = mid + offset * torch.cos(theta)
    out[..., 1] = points[:, None, :, 1] - offset.abs() * torch.sin(theta)
    return out


def bounce(points: torch.Tensor, amplitude: torch.Tensor, num_frames: int, squash: float = BOUNCE_SQUASH,
           **_: object) -> torch.Tensor:
    """Bouncing clip ``(B, F, P, 2)`` px: two hops of height ``H |sin(2 pi s)|`` (``amplitude`` H
    ``(B,)`` px), squashed about the bottom at the landings by ``squash`` (see the module docstring)."""
    box = frame_box(points)[2]
    s = frame_fraction(num_frames, points)
    lift = torch.sin(2 * math.pi * s).abs()  # (F,)
    flat = squash * (1 - lift) ** 2 * (4 * s).clamp(max=1.0)  # (F,), 0 at frame 0
    bottom = box[:, None, None, 3]
    centre_x = ((box[:, 0] + box[:, 2]) / 2)[:, None, None]
    out = points[:, None].repeat(1, num_frames, 1, 1)
    out[..., 0] = centre_x + (out[..., 0] - centre_x) * (1 + flat / 2)[None, :, None]
    out[..., 1] = bottom - (bottom - out[..., 1]) * (1 - flat)[None, :, None] \
        - amplitude[:, None, None] * lift[None, :, None]
    return out


DEFORMATIONS: dict[str, Callable[..., torch.Tensor]] = {
    "translate": translate, "rotate": rotate, "scale": scale,
    "sway": sway, "wave": wave, "flap": flap, "bounce": bounce,
}
"""Every kind of motion: ``DEFORMATIONS[kind](points (B, P, 2), amount (B,), F, direction=...)``."""


def deform(kind: str, points: torch.Tensor, amount: torch.Tensor, num_frames: int,
           direction: tuple[float, float] = (1.0, 0.0)) -> torch.Tensor:
    """The clip ``(B, F, P, 2)`` px of one kind of motion (see :data:`DEFORMATIONS`)."""
    if kind not in DEFORMATIONS:
        raise ValueError(f"unknown motion kind {kind!r}")
    return DEFORMATIONS[kind](points, amount, num_frames, direction=direction)
