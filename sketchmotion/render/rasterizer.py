"""Differentiable, tile-culled stroke rasterizer in pure PyTorch (CPU, CUDA and MPS alike).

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

* each piece is tested only against the pixels of its own box grown by the ink reach
  ``r + edge / 2`` (a ``G x G`` window, ``G`` = largest box side in px); outside that box a pixel
  is farther than the reach, so culling is exact, not approximate;
* pairs (pixel, piece) that carry ink are binned by (frame, stroke, 16-px tile) into a compact
  buffer where a scatter-min keeps the nearest piece per (frame, stroke, pixel);
* the forward runs without autograd; only pixels in the anti-aliasing band have a non-zero
  derivative, so the hand-written backward is a gather of the image gradient at those entries and
  a scatter-add onto the polyline vertices (and radii). Autograd carries it on from the vertices
  to the control points (a fixed Bernstein combination);
* work is chunked over frames so the per-chunk window cells stay under ``cell_budget``.

The cull set is recomputed from the current points on every call, without gradient.
"""

from __future__ import annotations

import torch

from .polyline import DEFAULT_TOLERANCE, Polyline, sample_polyline
from .profile import profile_with_derivatives

TILE = 16
"""Side in px of the tiles (frame, stroke, tile) that the nearest-piece buffer is organised by."""

