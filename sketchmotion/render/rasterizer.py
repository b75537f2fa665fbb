"""Differentiable, culled stroke rasterizer in pure PyTorch (CPU, CUDA and MPS alike).

What it draws (see :mod:`sketchmotion.render.profile` for the edge profile):

* every stroke is flattened to a fine polyline (:mod:`sketchmotion.render.polyline`); a pixel's
  coverage by a stroke comes from its distance to the **nearest piece of that stroke** (a minimum
  over the stroke's own pieces), so joints and self-overlaps are not inked twice and caps and
  joins come out round, as an SVG renderer draws ``stroke-linecap="round"``;
* strokes are composited as ``ink = 1 - prod_k (1 - a_k)`` with ``a_k = opacity_k * coverage_k``.
  For black ink over white this is exactly what an SVG renderer's source-over blending produces,
  whatever the stroke order, so edges where strokes cross match the export renderer. It also
  keeps a gradient for every stroke that touches a pixel (``d ink / d a_k = prod_{j != k}
  (1 - a_j)``), where ``max`` would hand it to one stroke only and undercount overlapping edges.

How it stays cheap (the dense alternative is F x pixels x pieces):

* a piece inks the pixels within its reach ``r + edge / 2`` (a stadium). On each pixel row that
  set is one interval of columns, computed in closed form, so only the (pixel, piece) pairs that
  carry ink are ever enumerated: culling is exact, not approximate, and the work grows with ink
  pixels (times the few pieces that overlap near each pixel), not with pixels x strokes;
* those rows are ragged, each piece's own (its box clipped to the image): a stroke flung far
  outside the canvas makes a few long pieces across the image, and they cost their own rows, not
  as many rows again for every other piece (padded to the tallest, such a step cost 10x);
* pairs are binned into one dense buffer per (frame, stroke) over that stroke's pixel box, where
  a scatter-min keeps the nearest piece of the stroke per pixel;
* the forward runs without autograd; only pixels in the anti-aliasing band have a non-zero
  derivative, so the hand-written backward is a gather of the image gradient at those entries and
  a scatter-add onto the polyline vertices (and radii). Autograd carries it on from the vertices
  to the control points (a fixed Bernstein combination);
* work is chunked over frames so that the pairs and buffers of a chunk stay under ``pair_budget``.

The cull set is recomputed from the current points on every call, without gradient.
"""

from __future__ import annotations

import torch

from .polyline import DEFAULT_TOLERANCE, Polyline, sample_polyline
from .profile import profile_with_derivatives

DEFAULT_PAIR_BUDGET = 1 << 19
"""Most (pixel, piece) pairs, and buffer entries, handled at once (4 MB per int64 temporary).

Measured on 24 frames of 40 strokes: 2**18 to 2**20 run equally fast (smaller chunks stay in
cache), 2**21 is 15 % slower and its peak memory 25 MB higher."""

_NO_PIECE = torch.iinfo(torch.int64).max


def rasterize(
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
    pair_budget: int = DEFAULT_PAIR_BUDGET,
) -> torch.Tensor:
    """Render strokes to anti-aliased ink coverage, differentiably.

    Args:
        points: ``(F, P, 2)`` float, canvas px (x before y, y down; see conventions). Its dtype
            and device are used throughout.
        segments: ``(S, 4)`` long, control-point indices of every cubic segment.
        widths: ``(S,)`` tensor or a number, full stroke width in canvas px.
        size: output side ``H = W`` in px; points and widths are scaled by ``size / canvas_size``.
        canvas_size: side of the canvas the points are given in, px.
        edge: width of the anti-aliasing band (a linear ramp across the stroke border) in
            **output** px. Gradients reach only ``edge / 2`` beyond a stroke's border, so a larger
            edge (e.g. 2-4 px early in an optimisation, then 1) lets strokes feel image gradients
            from farther away. 1 matches an SVG renderer.
        opacity: ``(S,)`` in [0, 1], or ``None`` for opaque strokes; not differentiable.
            Segments of one stroke should share width and opacity (a pixel takes those of the
            stroke's piece nearest to it).
        segment_stroke: ``(S,)`` long stroke of every segment; ``None`` infers strokes from shared
            joints (a segment starting on the previous segment's end point continues its stroke).
        tolerance: largest polyline-to-curve distance in output px.
        pair_budget: most (pixel, piece) pairs handled at once (bounds memory; frames are chunked).

    Returns:
        ``(F, size, size)`` coverage in [0, 1] (1 = full ink). Differentiable w.r.t. ``points``
        and w.r.t. ``widths`` when it is a tensor; exact derivatives of what is rendered.
    """
    poly = sample_polyline(
        points,
        segments,
        widths,
        size,
        canvas_size=canvas_size,
        edge=edge,
        opacity=opacity,
        segment_stroke=segment_stroke,
        tolerance=tolerance,
    )
    return rasterize_polyline(poly, edge=edge, pair_budget=pair_budget)


