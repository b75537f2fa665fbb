"""Flattening strokes into fine polylines, the geometry both rasterizers draw.

Every cubic segment is cut into ``SPANS_PER_SEGMENT`` equal parameter spans, and each span into
``m`` pieces of equal parameter step; ``m`` is chosen per frame, segment and span, vectorised,
from bounds on the span's own control polygon (output px), see :func:`pieces_per_span`:

* chord error: pieces stay within ``tolerance`` px of the curve (default 0.05 px);
* piece length: no piece is longer than ``max_piece`` px, which bounds the pixel rows and the
  overlapping (pixel, piece) pairs each piece costs (see :mod:`sketchmotion.render.rasterizer`).

Spans whose control hull (which contains the curve) is off the image get one piece. The counts
are integers computed without gradient from the frame's own points: the rendered polyline is a
fixed linear function of the control points between count changes (so gradients are exact), and
rendering frames together or one at a time gives the same polyline. See
:mod:`sketchmotion.conventions` for coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import InputError
from ..geometry.bezier import bernstein, bernstein_derivative

DEFAULT_TOLERANCE = 0.05
"""Default largest distance (output px) between the polyline and the true curve.

Coverage changes by at most ``tolerance / edge`` on a band pixel of a strongly curved stroke.
"""

PIECE_REACH_RATIO = 3.0
"""Default longest piece, in units of the largest ink reach (half width + half edge).

