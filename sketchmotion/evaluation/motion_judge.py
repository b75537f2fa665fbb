"""Which vocabulary motion does an animation make? A model-free judge from the control points alone.

Every frame's displacement from frame 0, ``d_f(p) = x_f(p) - x_0(p)``, is fitted by least squares
(one solve for all frames) to eight fields over the frame-0 box (``u`` across, ``v`` up, centre
``c``, see :mod:`sketchmotion.geometry.deformations`)::

    tx (1, 0)   ty (0, 1)   rot (-(y - cy), x - cx)   sx (x - cx, 0)   sy (0, y - cy)
    sway (v^2, 0)   wave_sin (0, sin 2 pi u)   wave_cos (0, cos 2 pi u)

The first five span every similarity exactly (a turn by ``theta`` is ``rot sin theta`` plus
``(sx + sy)(cos theta - 1)``), so a whole-drawing motion leaves the last three at zero, and each
local motion of the vocabulary is (nearly) one pattern of the last three. Each detector reads its
coefficients over time and scores in units of its acceptance threshold (:data:`THRESHOLDS`;
``score >= 1`` accepts):

* ``moving <dir>``: the box centre's final shift along the direction, over 10 % of the canvas,
  times a factor that is 0 when the clip comes back (final shift under half of the farthest);
* ``spinning``: the final turn over 15 degrees, ``growing`` / ``shrinking``: the final scale over
  ±5 %, with the same come-back factor;
* ``swaying``: the top's offset against the bottom (the ``sway`` coefficient) must reach the
  threshold to the right AND to the left;
* ``waving``: the ``(wave_sin, wave_cos)`` path must turn (a travelling wave); its score is the
  path's second singular value (per frame), 0 for a standing pattern;
* ``flapping``: the tips' turn about the vertical mid-line (the coefficient of a unit flap of this
  drawing along the ``(wave_sin, wave_cos)`` plane, as an angle) must reach the threshold up AND
  down, while the path stays a line (not a travelling wave);
* ``bouncing``: the bottom's height must make at least two hops, each back to the ground (under
  half of the highest), the lower of the two highest over the threshold.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from ..errors import InputError
from ..geometry.deformations import frame_box
from ..toy_prior.vocabulary import MOTIONS, Motion

THRESHOLDS: dict[str, float] = {
    "translate": 0.10,  # of the canvas: the box centre's final shift
    "rotate": 15.0,  # degrees, the final turn
    "scale": math.log(1.05),  # log of the final scale factor
    "sway": 0.05,  # of the canvas: the top's offset against the bottom, each way
    "wave": 0.02,  # of the canvas: the travelling wave's amplitude (per-frame singular value)
    "flap": 10.0,  # degrees, the tips' turn, each way
    "bounce": 0.075,  # of the canvas: the lower of the two highest hops
}
"""Acceptance threshold of every detector (a score of 1)."""
COME_BACK = 0.6
"""A whole-drawing motion must end at least this fraction of its farthest excursion (else it is
read as coming back: a bounce, a sway) for full score."""
STANDING = 0.3
"""Ratio of the ``(wave_sin, wave_cos)`` path's singular values under which it is a line
(a standing pattern: flapping) and above which it turns (a travelling wave)."""
_BASIS = ("tx", "ty", "rot", "sx", "sy", "sway", "wave_sin", "wave_cos")


def _basis(rest: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
    """``(M (2P, 8), box)``: the fields of the module docstring on the rest points ``(P, 2)``
    (x components first, then y), and the box's ``cx, cy, width, height`` px."""
    u, v, box = frame_box(rest[None])
    u, v, box = u[0], v[0], box[0]
    cx, cy = float(box[0] + box[2]) / 2, float(box[1] + box[3]) / 2
    x, y = rest[:, 0] - cx, rest[:, 1] - cy
    zero, one = torch.zeros_like(x), torch.ones_like(x)
    fields = [
        (one, zero), (zero, one), (-y, x), (x, zero), (zero, y),
        (v ** 2, zero), (zero, torch.sin(2 * math.pi * u)), (zero, torch.cos(2 * math.pi * u)),
    ]
    matrix = torch.stack([torch.cat([fx, fy]) for fx, fy in fields], dim=1)
    size = dict(cx=cx, cy=cy, width=float((box[2] - box[0]).clamp_min(1.0)), height=float((box[3] - box[1]).clamp_min(1.0)))
    return matrix, size