def rasterize_polyline(poly: Polyline, *, edge: float = 1.0, pair_budget: int = DEFAULT_PAIR_BUDGET) -> torch.Tensor:
    """Render a :class:`~sketchmotion.render.polyline.Polyline` to ``(F, size, size)`` coverage.

    Differentiable w.r.t. ``poly.vertices`` and ``poly.piece_radius``.
    """
    size = poly.size
    if poly.num_pieces == 0 or poly.num_frames == 0:
        # keep the graph connected so that backward through an empty scene gives zero gradients
        zero = poly.vertices.sum() * 0.0 + poly.piece_radius.sum() * 0.0
        return zero + poly.vertices.new_zeros(poly.num_frames, size, size)
    return _PolylineCoverage.apply(
        poly.vertices,
        poly.piece_radius,
        poly.piece_start,
        poly.piece_frame,
        poly.piece_stroke,
        poly.piece_opacity,
        poly.num_frames,
        poly.num_strokes,
        size,
        float(edge),
        int(pair_budget),
    )


class _PolylineCoverage(torch.autograd.Function):
    """Coverage of polylines with a hand-written backward (a gather/scatter over the AA band)."""

    @staticmethod
    def forward(ctx, vertices, piece_radius, piece_start, piece_frame, piece_stroke, piece_opacity,
                num_frames, num_strokes, size, edge, pair_budget):
        coverage, band = _forward(
            vertices.detach(), piece_radius.detach(), piece_start, piece_frame, piece_stroke,
            piece_opacity, num_frames, num_strokes, size, edge, pair_budget,
        )
        ctx.save_for_backward(piece_start, *band)
        ctx.shapes = (vertices.shape, piece_radius.shape)
        return coverage

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_coverage):
        piece_start, pixel, piece, weight_d, weight_r, t, normal = ctx.saved_tensors
        vertex_shape, radius_shape = ctx.shapes
        grad_vertices = grad_radius = None
        # d loss / d coverage_k of each band entry, already times d ink / d coverage_k
        grad_c = grad_coverage.reshape(-1).index_select(0, pixel)
        if ctx.needs_input_grad[0]:
            grad_d = (grad_c * weight_d)[:, None] * normal  # d loss / d (pixel - nearest point)
            start = piece_start.index_select(0, piece)
            grad_vertices = grad_coverage.new_zeros(vertex_shape)
            # d distance / d a = -(1 - t) n, d distance / d b = -t n  (t: nearest-point parameter)
            grad_vertices.index_add_(0, torch.cat([start, start + 1]),
                                     torch.cat([-(1.0 - t)[:, None] * grad_d, -t[:, None] * grad_d]))
        if ctx.needs_input_grad[1]:
            grad_radius = grad_coverage.new_zeros(radius_shape)
            grad_radius.index_add_(0, piece, grad_c * weight_r)
        return grad_vertices, grad_radius, None, None, None, None, None, None, None, None, None