Longer pieces mean fewer pieces, but more (pixel, piece) pairs that a neighbouring piece also
covers; 2-4 reaches measured fastest, 3 is used.
"""



@dataclass
class Polyline:
    """Strokes of ``F`` frames flattened to ``NP`` straight pieces between ``NV`` vertices.

    Everything is in **output px** (canvas px times ``size / canvas_size``). Pieces are sorted by
    frame, and piece ``p`` runs from ``vertices[piece_start[p]]`` to ``vertices[piece_start[p] + 1]``.

    Attributes:
        vertices: ``(NV, 2)`` float, differentiable w.r.t. the input points.
        piece_start: ``(NP,)`` long, index of each piece's first vertex.
        piece_frame: ``(NP,)`` long, frame of each piece.
        piece_stroke: ``(NP,)`` long, stroke of each piece (``0 <= stroke < num_strokes``).
        piece_segment: ``(NP,)`` long, cubic segment each piece belongs to.
        piece_radius: ``(NP,)`` float, half the stroke width in output px, differentiable w.r.t.
            the input widths when those are a tensor.
        piece_opacity: ``(NP,)`` float in [0, 1] (constant: not differentiable).
        num_frames, num_strokes, size: ``F``, ``K`` and the output side in px.
    """

    vertices: torch.Tensor
    piece_start: torch.Tensor
    piece_frame: torch.Tensor
    piece_stroke: torch.Tensor
    piece_segment: torch.Tensor
    piece_radius: torch.Tensor
    piece_opacity: torch.Tensor
    num_frames: int
    num_strokes: int
    size: int

    @property
    def num_pieces(self) -> int:
        return int(self.piece_start.shape[0])


def infer_segment_stroke(segments: torch.Tensor) -> torch.Tensor:
    """``(S,)`` long stroke index of every segment, from shared joints.

    ``segments: (S, 4)`` long. A segment continues the previous one's stroke when it starts on the
    point that one ends on (see :mod:`sketchmotion.conventions`); otherwise it starts a new stroke.
    """
    if segments.shape[0] == 0:
        return torch.zeros(0, dtype=torch.long, device=segments.device)
    starts = torch.ones(segments.shape[0], dtype=torch.long, device=segments.device)
    starts[1:] = (segments[1:, 0] != segments[:-1, 3]).long()
    return torch.cumsum(starts, 0) - 1


def check_inputs(
    points: torch.Tensor,
    segments: torch.Tensor,
    widths: torch.Tensor | float,
    size: int,
    canvas_size: int,
    edge: float,
    opacity: torch.Tensor | None,
    segment_stroke: torch.Tensor | None,
) -> None:
    """Raise :class:`~sketchmotion.errors.InputError` naming the first bad argument."""
    if not isinstance(points, torch.Tensor) or points.dim() != 3 or points.shape[-1] != 2:
        raise InputError(f"points must be a (F, P, 2) tensor, got {getattr(points, 'shape', type(points))}")
    if not points.is_floating_point():
        raise InputError(f"points must be floating point, got {points.dtype}")
    if not isinstance(segments, torch.Tensor) or segments.dim() != 2 or segments.shape[1] != 4:
        raise InputError(f"segments must be a (S, 4) tensor, got {getattr(segments, 'shape', type(segments))}")
    if segments.is_floating_point() or segments.dtype == torch.bool:
        raise InputError(f"segments must be integer indices, got {segments.dtype}")
    num_segments = segments.shape[0]
    if num_segments and (int(segments.min()) < 0 or int(segments.max()) >= points.shape[1]):
        raise InputError(f"segments index outside the {points.shape[1]} points")
    if isinstance(widths, torch.Tensor) and widths.dim() > 0:
        if widths.shape != (num_segments,):
            raise InputError(f"widths must be a scalar or ({num_segments},), got {tuple(widths.shape)}")
        if num_segments and (not torch.isfinite(widths.detach()).all() or float(widths.detach().min()) < 0):
            raise InputError("widths must be finite and non-negative")
    else:
        value = float(widths)
        if not value >= 0 or value == float("inf"):
            raise InputError(f"widths must be finite and non-negative, got {value}")
    if int(size) < 1 or int(size) != size:
        raise InputError(f"size must be a positive integer, got {size}")
    if not canvas_size > 0:
        raise InputError(f"canvas_size must be positive, got {canvas_size}")
    if not (edge > 0 and edge < float("inf")):
        raise InputError(f"edge must be a positive number of px, got {edge}")
    if opacity is not None:
        if opacity.shape != (num_segments,):
            raise InputError(f"opacity must be ({num_segments},), got {tuple(opacity.shape)}")
        if num_segments and not bool(((opacity >= 0) & (opacity <= 1)).all()):
            raise InputError("opacity must lie in [0, 1]")
    if segment_stroke is not None and segment_stroke.shape != (num_segments,):
        raise InputError(f"segment_stroke must be ({num_segments},), got {tuple(segment_stroke.shape)}")


SPANS_PER_SEGMENT = 8
"""Equal parameter spans each cubic is cut into before the per-span piece counts are chosen."""

MAX_PIECES_PER_SPAN = 128
"""Cap on pieces per span: only absurd geometry (control points far outside the canvas) reaches it."""


def pieces_per_span(
    ctrl: torch.Tensor, support: torch.Tensor, size: int, tolerance: float, max_piece: float
) -> torch.Tensor:
    """``(F, S, SPANS_PER_SEGMENT)`` long number of equal-step pieces of every span, at least 1.

    ``ctrl: (F, S, 4, 2)`` output px (no gradient needed); ``support: (S,)`` px, how far ink reaches
    from the curve (half width + half edge); ``tolerance`` and ``max_piece`` in output px.

    Span ``[t0, t1]`` (step ``h``) is the cubic with control points ``B(t0), B(t0) + h B'(t0) / 3,
    B(t1) - h B'(t1) / 3, B(t1)``. Its pieces stay within ``tolerance`` of the curve when
    ``m >= h sqrt(max|B''| / (8 tolerance))`` (``B''`` is linear in ``t``, so its largest norm on
    the span is at an end), and are shorter than ``max_piece`` when ``m >= 3 * (longest edge of
    the span's control polygon) / max_piece``.
    """
    ctrl = torch.nan_to_num(ctrl.detach(), nan=0.0, posinf=1e9, neginf=-1e9)
    spans = SPANS_PER_SEGMENT
    step = 1.0 / spans
    t = torch.linspace(0.0, 1.0, spans + 1, device=ctrl.device, dtype=ctrl.dtype)
    at = torch.einsum("nj,fsjd->fsnd", bernstein(t), ctrl)  # (F, S, spans + 1, 2)
    speed = torch.einsum("nj,fsjd->fsnd", bernstein_derivative(t), ctrl)
    first = ctrl[..., 1:, :] - ctrl[..., :-1, :]
    second = first[..., 1:, :] - first[..., :-1, :]  # (F, S, 2, 2): B'' = 6 ((1 - t) D0 + t D1)
    curvature = 6.0 * torch.einsum("n,fsd->fsnd", 1.0 - t, second[..., 0, :]) + 6.0 * torch.einsum("n,fsd->fsnd", t, second[..., 1, :])
    curvature = curvature.norm(dim=-1)
    by_error = step * torch.sqrt(torch.maximum(curvature[..., :-1], curvature[..., 1:]) / (8.0 * tolerance))
    tangent_start = speed[..., :-1, :] * (step / 3.0)
    tangent_end = speed[..., 1:, :] * (step / 3.0)
    middle = at[..., 1:, :] - at[..., :-1, :] - tangent_start - tangent_end
    longest_edge = torch.maximum(torch.maximum(tangent_start.norm(dim=-1), tangent_end.norm(dim=-1)), middle.norm(dim=-1))
    by_length = 3.0 * longest_edge / max_piece
    count = torch.ceil(torch.maximum(by_error, by_length)).clamp(1, MAX_PIECES_PER_SPAN)
    # the span lies in the hull of its control polygon: off the image, one piece is enough
    hull = torch.stack([at[..., :-1, :], at[..., :-1, :] + tangent_start, at[..., 1:, :] - tangent_end, at[..., 1:, :]], dim=-2)
    lo = hull.amin(dim=-2) - support[:, None, None]
    hi = hull.amax(dim=-2) + support[:, None, None]
    visible = (hi > 0).all(dim=-1) & (lo < size).all(dim=-1)
    return torch.where(visible, count, torch.ones_like(count)).long()


def sample_polyline(
    points: torch.Tensor,
    segments: torch.Tensor,
    widths: torch.Tensor | float,
    size: int,
    *,
    canvas_size: int = 256,
    edge: float = 1.0,
    opacity: torch.Tensor | None = None,
    segment_stroke: torch.Tensor | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_piece: float | None = None,
) -> Polyline:
    """Flatten every frame's cubics into a :class:`Polyline` in output px.

    Args:
        points: ``(F, P, 2)`` float, canvas px.
        segments: ``(S, 4)`` long control-point indices.
        widths: ``(S,)`` or scalar, full stroke width in canvas px.
        size: output side in px; coordinates and widths are scaled by ``size / canvas_size``.
        edge: width of the anti-aliasing band in output px (only used to size pieces).
        opacity: ``(S,)`` in [0, 1] or ``None`` (opaque).
        segment_stroke: ``(S,)`` long, or ``None`` to infer strokes from shared joints.
        tolerance: largest polyline-to-curve distance in output px.
        max_piece: longest piece in output px; default: ``PIECE_REACH_RATIO`` times the largest
            ink reach, which balances the number of pieces against the pairs tested per piece.

    Differentiable w.r.t. ``points`` (through ``vertices``) and tensor ``widths`` (through
    ``piece_radius``); the piece counts are computed without gradient.
    """
    check_inputs(points, segments, widths, size, canvas_size, edge, opacity, segment_stroke)
    if not tolerance > 0:
        raise InputError(f"tolerance must be a positive number of px, got {tolerance}")
    if max_piece is not None and not max_piece > 0:
        raise InputError(f"max_piece must be a positive number of px, got {max_piece}")
    device, dtype = points.device, points.dtype
    segments = segments.to(device=device, dtype=torch.long)
    num_frames, num_segments = points.shape[0], segments.shape[0]
    scale = float(size) / float(canvas_size)
    if isinstance(widths, torch.Tensor) and widths.dim() > 0:
        seg_radius = widths.to(device=device, dtype=dtype) * (0.5 * scale)
    else:
        seg_radius = torch.full((num_segments,), float(widths) * 0.5 * scale, device=device, dtype=dtype)
    if segment_stroke is None:
        segment_stroke = infer_segment_stroke(segments)
    segment_stroke = segment_stroke.to(device=device, dtype=torch.long)
    num_strokes = int(segment_stroke.max()) + 1 if num_segments else 0
    seg_opacity = (
        torch.ones(num_segments, device=device, dtype=dtype)
        if opacity is None
        else opacity.detach().to(device=device, dtype=dtype)
    )

    ctrl = points[:, segments, :] * scale  # (F, S, 4, 2) output px
    support = seg_radius.detach() + 0.5 * edge
    if max_piece is None:
        max_piece = max(PIECE_REACH_RATIO * float(support.max()) if num_segments else 1.0, 1.0)
    counts = pieces_per_span(ctrl, support, size, tolerance, max_piece).reshape(-1)  # (F*S*spans,)

    # rows = (frame, segment, span), in that order; a row of m pieces has vertices at
    # t = (span + j / m) / spans, j < m, and the last span of a segment also has t = 1
    spans = SPANS_PER_SEGMENT
    num_fs = num_frames * num_segments
    rows = torch.arange(counts.shape[0], device=device)
    span_idx = rows % spans
    vertex_counts = counts + (span_idx == spans - 1).long()
    vertex_row = torch.repeat_interleave(rows, vertex_counts)
    vertex_first = torch.cumsum(vertex_counts, 0) - vertex_counts
    local = torch.arange(vertex_row.shape[0], device=device) - vertex_first[vertex_row]
    t = (span_idx[vertex_row].to(dtype) + local.to(dtype) / counts[vertex_row].to(dtype)) / spans
    basis = bernstein(t)  # (NV, 4)
    vertex_fs = torch.div(vertex_row, spans, rounding_mode="floor")
    vertices = torch.einsum("vj,vjd->vd", basis, ctrl.reshape(num_fs, 4, 2)[vertex_fs])

    # pieces: vertex i -> i + 1; every (frame, segment) before a piece added one end vertex
    piece_fs = torch.div(torch.repeat_interleave(rows, counts), spans, rounding_mode="floor")
    piece_start = torch.arange(piece_fs.shape[0], device=device) + piece_fs
    piece_segment = piece_fs % max(num_segments, 1)
    return Polyline(
        vertices=vertices,
        piece_start=piece_start,
        piece_frame=torch.div(piece_fs, max(num_segments, 1), rounding_mode="floor"),
        piece_stroke=segment_stroke[piece_segment],
        piece_segment=piece_segment,
        piece_radius=seg_radius[piece_segment],
        piece_opacity=seg_opacity[piece_segment],
        num_frames=num_frames,
        num_strokes=num_strokes,
        size=int(size),
    )
