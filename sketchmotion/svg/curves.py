"""Exact conversions of SVG segments to cubic Béziers, elliptical arcs, tight bounds, subdivision.

Everything here works on float64 numpy arrays at load time (not per optimisation step). Cubic
control points are ``(..., 4, 2)`` (x before y, see :mod:`sketchmotion.conventions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

QUARTER_TURN = math.pi / 2.0


def line_to_cubic(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The straight segment ``start -> end`` as an exactly equivalent cubic: ``(4, 2)``.

    Handles at 1/3 and 2/3 keep the parametrisation uniform (speed constant along the line).
    """
    start, end = np.asarray(start, float), np.asarray(end, float)
    return np.stack([start, start + (end - start) / 3.0, end - (end - start) / 3.0, end])


def quadratic_to_cubic(start: np.ndarray, control: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Degree elevation of a quadratic Bézier (exact): ``(4, 2)``."""
    start, control, end = (np.asarray(v, float) for v in (start, control, end))
    return np.stack([start, start + 2.0 / 3.0 * (control - start), end + 2.0 / 3.0 * (control - end), end])


def unit_arc_error(angle: float) -> float:
    """Largest radial error of the standard cubic approximation of a unit-circle arc of ``angle`` rad.

    The approximation uses handles of length ``4/3 tan(angle/4)``; its error is
    ``2 sin^6(a/4) / (27 cos^2(a/4))`` (2.7e-4 of the radius for a quarter turn).
    """
    quarter = abs(angle) / 4.0
    return 2.0 * math.sin(quarter) ** 6 / (27.0 * math.cos(quarter) ** 2)


@dataclass(frozen=True)
class EllipticalArc:
    """An elliptical arc in centre parametrisation (SVG implementation notes, F.6.5).

    Points are ``center + R(rotation) @ diag(radii) @ (cos θ, sin θ)`` for θ from ``theta1`` to
    ``theta1 + delta`` (radians; positive ``delta`` turns clockwise on screen since y points down).
    ``start``/``end`` are the exact end points, kept so joints stay bit-identical to their neighbours.
    """

    center: tuple[float, float]
    radii: tuple[float, float]
    rotation: float
    theta1: float
    delta: float
    start: tuple[float, float]
    end: tuple[float, float]

    def ellipse_matrix(self) -> np.ndarray:
        """``(2, 2)`` map from the unit circle to the ellipse (rotation times radii)."""
        cos_r, sin_r = math.cos(self.rotation), math.sin(self.rotation)
        rot = np.array([[cos_r, -sin_r], [sin_r, cos_r]])
        return rot @ np.diag(self.radii)

    def pieces_needed(self, linear: np.ndarray, units_to_px: float, tolerance_px: float, max_pieces: int = 4096) -> int:
        """How many cubic pieces keep the error under ``tolerance_px`` once drawn through ``linear``.

        ``linear``: ``(2, 2)`` linear part of the map from the arc's coordinates to source units,
        ``units_to_px``: canvas px per source unit. Never fewer pieces than quarter turns: every
        piece spans at most 90°. The bound holds because an affine map stretches distances by at
        most its largest singular value.
        """
        stretch = float(np.linalg.norm(linear @ self.ellipse_matrix(), ord=2)) * units_to_px
        pieces = max(1, math.ceil(abs(self.delta) / QUARTER_TURN - 1e-9))
        while pieces < max_pieces and stretch * unit_arc_error(self.delta / pieces) > tolerance_px:
            pieces *= 2
        return pieces

    def to_cubics(self, pieces: int | None = None) -> np.ndarray:
        """``(n, 4, 2)`` cubic pieces of equal angle (default: one per started quarter turn)."""
        if pieces is None:
            pieces = max(1, math.ceil(abs(self.delta) / QUARTER_TURN - 1e-9))
        angles = self.theta1 + self.delta * np.arange(pieces + 1) / pieces
        step = self.delta / pieces
        handle = 4.0 / 3.0 * math.tan(step / 4.0)
        cos_a, sin_a = np.cos(angles), np.sin(angles)
        on_circle = np.stack([cos_a, sin_a], axis=-1)  # (n+1, 2)
        tangent = np.stack([-sin_a, cos_a], axis=-1)
        unit = np.stack(
            [on_circle[:-1], on_circle[:-1] + handle * tangent[:-1], on_circle[1:] - handle * tangent[1:], on_circle[1:]],
            axis=1,
        )  # (n, 4, 2)
        ctrl = unit @ self.ellipse_matrix().T + np.asarray(self.center)
        ctrl[0, 0] = self.start
        ctrl[-1, 3] = self.end
        return ctrl

    def point(self, theta: np.ndarray) -> np.ndarray:
        """Exact points ``(N, 2)`` on the ellipse at parameter angles ``theta: (N,)`` (for checks)."""
        theta = np.asarray(theta, float)
        unit = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return unit @ self.ellipse_matrix().T + np.asarray(self.center)


def arc_from_endpoints(
    start: np.ndarray,
    end: np.ndarray,
    radius_x: float,
    radius_y: float,
    rotation_deg: float,
    large_arc: bool,
    sweep: bool,
) -> EllipticalArc | None:
    """SVG endpoint arc parameters -> :class:`EllipticalArc` (F.6.5 and F.6.6 out-of-range radii).

    Returns ``None`` when ``start == end`` (the SVG spec omits such an arc). Zero radii must be
    handled by the caller (they mean a straight line).
    """
    x1, y1 = float(start[0]), float(start[1])
    x2, y2 = float(end[0]), float(end[1])
    if x1 == x2 and y1 == y2:
        return None
    rx, ry = abs(radius_x), abs(radius_y)
    phi = math.radians(rotation_deg % 360.0)
    cos_p, sin_p = math.cos(phi), math.sin(phi)
    dx, dy = (x1 - x2) / 2.0, (y1 - y2) / 2.0
    x1p = cos_p * dx + sin_p * dy
    y1p = -sin_p * dx + cos_p * dy
    # F.6.6: radii too small to reach the end point are scaled up uniformly.
    lam = (x1p / rx) ** 2 + (y1p / ry) ** 2
    if lam > 1.0:
        scale = math.sqrt(lam)
        rx, ry = rx * scale, ry * scale
    num = rx * rx * ry * ry - rx * rx * y1p * y1p - ry * ry * x1p * x1p
    den = rx * rx * y1p * y1p + ry * ry * x1p * x1p
    coef = math.sqrt(max(0.0, num / den)) if den > 0 else 0.0
    if large_arc == sweep:
        coef = -coef
    cxp = coef * rx * y1p / ry
    cyp = -coef * ry * x1p / rx
    cx = cos_p * cxp - sin_p * cyp + (x1 + x2) / 2.0
    cy = sin_p * cxp + cos_p * cyp + (y1 + y2) / 2.0
    theta1 = math.atan2((y1p - cyp) / ry, (x1p - cxp) / rx)
    theta2 = math.atan2((-y1p - cyp) / ry, (-x1p - cxp) / rx)
    delta = (theta2 - theta1) % (2.0 * math.pi)
    if not sweep:
        delta -= 2.0 * math.pi
    if abs(delta) < 1e-15:  # numerically coincident angles of distinct points: a full turn is not meant
        delta = 0.0
    return EllipticalArc((cx, cy), (rx, ry), phi, theta1, delta, (x1, y1), (x2, y2))


def ellipse_arc(center: tuple[float, float], radii: tuple[float, float], theta1: float, delta: float) -> EllipticalArc:
    """An axis-aligned arc given by its centre, radii and angles (circles, ellipses, rounded corners)."""
    cx, cy = center
    rx, ry = radii
    start = (cx + rx * math.cos(theta1), cy + ry * math.sin(theta1))
    theta2 = theta1 + delta
    end = (cx + rx * math.cos(theta2), cy + ry * math.sin(theta2))
    return EllipticalArc((cx, cy), (rx, ry), 0.0, theta1, delta, start, end)


def cubic_eval(ctrl: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of cubics. ``ctrl: (N, 4, 2)``, ``t: (T,)`` or ``(N, T)`` -> ``(N, T, 2)``."""
    t = np.asarray(t, float)
    if t.ndim == 1:
        t = np.broadcast_to(t, (ctrl.shape[0], t.shape[0]))
    s = 1.0 - t
    basis = np.stack([s**3, 3 * s * s * t, 3 * s * t * t, t**3], axis=-1)  # (N, T, 4)
    return np.einsum("ntj,njd->ntd", basis, ctrl)


def cubic_bounds(ctrl: np.ndarray) -> tuple[float, float, float, float]:
    """Tight bounding box ``(min_x, min_y, max_x, max_y)`` of the curves (not of the control polygon).

    ``ctrl: (N, 4, 2)``. Extremes are at the ends or where the derivative (a quadratic) vanishes.
    """
    p0, p1, p2, p3 = ctrl[:, 0], ctrl[:, 1], ctrl[:, 2], ctrl[:, 3]
    a = p3 - 3.0 * p2 + 3.0 * p1 - p0  # derivative / 3 = a t^2 + b t + c
    b = 2.0 * (p2 - 2.0 * p1 + p0)
    c = p1 - p0
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
        quad = np.abs(a) > 1e-12 * (np.abs(b) + np.abs(c) + 1e-300)
        r1 = np.where(quad, (-b + disc) / (2.0 * a), -c / b)
        r2 = np.where(quad, (-b - disc) / (2.0 * a), -c / b)
    candidates = np.concatenate([np.zeros_like(r1[:, :1]), np.ones_like(r1[:, :1]), r1, r2], axis=1)  # (N, 4): t_x1, t_y1, ...
    candidates = np.where(np.isfinite(candidates), np.clip(candidates, 0.0, 1.0), 0.0)
    pts = cubic_eval(ctrl, candidates)  # (N, 6, 2)
    return float(pts[..., 0].min()), float(pts[..., 1].min()), float(pts[..., 0].max()), float(pts[..., 1].max())


def cubic_lengths(ctrl: np.ndarray, samples: int = 64) -> np.ndarray:
    """Arc length ``(N,)`` of cubics, from a fine polyline (a slight underestimate, < 1e-3 relative)."""
    t = np.linspace(0.0, 1.0, samples + 1)
    pts = cubic_eval(ctrl, t)
    return np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1)