def _forward(vertices, piece_radius, piece_start, piece_frame, piece_stroke, piece_opacity,
             num_frames, num_strokes, size, edge, pair_budget):
    """Coverage ``(F, H, W)`` and the anti-aliasing band entries the backward needs."""
    device, dtype = vertices.device, vertices.dtype
    num_pixels = size * size
    clear_log = torch.zeros(num_frames * num_pixels, device=device, dtype=dtype)
    empty_band = _empty_band(device, dtype)
    start_xy = vertices.index_select(0, piece_start)
    end_xy = vertices.index_select(0, piece_start + 1)
    reach = piece_radius + 0.5 * edge

    # pixel box of every piece grown by its reach (pixel j has its centre at j + 0.5)
    lo = torch.minimum(start_xy, end_xy) - reach[:, None] - 0.5
    hi = torch.maximum(start_xy, end_xy) + reach[:, None] - 0.5
    visible = (hi >= 0).all(dim=1) & (lo <= size - 1).all(dim=1) & torch.isfinite(lo).all(dim=1) & torch.isfinite(hi).all(dim=1)
    kept = torch.nonzero(visible).squeeze(1)
    if kept.numel() == 0:
        return clear_log.view(num_frames, size, size), empty_band
    first = torch.ceil(lo.index_select(0, kept)).clamp(0, size - 1).long()  # (N, 2) box corner
    last = torch.floor(hi.index_select(0, kept)).clamp(0, size - 1).long()
    spans = _row_spans(start_xy.index_select(0, kept), end_xy.index_select(0, kept), reach.index_select(0, kept), first, last, size)
    frame_of = piece_frame.index_select(0, kept)
    row_begin = spans["row_begin"].tolist()  # first row of every kept piece (rows are piece-major), then the total
    group = frame_of * num_strokes + piece_stroke.index_select(0, kept)  # (frame, stroke)

    # every (frame, stroke) gets a dense buffer over the union of its pieces' boxes
    num_groups = num_frames * num_strokes
    box_lo = torch.full((num_groups, 2), size, dtype=torch.long, device=device)
    box_lo.scatter_reduce_(0, group[:, None].expand(-1, 2), first, reduce="amin")
    box_hi = torch.full((num_groups, 2), -1, dtype=torch.long, device=device)
    box_hi.scatter_reduce_(0, group[:, None].expand(-1, 2), last, reduce="amax")
    box_size = (box_hi - box_lo + 1).clamp_min(0)
    box_area = box_size[:, 0] * box_size[:, 1]

    # frame chunks bounded by pairs and buffer entries; pieces are sorted by frame
    frame_pieces = torch.bincount(frame_of, minlength=num_frames)
    piece_pairs = torch.zeros(kept.shape[0], dtype=torch.long, device=device).index_add_(0, spans["piece"], spans["count"])
    frame_pairs = torch.zeros(num_frames, dtype=torch.long, device=device).index_add_(0, frame_of, piece_pairs)
    frame_area = box_area.view(num_frames, num_strokes).sum(dim=1)
    chunks = _frame_chunks(frame_pieces.tolist(), frame_pairs.tolist(), frame_area.tolist(), pair_budget)

    bands = []
    for chunk_begin, chunk_end, frame_begin, frame_end in chunks:
        groups = slice(frame_begin * num_strokes, frame_end * num_strokes)
        rows = slice(row_begin[chunk_begin], row_begin[chunk_end])
        chunk_spans = {key: spans[key][rows] for key in ("count", "col", "y", "geometry")}
        chunk_spans["piece"] = spans["piece"][rows] - chunk_begin
        winner, pixel_x, pixel_y = _nearest_pieces(
            chunk_spans, group[chunk_begin:chunk_end] - frame_begin * num_strokes, box_lo[groups], box_size[groups],
        )
        piece = kept[chunk_begin:chunk_end].index_select(0, winner)
        clear, band_idx, band = _shade(vertices, piece_start, piece, pixel_x, pixel_y, piece_radius, piece_opacity, edge)
        pixel = piece_frame.index_select(0, piece) * num_pixels + pixel_y * size + pixel_x
        clear_log.index_add_(0, pixel, torch.log(clear))
        bands.append((pixel.index_select(0, band_idx), piece.index_select(0, band_idx), clear.index_select(0, band_idx), band))

    clear = torch.exp(clear_log)
    coverage = (1.0 - clear).view(num_frames, size, size)
    if not bands:
        return coverage, empty_band
    pixel = torch.cat([b[0] for b in bands])
    piece = torch.cat([b[1] for b in bands])
    own_clear = torch.cat([b[2] for b in bands])
    band = {key: torch.cat([b[3][key] for b in bands]) for key in bands[0][3]}
    # d ink / d coverage_k = opacity_k * prod_{j != k} (1 - a_j) = opacity_k * T / (1 - a_k); in
    # the band 1 - a_k > 0, and the clearance is computed without cancellation
    others = torch.where(own_clear > 0, clear.index_select(0, pixel) / own_clear.clamp_min(torch.finfo(dtype).tiny), torch.zeros_like(own_clear))
    scale = others * band["opacity"]
    return coverage, (pixel, piece, scale * band["dcdd"], scale * band["dcdr"], band["t"], torch.stack([band["normal_x"], band["normal_y"]], dim=1))


