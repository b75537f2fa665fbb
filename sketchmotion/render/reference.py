"""Dense reference rasterizer: every pixel against every piece, plain autograd, no culling.

It draws the same polyline (:func:`~sketchmotion.render.polyline.sample_polyline`) with the same
profile and compositing as :func:`~sketchmotion.render.rasterize`, so the two agree to rounding;
it exists to test the culled rasterizer and to measure what culling saves. Memory grows as
``F x H x W x K x (pieces of the longest stroke)``: use small scenes or few frames.
"""

from __future__ import annotations

import torch

from .polyline import DEFAULT_TOLERANCE, sample_polyline
from .profile import stroke_clearance


def rasterize_dense(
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
    rows: tuple[int, int] | None = None,
) -> torch.Tensor:
    """Same arguments and result as :func:`~sketchmotion.render.rasterize`: ``(F, size, size)``.

    ``rows = (first, end)`` renders only those pixel rows, ``(F, end - first, size)``: the same
    values, in bounded memory (a benchmark sums losses over row blocks). Differentiable through
    autograd w.r.t. ``points`` and tensor ``widths``.
    """
    poly = sample_polyline(
        points, segments, widths, size, canvas_size=canvas_size, edge=edge, opacity=opacity,
        segment_stroke=segment_stroke, tolerance=tolerance,
    )
    device, dtype = poly.vertices.device, poly.vertices.dtype
    num_frames, num_strokes = poly.num_frames, poly.num_strokes
    row_first, row_end = (0, size) if rows is None else (int(rows[0]), int(rows[1]))
    num_rows = row_end - row_first
    if poly.num_pieces == 0 or num_frames == 0:
        return poly.vertices.sum() * 0.0 + torch.zeros(num_frames, num_rows, size, device=device, dtype=dtype)

    # lay pieces out as (F, K, M): rank of each piece within its (frame, stroke) group
    group = poly.piece_frame * num_strokes + poly.piece_stroke
    order = torch.argsort(group, stable=True)
    sorted_group = group[order]
    group_size = torch.bincount(sorted_group, minlength=num_frames * num_strokes)
    group_first = torch.cumsum(group_size, 0) - group_size
    rank = torch.empty_like(order)
    rank[order] = torch.arange(order.shape[0], device=device) - group_first[sorted_group]
    width = int(group_size.max())
    slot = group * width + rank

    start = poly.vertices.new_zeros(num_frames * num_strokes * width, 2).index_copy(0, slot, poly.vertices[poly.piece_start])
    end = poly.vertices.new_zeros(num_frames * num_strokes * width, 2).index_copy(0, slot, poly.vertices[poly.piece_start + 1])
    radius = poly.piece_radius.new_zeros(num_frames * num_strokes * width).index_copy(0, slot, poly.piece_radius)
    opacity_ = poly.piece_opacity.new_zeros(num_frames * num_strokes * width).index_copy(0, slot, poly.piece_opacity)
    present = torch.zeros(num_frames * num_strokes * width, dtype=torch.bool, device=device)
    present[slot] = True
    shape = (num_frames, 1, num_strokes, width)
    start, end = start.view(*shape, 2), end.view(*shape, 2)

    centres = torch.arange(size, device=device, dtype=dtype) + 0.5
    yy, xx = torch.meshgrid(centres[row_first:row_end], centres, indexing="ij")
    pixel = torch.stack([xx.reshape(-1), yy.reshape(-1)], dim=-1)[None, :, None, None, :]  # (1, HW, 1, 1, 2)
    u = end - start
    w = pixel - start  # (F, HW, K, M, 2)
    t = ((w * u).sum(-1) / (u * u).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    dist2 = (w - t[..., None] * u).pow(2).sum(-1)
    dist2 = torch.where(present.view(shape), dist2, torch.full_like(dist2, float("inf")))
    nearest = dist2.min(dim=-1)  # per (frame, pixel, stroke); every group has at least one piece
    # clamped so that sqrt has a finite derivative (coverage is flat on the centre line anyway)
    dist = nearest.values.clamp_min(1e-30).sqrt()
    index = nearest.indices[..., None]
    stroke_radius = torch.gather(radius.view(shape).expand(-1, num_rows * size, -1, -1), 3, index)[..., 0]
    stroke_opacity = torch.gather(opacity_.view(shape).expand(-1, num_rows * size, -1, -1), 3, index)[..., 0]
    clear = (1.0 - stroke_opacity) + stroke_opacity * stroke_clearance(dist, stroke_radius, edge)
    return (1.0 - clear.prod(dim=-1)).view(num_frames, num_rows, size)