def motion_coefficients(points: torch.Tensor) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Least-squares coefficients of every frame's displacement on the eight fields.

    Args:
        points: ``(F, P, 2)`` float, canvas px (frame 0 = the rest drawing).

    Returns:
        ``({field: (F,) float64}, extra)``: px per field unit (``rot``, ``sx``, ``sy`` unitless);
        ``extra`` holds the box (``cx, cy, width, height``) and ``flap``: the coefficients of a
        unit flap (tips raised by ``|x - m|``) of this drawing on ``(wave_sin, wave_cos)``.
    """
    points = points.detach().to(torch.float64).cpu()
    rest = points[0]
    matrix, box = _basis(rest)
    pinv = torch.linalg.pinv(matrix, rtol=1e-9)  # (8, 2P); min-norm for drawings of few points
    disp = points - rest  # (F, P, 2)
    flat = torch.cat([disp[..., 0], disp[..., 1]], dim=1)  # (F, 2P)
    coef = flat @ pinv.T  # (F, 8)
    unit_flap = torch.cat([torch.zeros(rest.shape[0], dtype=rest.dtype), -(rest[:, 0] - box["cx"]).abs()])
    flap = pinv @ unit_flap
    return {name: coef[:, index] for index, name in enumerate(_BASIS)}, dict(box, flap=flap[[6, 7]])


def _come_back_factor(series: torch.Tensor, signed_end: float) -> float:
    peak = float(series.abs().max()) if series.numel() else 0.0
    if peak <= 0 or signed_end <= 0:
        return 0.0
    return min(1.0, signed_end / peak / COME_BACK)


def _both_ways(series: torch.Tensor) -> float:
    """The smaller of the largest excursion each way (0 when the series keeps one sign)."""
    return max(0.0, min(float(series.max()), float(-series.min())))


def _hops(height: torch.Tensor) -> list[float]:
    """Peak heights of the hops of ``height (F,)`` (up positive): maximal runs of frames above half
    the highest, each with a frame at or under half before and after it."""
    top = float(height.max())
    if top <= 0:
        return []
    high = (height > 0.5 * top).tolist()
    hops, start = [], None
    for index, is_high in enumerate(high):
        if is_high and start is None:
            start = index
        elif not is_high and start is not None:
            if start > 0:
                hops.append(float(height[start:index].max()))
            start = None
    return hops  # a run still high at the last frame has not landed: not a hop


def _score(motion: Motion, coef: dict[str, torch.Tensor], extra: dict[str, Any], canvas: float) -> float:
    kind = motion.kind
    if kind == "translate":
        shift = coef["tx"] * motion.direction[0] + coef["ty"] * motion.direction[1]
        distance = torch.stack([coef["tx"], coef["ty"]]).norm(dim=0)
        end = float(shift[-1])
        return end / (THRESHOLDS["translate"] * canvas) * _come_back_factor(distance, end)
    if kind in ("rotate", "scale"):
        mean_scale = 1 + (coef["sx"] + coef["sy"]) / 2
        if kind == "rotate":
            series = torch.rad2deg(torch.atan2(coef["rot"], mean_scale))
        else:
            series = torch.log(torch.hypot(mean_scale, coef["rot"]).clamp_min(1e-6))
        end = motion.sign * float(series[-1])
        return end / THRESHOLDS[kind] * _come_back_factor(series, end)
    path = torch.stack([coef["wave_sin"], coef["wave_cos"]], dim=1)  # (F, 2)
    singular = torch.linalg.svdvals(path) if path.shape[0] >= 2 else torch.zeros(2, dtype=path.dtype)
    turning = float(singular[1] / singular[0]) if float(singular[0]) > 0 else 0.0
    if kind == "sway":
        return _both_ways(coef["sway"]) / (THRESHOLDS["sway"] * canvas)
    if kind == "wave":
        amplitude = float(singular[1]) * math.sqrt(2.0 / path.shape[0])
        return amplitude / (THRESHOLDS["wave"] * canvas)
    if kind == "flap":
        unit = extra["flap"]  # coefficients of tips raised by |x - m| (sin theta = 1)
        sine = (path @ unit) / float(unit.pow(2).sum().clamp_min(1e-12))
        angle = torch.rad2deg(torch.asin(sine.clamp(-1.0, 1.0)))
        standing = 1.0 if turning <= STANDING else max(0.0, 1.0 - (turning - STANDING) / STANDING)
        return _both_ways(angle) / THRESHOLDS["flap"] * standing
    if kind == "bounce":
        bottom = -(coef["ty"] + coef["sy"] * extra["height"] / 2)  # the bottom edge's lift, px (up positive)
        hops = sorted(_hops(bottom), reverse=True)
        return hops[1] / (THRESHOLDS["bounce"] * canvas) if len(hops) >= 2 else 0.0
    raise ValueError(f"no detector for motion kind {kind!r}")


def judge_motion(points: torch.Tensor, canvas_size: float = 256.0, motions=MOTIONS) -> dict[str, Any]:
    """Score every vocabulary motion on an animation's control points (never a prior).

    Args:
        points: ``(F, P, 2)`` float, canvas px; frame 0 is the still drawing.
        canvas_size: the canvas side, px (thresholds are fractions of it).
        motions: the vocabulary (:data:`~sketchmotion.toy_prior.vocabulary.MOTIONS`).

    Returns:
        ``{"best": prompt, "scores": {prompt: float}}``: each detector's score in units of its
        threshold (``>= 1``: the clip reads as that motion; see the module docstring); ``best`` is
        the highest-scoring prompt.

    Raises:
        InputError: ``points`` is not ``(F >= 2, P >= 1, 2)``.
    """
    if points.ndim != 3 or points.shape[-1] != 2 or points.shape[0] < 2 or points.shape[1] < 1:
        raise InputError(f"the motion judge needs points (F >= 2, P >= 1, 2), got {tuple(points.shape)}")
    coef, extra = motion_coefficients(points)
    scores = {motion.prompt: round(_score(motion, coef, extra, float(canvas_size)), 4) for motion in motions}
    return {"best": max(scores, key=scores.get), "scores": scores}