def _empty_band(device, dtype):
    long = torch.zeros(0, dtype=torch.long, device=device)
    flt = torch.zeros(0, dtype=dtype, device=device)
    return long, long, flt, flt, flt, torch.zeros(0, 2, dtype=dtype, device=device)


def _frame_chunks(frame_pieces: list[int], frame_pairs: list[int], frame_area: list[int], budget: int):
    """Runs of whole frames whose pairs and buffer entries stay under ``budget`` (at least one frame).

    Returns ``[(first piece, end piece, first frame, end frame), ...]`` over the frame-sorted pieces,
    skipping runs without pieces.
    """
    chunks = []
    piece_begin = piece_end = 0
    frame_begin = 0
    pairs = area = 0
    for frame_idx, (pieces, frame_pair, frame_box) in enumerate(zip(frame_pieces, frame_pairs, frame_area)):
        if frame_idx > frame_begin and (pairs + frame_pair > budget or area + frame_box > budget):
            if piece_end > piece_begin:
                chunks.append((piece_begin, piece_end, frame_begin, frame_idx))
            piece_begin, frame_begin, pairs, area = piece_end, frame_idx, 0, 0
        piece_end += pieces
        pairs += frame_pair
        area += frame_box
    if piece_end > piece_begin:
        chunks.append((piece_begin, piece_end, frame_begin, len(frame_pieces)))
    return chunks


