"""Exact conversions of SVG segments to cubic Béziers, elliptical arcs, tight bounds, subdivision.

Everything here works on float64 numpy arrays at load time (not per optimisation step). Cubic
control points are ``(..., 4, 2)`` (x before y, see :mod:`sketchmotion.conventions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

QUARTER_TURN = math.pi / 2.0


def line_to_cubic(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The straight segment ``start -> end`` as an exactly equivalent cubic: ``(4, 2)``.

    Handles at 1/3 and 2/3 keep the parametrisation uniform (speed constant along the line).
    """
    # plain floats: the reader builds one per line command, and this is 4x faster than array maths
    x0, y0, x1, y1 = float(start[0]), float(start[1]), float(end[0]), float(end[1])
    step_x, step_y = (x1 - x0) / 3.0, (y1 - y0) / 3.0
    return np.array([[x0, y0], [x0 + step_x, y0 + step_y], [x1 - step_x, y1 - step_y], [x1, y1]])


def quadratic_to_cubic(start: np.ndarray, control: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Degree elevation of a quadratic Bézier (exact): ``(4, 2)``."""
    start, control, end = (np.asarray(v, float) for v in (start, control, end))
    return np.stack([start, start + 2.0 / 3.0 * (control - start), end + 2.0 / 3.0 * (control - end), end])


def quarter_pieces(delta: float) -> int:
    """The fewest cubic pieces of an arc turning ``delta`` rad: one per started quarter turn (at least 1)."""
    return max(1, math.ceil(abs(delta) / QUARTER_TURN - 1e-9))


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
        pieces = quarter_pieces(self.delta)
        while pieces < max_pieces and stretch * unit_arc_error(self.delta / pieces) > tolerance_px:
            pieces *= 2
        return pieces

    def to_cubics(self, pieces: int | None = None) -> np.ndarray:
        """``(n, 4, 2)`` cubic pieces of equal angle (default: one per started quarter turn)."""
        if pieces is None:
            pieces = quarter_pieces(self.delta)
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


def _arc_arrays(arcs: Sequence[EllipticalArc]) -> tuple[np.ndarray, ...]:
    """Fields of ``A`` arcs as arrays: ellipse matrices ``(A, 2, 2)``, centres, starts, ends ``(A, 2)``, theta1, delta ``(A,)``."""
    rotation = np.array([arc.rotation for arc in arcs], float)
    radii = np.array([arc.radii for arc in arcs], float).reshape(-1, 2)
    cos_r, sin_r = np.cos(rotation), np.sin(rotation)
    matrices = np.stack([np.stack([cos_r, -sin_r], -1), np.stack([sin_r, cos_r], -1)], -2) * radii[:, None, :]
    centres = np.array([arc.center for arc in arcs], float).reshape(-1, 2)
    starts = np.array([arc.start for arc in arcs], float).reshape(-1, 2)
    ends = np.array([arc.end for arc in arcs], float).reshape(-1, 2)
    theta1 = np.array([arc.theta1 for arc in arcs], float)
    delta = np.array([arc.delta for arc in arcs], float)
    return matrices, centres, starts, ends, theta1, delta


def arc_piece_counts(
    arcs: Sequence[EllipticalArc], linear: np.ndarray, units_to_px: float, tolerance_px: float, max_pieces: int = 4096
) -> np.ndarray:
    """:meth:`EllipticalArc.pieces_needed` of ``A`` arcs at once: ``(A,)`` int64 piece counts.

    ``linear``: ``(2, 2)`` map from the arcs' coordinates to source units; ``units_to_px``: canvas
    px per source unit.
    """
    if not arcs:
        return np.zeros(0, np.int64)
    matrices, _, _, _, _, delta = _arc_arrays(arcs)
    pieces = np.maximum(1, np.ceil(np.abs(delta) / QUARTER_TURN - 1e-9)).astype(np.int64)
    with np.errstate(all="ignore"):  # an arc beyond the float range gets max_pieces; its coordinates are refused later
        stretch = np.linalg.norm(linear @ matrices, ord=2, axis=(-2, -1)) * units_to_px
        while True:
            quarter = np.abs(delta / pieces) / 4.0
            error = 2.0 * np.sin(quarter) ** 6 / (27.0 * np.cos(quarter) ** 2)
            more = (pieces < max_pieces) & (stretch * error > tolerance_px)
            if not more.any():
                return pieces
            pieces = np.where(more, pieces * 2, pieces)


def arcs_to_cubics(arcs: Sequence[EllipticalArc], pieces: np.ndarray) -> np.ndarray:
    """:meth:`EllipticalArc.to_cubics` of ``A`` arcs at once: ``(sum(pieces), 4, 2)``, arc after arc.

    ``pieces``: ``(A,)`` pieces of equal angle per arc. Each arc's first and last points are its
    exact ``start`` and ``end``.
    """
    pieces = np.asarray(pieces, np.int64)
    if not arcs:
        return np.zeros((0, 4, 2))
    matrices, centres, starts, ends, theta1, delta = _arc_arrays(arcs)
    owner = np.repeat(np.arange(len(arcs)), pieces)  # (M,) the arc of every piece
    first = np.cumsum(pieces) - pieces  # (A,) index of each arc's first piece
    within = np.arange(owner.shape[0]) - first[owner]
    count, turn, start_angle = pieces[owner], delta[owner], theta1[owner]
    angle0 = start_angle + turn * within / count
    angle1 = start_angle + turn * (within + 1) / count
    handle = (4.0 / 3.0 * np.tan(turn / count / 4.0))[:, None]
    point0 = np.stack([np.cos(angle0), np.sin(angle0)], -1)
    point1 = np.stack([np.cos(angle1), np.sin(angle1)], -1)
    tangent0 = np.stack([-point0[:, 1], point0[:, 0]], -1)
    tangent1 = np.stack([-point1[:, 1], point1[:, 0]], -1)
    unit = np.stack([point0, point0 + handle * tangent0, point1 - handle * tangent1, point1], 1)  # (M, 4, 2)
    with np.errstate(all="ignore"):  # an ellipse beyond the float range gives inf, which the reader refuses
        ctrl = np.einsum("mkj,mij->mki", unit, matrices[owner]) + centres[owner][:, None, :]
    ctrl[first, 0] = starts
    ctrl[first + pieces - 1, 3] = ends
    return ctrl


ARC_FLAT_RATIO = 2e-6
"""A small arc whose half chord is below this fraction of its radii is drawn as its chord: its
sagitta is under 1e-6 of the chord, and its centre would lie so far away that points computed
from it lose the chord to rounding."""


def arc_from_endpoints(
    start: np.ndarray,
    end: np.ndarray,
    radius_x: float,
    radius_y: float,
    rotation_deg: float,
    large_arc: bool,
    sweep: bool,
) -> EllipticalArc | np.ndarray | None:
    """SVG endpoint arc parameters -> :class:`EllipticalArc` (F.6.5, F.6.6 out-of-range radii).

    Returns ``None`` when ``start == end`` (the SVG spec omits such an arc) and a straight line
    (a ``(4, 2)`` cubic, :func:`line_to_cubic`) when the arc is one: zero radii (F.6.2), radii so
    out of proportion to each other that no float ellipse has them, or a small arc of radii far
    larger than its chord (:data:`ARC_FLAT_RATIO`). Radii too small to reach the end point are
    scaled up (F.6.6.3), however small. Any finite input gives finite angles and a finite centre
    or radii unless the result itself lies beyond the float range (then ``inf``, which the caller
    refuses); nothing raises.

    The centre is solved on the unit circle the ellipse maps to (coordinates divided by the radii,
    then normalised by the half chord), so neither tiny nor huge radii overflow a square.
    """
    x1, y1 = float(start[0]), float(start[1])
    x2, y2 = float(end[0]), float(end[1])
    if x1 == x2 and y1 == y2:
        return None
    rx, ry = abs(float(radius_x)), abs(float(radius_y))

    def line() -> np.ndarray:
        return line_to_cubic(np.array([x1, y1]), np.array([x2, y2]))

    if not (rx > 0.0 and ry > 0.0 and math.isfinite(rx) and math.isfinite(ry)):
        return line()
    aspect = rx / ry  # inf or 0 when the radii differ by more than the float range
    if not (aspect > 0.0 and math.isfinite(aspect)):
        return line()
    phi = math.radians(float(rotation_deg) % 360.0)
    cos_p, sin_p = math.cos(phi), math.sin(phi)
    dx, dy = x1 / 2.0 - x2 / 2.0, y1 / 2.0 - y2 / 2.0  # the half chord (halved first: no overflow)
    half_chord = math.hypot(dx, dy)
    if not (half_chord > 0.0 and math.isfinite(half_chord)):  # closer than floats resolve, or farther than they reach
        return line()
    # The half chord in the ellipse's axes, as a unit vector (ux, uy) times its length.
    ux = (cos_p * dx + sin_p * dy) / half_chord
    uy = (-sin_p * dx + cos_p * dy) / half_chord
    # On the unit circle (coordinates / radii) the half chord points along (ux, uy * aspect) and is
    # root_lam long: F.6.6's Lambda is root_lam squared. Products, not powers: they give inf, not OverflowError.
    direction = math.hypot(ux, uy * aspect)
    dir_x, dir_y = ux / direction, uy * aspect / direction
    root_lam = half_chord / rx * direction
    if root_lam >= 1.0:
        # F.6.6: radii too small to reach the end point are scaled up until they just do (the
        # scaled radii in a form that neither overflows nor divides by a tiny radius).
        rx, ry = half_chord * direction, half_chord * (direction / aspect)  # inf only if the ellipse itself is beyond floats
        root_lam, centre_dist = 1.0, 0.0
    else:
        if root_lam < ARC_FLAT_RATIO and not large_arc:
            return line()
        centre_dist = math.sqrt((1.0 - root_lam) * (1.0 + root_lam))
    if large_arc == sweep:
        centre_dist = -centre_dist
    # Unit-circle coordinates relative to the chord's midpoint: end points ±p, centre c.
    px, py = root_lam * dir_x, root_lam * dir_y
    cx_u, cy_u = centre_dist * dir_y, -centre_dist * dir_x
    theta1 = math.atan2(py - cy_u, px - cx_u)
    theta2 = math.atan2(-py - cy_u, -px - cx_u)
    delta = (theta2 - theta1) % (2.0 * math.pi)
    if not sweep:
        delta -= 2.0 * math.pi
    if abs(delta) < 1e-15:  # numerically coincident angles of distinct points: a full turn is not meant
        delta = 0.0
    cxp, cyp = (rx * cx_u, ry * cy_u) if centre_dist else (0.0, 0.0)  # not inf * 0 for radii beyond the float range
    cx = cos_p * cxp - sin_p * cyp + (x1 / 2.0 + x2 / 2.0)
    cy = sin_p * cxp + cos_p * cyp + (y1 / 2.0 + y2 / 2.0)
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
    with np.errstate(all="ignore"):  # a root that overflows or is undefined is not finite: dropped below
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