def split_cubic(ctrl: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau split of one cubic ``(4, 2)`` at ``t``: two cubics that trace the same curve."""
    p01 = ctrl[0] + t * (ctrl[1] - ctrl[0])
    p12 = ctrl[1] + t * (ctrl[2] - ctrl[1])
    p23 = ctrl[2] + t * (ctrl[3] - ctrl[2])
    p012 = p01 + t * (p12 - p01)
    p123 = p12 + t * (p23 - p12)
    mid = p012 + t * (p123 - p012)
    return np.stack([ctrl[0], p01, p012, mid]), np.stack([mid, p123, p23, ctrl[3]])


def split_cubic_at(ctrl: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """Split one cubic ``(4, 2)`` at increasing parameters ``ts`` in (0, 1): ``(len(ts) + 1, 4, 2)``."""
    pieces = []
    rest = ctrl
    done = 0.0
    for t in ts:
        local = (t - done) / (1.0 - done)
        head, rest = split_cubic(rest, local)
        pieces.append(head)
        done = t
    pieces.append(rest)
    out = np.stack(pieces)
    out[-1, 3] = ctrl[3]  # keep the end point bit-identical for the next segment's joint
    return out


def pieces_for_length(ctrl: np.ndarray, max_length: float) -> np.ndarray:
    """``(N,)`` number of pieces each cubic needs so that no piece is longer than ``max_length``."""
    lengths = cubic_lengths(ctrl)
    # A 2 % slack absorbs the error of placing the cuts by a sampled arc length.
    return np.maximum(1, np.ceil(lengths / (0.98 * max_length))).astype(np.int64)


def subdivide_cubics(ctrl: np.ndarray, max_length: float) -> np.ndarray:
    """Split cubics by de Casteljau until no piece is longer (in arc length) than ``max_length``.

    ``ctrl: (N, 4, 2)`` consecutive segments of one stroke -> ``(M, 4, 2)``, ``M >= N``; the
    shape is unchanged and consecutive pieces share their joints exactly. Cuts are placed at equal
    arc length, so the pieces of one segment have about the same length.
    """
    counts = pieces_for_length(ctrl, max_length)
    if int(counts.max(initial=1)) == 1:
        return ctrl
    t = np.linspace(0.0, 1.0, 257)
    out: list[np.ndarray] = []
    for seg_idx in range(ctrl.shape[0]):
        if counts[seg_idx] == 1:
            out.append(ctrl[seg_idx : seg_idx + 1])
            continue
        pts = cubic_eval(ctrl[seg_idx : seg_idx + 1], t)[0]
        cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=-1))])
        targets = cumulative[-1] * np.arange(1, counts[seg_idx]) / counts[seg_idx]
        cuts = np.interp(targets, cumulative, t)
        pieces = split_cubic_at(ctrl[seg_idx], cuts)
        # A piece that is still too long (a sampled length is slightly short near cusps) is halved.
        while True:
            long = np.flatnonzero(cubic_lengths(pieces, 256) > max_length)
            if long.size == 0:
                break
            piece_idx = int(long[0])
            head, tail = split_cubic(pieces[piece_idx], 0.5)
            pieces = np.concatenate([pieces[:piece_idx], head[None], tail[None], pieces[piece_idx + 1 :]])
        out.append(pieces)
    return np.concatenate(out)