def _row_spans(start_xy, end_xy, reach, first, last, size):
    """Per piece and pixel row, the columns whose centres lie within ``reach`` of the piece.

    ``start_xy, end_xy: (N, 2)`` output px; ``reach: (N,)`` px; ``first, last: (N, 2)`` long, the
    piece's pixel box (within the image). The ink region of a piece is a stadium (convex), so each
    row of it is one interval: the hull of the row's intervals in the two end discs and in the
    rectangle around the segment.

    The rows are ragged: one entry per pixel row of each piece's own box, piece-major (``R`` = the
    sum of the box heights), so a piece crossing the whole image (a stroke flung far outside the
    canvas) costs its own rows and not those rows again for every other piece. Returns ``(R,)``
    tensors ``piece`` (index into the N pieces), ``y`` (pixel row), ``count`` (0 for an empty row)
    and ``col`` (first column); ``geometry`` ``(R, 5)``: at the first pixel, the distance along the
    piece from its start and the signed distance from its line, then the piece's unit direction
    (x, y) and its length; and ``row_begin`` ``(N + 1,)`` long, the first row of every piece and ``R``.
    """
    dtype, device = start_xy.dtype, start_xy.device
    heights = (last[:, 1] - first[:, 1] + 1).clamp_min(0)
    row_begin = torch.zeros(heights.shape[0] + 1, dtype=torch.long, device=device)
    torch.cumsum(heights, 0, out=row_begin[1:])
    total_rows = int(row_begin[-1])
    piece = torch.repeat_interleave(torch.arange(heights.shape[0], device=device), heights, output_size=total_rows)
    row_y = first[:, 1].index_select(0, piece) + (torch.arange(total_rows, device=device) - row_begin[:-1].index_select(0, piece))
    ux, uy = end_xy[:, 0] - start_xy[:, 0], end_xy[:, 1] - start_xy[:, 1]
    length_of = torch.sqrt(ux * ux + uy * uy)
    degenerate_of = length_of < 1e-9
    inv_length_of = torch.where(degenerate_of, torch.zeros_like(length_of), 1.0 / length_of.clamp_min(1e-9))
    dir_x_of = torch.where(degenerate_of, torch.ones_like(length_of), ux * inv_length_of)
    dir_y_of = uy * inv_length_of

    def per_row(values):
        return values.index_select(0, piece)

    ax, ay, bx, by = per_row(start_xy[:, 0]), per_row(start_xy[:, 1]), per_row(end_xy[:, 0]), per_row(end_xy[:, 1])
    radius, length, dir_x, dir_y = per_row(reach), per_row(length_of), per_row(dir_x_of), per_row(dir_y_of)
    centre_y = row_y.to(dtype) + 0.5
    inf = torch.full_like(centre_y, float("inf"))

    def disc(cx, cy):
        half2 = radius * radius - (centre_y - cy) ** 2
        half = torch.sqrt(half2.clamp_min(0.0))
        inside = half2 > 0
        return torch.where(inside, cx - half, inf), torch.where(inside, cx + half, -inf)

    # rectangle: 0 <= (x - ax) dir_x + dy dir_y <= length and |(x - ax) dir_y - dy dir_x| < radius;
    # a zero coefficient is nudged to 1e-20 so that the bounds become +-inf-like, not NaN
    dy = centre_y - ay
    along0 = dy * dir_y
    across0 = dy * dir_x

    def slab(coef, low, high):
        inv = 1.0 / torch.where(coef.abs() < 1e-20, torch.full_like(coef, 1e-20), coef)
        t1, t2 = low * inv, high * inv
        return torch.minimum(t1, t2) + ax, torch.maximum(t1, t2) + ax

    lo1, hi1 = slab(dir_x, -along0, length - along0)
    lo2, hi2 = slab(dir_y, across0 - radius, across0 + radius)
    left_r, right_r = torch.maximum(lo1, lo2), torch.minimum(hi1, hi2)
    empty_r = left_r >= right_r
    left_a, right_a = disc(ax, ay)
    left_b, right_b = disc(bx, by)
    left = torch.minimum(torch.minimum(left_a, left_b), torch.where(empty_r, inf, left_r))
    right = torch.maximum(torch.maximum(right_a, right_b), torch.where(empty_r, -inf, right_r))
    col_first = torch.ceil((left - 0.5).clamp(-1.0, float(size))).long().clamp_min(0)
    col_last = torch.floor((right - 0.5).clamp(-1.0, float(size))).long().clamp_max(size - 1)
    count = (col_last - col_first + 1).clamp_min(0)
    offset_x = col_first.to(dtype) + 0.5 - ax
    geometry = torch.stack([offset_x * dir_x + along0, offset_x * dir_y - across0, dir_x, dir_y, length], dim=-1)
    return {"piece": piece, "y": row_y, "count": count, "col": col_first, "geometry": geometry, "row_begin": row_begin}


_LOW_32 = (1 << 32) - 1