DEFAULT_CELL_BUDGET = 1 << 22
"""Most (piece, window pixel) pairs evaluated at once (about 16 MB per float32 temporary)."""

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
    cell_budget: int = DEFAULT_CELL_BUDGET,
) -> torch.Tensor:
    """Render strokes to anti-aliased ink coverage, differentiably.

    Args:
        points: ``(F, P, 2)`` float, canvas px (x before y, y down; see conventions). Its dtype
            and device are used throughout.
        segments: ``(S, 4)`` long, control-point indices of every cubic segment.
        widths: ``(S,)`` tensor or a number, full stroke width in canvas px.
        size: output side ``H = W`` in px; points and widths are scaled by ``size / canvas_size``.
        canvas_size: side of the canvas the points are given in, px.
        edge: width of the smooth anti-aliasing band in **output** px. Gradients reach only
            ``edge / 2`` beyond a stroke's border, so a larger edge (e.g. 2-4 px early in an
            optimisation, then 1) lets strokes feel image gradients from farther away.
        opacity: ``(S,)`` in [0, 1], or ``None`` for opaque strokes; not differentiable.
        segment_stroke: ``(S,)`` long stroke of every segment; ``None`` infers strokes from shared
            joints (a segment starting on the previous segment's end point continues its stroke).
        tolerance: largest polyline-to-curve distance in output px.
        cell_budget: most window cells evaluated at once (bounds memory; frames are chunked).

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
    return rasterize_polyline(poly, edge=edge, cell_budget=cell_budget)


def rasterize_polyline(poly: Polyline, *, edge: float = 1.0, cell_budget: int = DEFAULT_CELL_BUDGET) -> torch.Tensor:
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
        int(cell_budget),
    )


class _PolylineCoverage(torch.autograd.Function):
    """Coverage of polylines with a hand-written backward (a gather/scatter over the AA band)."""

    @staticmethod
    def forward(ctx, vertices, piece_radius, piece_start, piece_frame, piece_stroke, piece_opacity,
                num_frames, num_strokes, size, edge, cell_budget):
        coverage, band = _forward(
            vertices.detach(), piece_radius.detach(), piece_start, piece_frame, piece_stroke,
            piece_opacity, num_frames, num_strokes, size, edge, cell_budget,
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
        grad_c = grad_coverage.reshape(-1)[pixel]
        if ctx.needs_input_grad[0]:
            grad_d = (grad_c * weight_d)[:, None] * normal  # d loss / d (pixel - nearest point)
            start = piece_start[piece]
            grad_vertices = grad_coverage.new_zeros(vertex_shape)
            # d distance / d a = -(1 - t) n, d distance / d b = -t n  (t: nearest-point parameter)
            grad_vertices.index_add_(0, torch.cat([start, start + 1]),
                                     torch.cat([-(1.0 - t)[:, None] * grad_d, -t[:, None] * grad_d]))
        if ctx.needs_input_grad[1]:
            grad_radius = grad_coverage.new_zeros(radius_shape)
            grad_radius.index_add_(0, piece, grad_c * weight_r)
        return grad_vertices, grad_radius, None, None, None, None, None, None, None, None, None


def _forward(vertices, piece_radius, piece_start, piece_frame, piece_stroke, piece_opacity,
             num_frames, num_strokes, size, edge, cell_budget):
    """Coverage ``(F, H, W)`` and the anti-aliasing band entries the backward needs."""
    device, dtype = vertices.device, vertices.dtype
    num_pixels = size * size
    start_xy = vertices[piece_start]
    end_xy = vertices[piece_start + 1]
    reach = piece_radius + 0.5 * edge

    # pixel box of every piece grown by its reach: pixel j has its centre at j + 0.5
    lo = torch.minimum(start_xy, end_xy) - reach[:, None] - 0.5
    hi = torch.maximum(start_xy, end_xy) + reach[:, None] - 0.5
    visible = (hi >= 0).all(dim=1) & (lo <= size - 1).all(dim=1) & torch.isfinite(lo).all(dim=1) & torch.isfinite(hi).all(dim=1)
    kept = torch.nonzero(visible).squeeze(1)
    clear_log = torch.zeros(num_frames * num_pixels, device=device, dtype=dtype)
    empty_band = _empty_band(device, dtype)
    if kept.numel() == 0:
        return clear_log.view(num_frames, size, size), empty_band
    first = torch.ceil(lo[kept]).clamp(0, size - 1)
    last = torch.floor(hi[kept]).clamp(0, size - 1)
    window = int((last - first).max()) + 1  # G: every kept piece's box fits a G x G window
    origin = first.clamp(max=size - window).long()  # (NK, 2): the window stays inside the image

    # frame chunks: pieces are sorted by frame, so a chunk is a contiguous run of kept pieces
    frame_of = piece_frame[kept]
    per_frame = torch.bincount(frame_of, minlength=num_frames).tolist()
    pieces_per_chunk = max(1, cell_budget // (window * window))
    chunks: list[tuple[int, int, int]] = []  # (first kept piece, end, first frame)
    begin, count, frame0 = 0, 0, 0
    for frame_idx, n in enumerate(per_frame):
        if count and count + n > pieces_per_chunk:
            chunks.append((begin, begin + count, frame0))
            begin, count, frame0 = begin + count, 0, frame_idx
        count += n
    chunks.append((begin, begin + count, frame0))

    bands = []
    for chunk_begin, chunk_end, chunk_frame in chunks:
        if chunk_end == chunk_begin:
            continue
        sel = kept[chunk_begin:chunk_end]
        winner_piece, winner_xy = _nearest_pieces(
            start_xy[sel], end_xy[sel], reach[sel], origin[chunk_begin:chunk_end],
            (frame_of[chunk_begin:chunk_end] - chunk_frame) * num_strokes + piece_stroke[sel],
            window, size,
        )
        piece = sel[winner_piece]
        band = _shade(vertices, piece_start, piece, winner_xy, piece_radius, piece_opacity, edge)
        pixel = piece_frame[piece] * num_pixels + winner_xy[:, 1] * size + winner_xy[:, 0]
        clear_log.index_add_(0, pixel, torch.log(band["clear"]))
        bands.append((pixel, piece, band))

    clear = torch.exp(clear_log)
    coverage = (1.0 - clear).view(num_frames, size, size)
    if not bands:
        return coverage, empty_band
    pixel = torch.cat([b[0] for b in bands])
    piece = torch.cat([b[1] for b in bands])
    band = {key: torch.cat([b[2][key] for b in bands]) for key in ("clear", "alpha_scale", "dcdd", "dcdr", "t", "normal")}
    in_band = (band["dcdd"] != 0) | (band["dcdr"] != 0)
    idx = torch.nonzero(in_band).squeeze(1)
    pixel, piece = pixel[idx], piece[idx]
    # d ink / d coverage_k = opacity_k * prod_{j != k} (1 - a_j) = opacity_k * T / (1 - a_k);
    # in the band 1 - a_k > 0, and clearance is computed without cancellation
    own_clear = band["clear"][idx]
    others = torch.where(own_clear > 0, clear[pixel] / own_clear.clamp_min(torch.finfo(dtype).tiny), torch.zeros_like(own_clear))
    scale = others * band["alpha_scale"][idx]
    return coverage, (pixel, piece, scale * band["dcdd"][idx], scale * band["dcdr"][idx], band["t"][idx], band["normal"][idx])


def _empty_band(device, dtype):
    long = torch.zeros(0, dtype=torch.long, device=device)
    flt = torch.zeros(0, dtype=dtype, device=device)
    return long, long, flt, flt, flt, torch.zeros(0, 2, dtype=dtype, device=device)


def _nearest_pieces(start_xy, end_xy, reach, origin, group, window, size):
    """For every (group, pixel) with ink, the nearest piece of that group.

    ``start_xy, end_xy: (N, 2)`` piece end points, output px; ``reach: (N,)`` px; ``origin: (N, 2)``
    long top-left pixel of each piece's window; ``group: (N,)`` long, (frame, stroke) id in the
    chunk. Returns ``(winner (M,) long index into the N pieces, pixel (M, 2) long column, row)``,
    one row per (group, pixel) within reach of the group's polyline.
    """
    device, dtype = start_xy.device, start_xy.dtype
    num = start_xy.shape[0]
    offsets = torch.arange(window, device=device, dtype=dtype) + 0.5
    # pixel centre minus piece start, per window column (x) and row (y): (N, G) each
    wx = (origin[:, 0].to(dtype) - start_xy[:, 0])[:, None] + offsets
    wy = (origin[:, 1].to(dtype) - start_xy[:, 1])[:, None] + offsets
    ux = end_xy[:, 0] - start_xy[:, 0]
    uy = end_xy[:, 1] - start_xy[:, 1]
    inv_len2 = 1.0 / (ux * ux + uy * uy).clamp_min(1e-12)
    # nearest-point parameter t in [0, 1] over the window (N, G rows, G columns)
    t = ((wx * (ux * inv_len2)[:, None])[:, None, :] + (wy * (uy * inv_len2)[:, None])[:, :, None]).clamp_(0.0, 1.0)
    ex = wx[:, None, :] - t * ux[:, None, None]
    ey = wy[:, :, None] - t * uy[:, None, None]
    del t
    dist2 = ex.mul_(ex).add_(ey.mul_(ey))
    del ey
    hit = torch.nonzero((dist2 < (reach * reach)[:, None, None]).view(-1)).squeeze(1)
    dist2 = dist2.view(-1)[hit]
    cells = window * window
    piece = torch.div(hit, cells, rounding_mode="floor")
    cell = hit - piece * cells
    row = torch.div(cell, window, rounding_mode="floor")
    col = cell - row * window
    x = origin[piece, 0] + col
    y = origin[piece, 1] + row
    # compact (group, tile) slots, then a scatter-min of the distance per (group, pixel)
    tiles_x = (size + TILE - 1) // TILE
    num_tiles = tiles_x * tiles_x
    tile_key = group[piece] * num_tiles + torch.div(y, TILE, rounding_mode="floor") * tiles_x + torch.div(x, TILE, rounding_mode="floor")
    num_groups = int(group.max()) + 1
    used = torch.zeros(num_groups * num_tiles, dtype=torch.bool, device=device)
    used[tile_key] = True
    slot_of_tile = torch.cumsum(used, 0) - 1
    slot = slot_of_tile[tile_key] * (TILE * TILE) + torch.remainder(y, TILE) * TILE + torch.remainder(x, TILE)
    num_slots = int(slot_of_tile[-1]) + 1
    # key = (float32 bits of distance^2, hit index): its minimum names the nearest piece, ties
    # broken by index; non-negative floats order like their bit patterns
    bits = dist2.float().view(torch.int32).long()
    key = (bits << 32) | torch.arange(hit.shape[0], device=device)
    best = torch.full((num_slots * TILE * TILE,), _NO_PIECE, dtype=torch.long, device=device)
    best.scatter_reduce_(0, slot, key, reduce="amin")
    win = torch.nonzero(best[slot] == key).squeeze(1)
    return piece[win], torch.stack([x[win], y[win]], dim=1)


def _shade(vertices, piece_start, piece, pixel_xy, piece_radius, piece_opacity, edge):
    """Exact distance, coverage and derivatives for the chosen (pixel, piece) pairs."""
    dtype = vertices.dtype
    a = vertices[piece_start[piece]]
    b = vertices[piece_start[piece] + 1]
    p = pixel_xy.to(dtype) + 0.5
    u = b - a
    w = p - a
    t = ((w * u).sum(dim=1) / (u * u).sum(dim=1).clamp_min(1e-12)).clamp(0.0, 1.0)
    e = w - t[:, None] * u
    dist = e.norm(dim=1)
    normal = e / dist.clamp_min(1e-12)[:, None]
    opacity = piece_opacity[piece]
    coverage, clearance, dcdd, dcdr = profile_with_derivatives(dist, piece_radius[piece], edge)
    clear = (1.0 - opacity) + opacity * clearance  # 1 - a_k
    return {"clear": clear, "alpha_scale": opacity, "dcdd": dcdd, "dcdr": dcdr, "t": t, "normal": normal}