def _nearest_pieces(spans, group, box_lo, box_size):
    """For every (group, pixel) with ink, the nearest piece of that group.

    ``spans``: :func:`_row_spans`' rows (``piece`` indexing ``N`` pieces, ``y``, ``count``, ``col``,
    ``geometry``); ``group: (N,)`` long (frame, stroke) id within the chunk; ``box_lo, box_size:
    (num_groups, 2)`` long, the pixel box of every group. Returns ``(winner, x, y)``, three ``(M,)``
    long tensors, one row per (group, pixel) within reach of the group's polyline: its nearest piece
    (index into the N pieces) and the pixel's column and row.
    """
    device = group.device
    count = spans["count"]
    num_rows = count.shape[0]
    total = int(count.sum())
    row_id = torch.repeat_interleave(torch.arange(num_rows, device=device), count, output_size=total)
    step = torch.arange(total, device=device) - (torch.cumsum(count, 0) - count).index_select(0, row_id)

    # buffer slot of a span's first pixel: the group buffers are concatenated, row-major
    box_area = box_size[:, 0] * box_size[:, 1]
    box_base = torch.cumsum(box_area, 0) - box_area
    row_group = group.index_select(0, spans["piece"])
    piece_lo = box_lo.index_select(0, row_group)
    width = box_size.index_select(0, row_group)[:, 0]
    slot0 = (box_base.index_select(0, row_group) - piece_lo[:, 0]) + (spans["y"] - piece_lo[:, 1]) * width + spans["col"]
    slot = slot0.index_select(0, row_id).add_(step)

    # distance^2 to the piece for every pair: along/across move by dir_x/dir_y per column
    geometry = spans["geometry"].index_select(0, row_id)
    step_f = step.to(geometry.dtype)
    along = geometry[:, 0].addcmul(step_f, geometry[:, 2])
    across = geometry[:, 1].addcmul(step_f, geometry[:, 3])
    beyond = along - along.clamp_min(0.0).minimum(geometry[:, 4])
    dist2 = across.mul_(across).addcmul_(beyond, beyond)
    del geometry, along, beyond, step_f

    # key = (float32 bits of distance^2, pair index): non-negative floats order like their bit
    # patterns, so the smallest key per slot names the nearest piece (ties broken by index)
    key = dist2.float().view(torch.int32).long().bitwise_left_shift_(32)
    key.bitwise_or_(torch.arange(total, device=device))
    del dist2
    best = torch.full((int(box_area.sum()),), _NO_PIECE, dtype=torch.long, device=device)
    best.scatter_reduce_(0, slot, key, reduce="amin")
    won = torch.nonzero(best.index_select(0, slot) == key).squeeze(1)
    won_row = row_id.index_select(0, won)
    winner = spans["piece"].index_select(0, won_row)
    x = spans["col"].index_select(0, won_row) + step.index_select(0, won)
    y = spans["y"].index_select(0, won_row)
    return winner, x, y


def _shade(vertices, piece_start, piece, pixel_x, pixel_y, piece_radius, piece_opacity, edge):
    """Clearance ``1 - a_k`` of the chosen (pixel, piece) pairs, and what the backward needs for
    those in the anti-aliasing band: ``(clear (M,), band (B,) long index into the M pairs, dict of
    (B,) tensors opacity, dcdd, dcdr, t, normal_x, normal_y)``."""
    dtype = vertices.dtype
    first_vertex = piece_start.index_select(0, piece)
    a = vertices.index_select(0, first_vertex)
    b = vertices.index_select(0, first_vertex + 1)
    ux, uy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    wx = pixel_x.to(dtype) + (0.5 - a[:, 0])
    wy = pixel_y.to(dtype) + (0.5 - a[:, 1])
    t = ((wx * ux + wy * uy) / (ux * ux + uy * uy).clamp_min(1e-12)).clamp_(0.0, 1.0)
    ex = wx.sub_(t * ux)
    ey = wy.sub_(t * uy)
    dist = torch.sqrt(ex * ex + ey * ey)
    radius = piece_radius.index_select(0, piece)
    opacity = piece_opacity.index_select(0, piece)
    _, clearance, dcdd, dcdr = profile_with_derivatives(dist, radius, edge)
    clear = (1.0 - opacity) + opacity * clearance
    band = torch.nonzero((dcdd != 0) | (dcdr != 0)).squeeze(1)
    inv = 1.0 / dist.index_select(0, band).clamp_min(1e-12)
    return clear, band, {
        "opacity": opacity.index_select(0, band),
        "dcdd": dcdd.index_select(0, band),
        "dcdr": dcdr.index_select(0, band),
        "t": t.index_select(0, band),
        "normal_x": ex.index_select(0, band) * inv,
        "normal_y": ey.index_select(0, band) * inv,
    }
