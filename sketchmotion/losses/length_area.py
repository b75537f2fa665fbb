"""The paper's Length-Area regulariser ``L_LA = Σ_i (λ_len |L_{i+1} − L_i| + λ_area A_i)``.

Pure functions on batched tensors (:func:`stroke_lengths`, :func:`swept_area`) and a thin module
(:class:`LengthAreaLoss`). Points are ``(F, P, 2)`` canvas px (see :mod:`sketchmotion.conventions`);
the geometry itself lives in :mod:`sketchmotion.geometry.arclength` and :mod:`sketchmotion.geometry.swept`.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import InputError
from ..geometry.arclength import cubic_arc_length
from ..geometry.quadrature import composite_gauss_legendre
from ..geometry.bezier import segment_control_points
from ..geometry.swept import affine_interpolated_controls, cubic_surface_area, cubic_swept_area_linear
from ..svg.sketch import Sketch
from .config import LossConfig


def _check_points(points: torch.Tensor, sketch: Sketch) -> None:
    if points.ndim < 2 or points.shape[-2:] != (sketch.num_points, 2):
        raise InputError(f"points must be (..., {sketch.num_points}, 2) for this sketch, got {tuple(points.shape)}")


def sum_per_stroke(per_segment: torch.Tensor, segment_stroke: torch.Tensor, num_strokes: int) -> torch.Tensor:
    """Sum a per-segment quantity per stroke. ``per_segment: (..., S)`` -> ``(..., K)``."""
    out = per_segment.new_zeros(per_segment.shape[:-1] + (num_strokes,))
    return out.index_add(-1, segment_stroke.to(per_segment.device), per_segment)


def segment_lengths(points: torch.Tensor, segments: torch.Tensor, order: int = 20, pieces: int = 1) -> torch.Tensor:
    """Arc length of every segment. ``points: (..., P, 2)`` px, ``segments: (S, 4)`` -> ``(..., S)`` px."""
    return cubic_arc_length(segment_control_points(points, segments.to(points.device)), order, pieces)


def stroke_lengths(points: torch.Tensor, sketch: Sketch, order: int = 20, pieces: int = 1) -> torch.Tensor:
    """Length of every stroke (sum of its segments' arc lengths).

    Args:
        points: ``(F, P, 2)`` canvas px (any leading axes, or ``(P, 2)``).
        sketch: gives the topology (segments, strokes).
        order, pieces: Gauss–Legendre rule on each piece between speed minima (defaults: 3 × 20
            nodes per segment, ≤ 4e-6 relative error).

    Returns:
        ``(F, K)`` canvas px (leading axes as ``points``). Differentiable w.r.t. ``points``.
    """
    _check_points(points, sketch)
    per_segment = segment_lengths(points, sketch.segments, order, pieces)
    return sum_per_stroke(per_segment, sketch.segment_stroke, sketch.num_strokes)


def swept_area(
    points: torch.Tensor,
    sketch: Sketch,
    affine: torch.Tensor | None = None,
    interpolation: str = "linear",
    order: int = 16,
    pieces: int = 2,
    time_order: int = 8,
    split: bool = False,
    periodic: bool = False,
) -> torch.Tensor:
    """Area swept by every stroke between consecutive frames, ``A_i = ∫∫ |∂f/∂u × ∂f/∂t| du dt``.

    Args:
        points: ``(F, P, 2)`` canvas px (any leading axes before ``F``), ``F >= 1``.
        sketch: topology; with ``interpolation="affine"`` also the rest pose ``sketch.points`` and
            the centre the affines act about (``sketch.points.mean(0)``).
        affine: ``(F, 2, 3)`` per-frame ``[M | t]`` about the centre (``MotionOutput.affine``);
            only used by ``interpolation="affine"``, which falls back to ``linear`` when it is None.
        interpolation: ``"linear"`` (control points move on straight lines; exact in time) or
            ``"affine"`` (through the interpolated affine plus linear local offsets).
        order, pieces: composite Gauss–Legendre rule along each segment.
        time_order: Gauss–Legendre points in time (``affine`` only).
        split: (``linear`` only) break the rule where a curve point stands still, making rotations
            about any point of a segment exact (~3× the cost); see ``LossConfig.area_split``.
        periodic: a looping motion: the closing step from frame ``F − 1`` back to frame 0 is swept too.

    Returns:
        ``(F − 1, K)`` px² (``(F, K)`` when periodic, the closing step last; a surface area:
        regions crossed twice count twice). Differentiable w.r.t. ``points`` (and ``affine``).
    """
    _check_points(points, sketch)
    if points.ndim < 3:
        raise InputError(f"swept_area needs a frames axis: points (F, P, 2), got {tuple(points.shape)}")
    if interpolation not in ("linear", "affine"):
        raise InputError(f"interpolation must be 'linear' or 'affine', got {interpolation!r}")
    if periodic:
        points, affine = close_loop(points), close_loop(affine) if affine is not None else None
    return _swept_area(
        points, sketch.segments, sketch.segment_stroke, sketch.num_strokes, sketch.points,
        affine if interpolation == "affine" else None, order, pieces, time_order, split,
    )


def close_loop(frames: torch.Tensor) -> torch.Tensor:
    """``(..., F, P, 2)`` (or affines ``(..., F, 2, 3)``) with frame 0 appended after frame ``F − 1``:
    ``(..., F + 1, ...)``, so that consecutive pairs include a loop's closing step."""
    return torch.cat([frames, frames[..., :1, :, :]], dim=-3)


def _swept_area(points, segments, segment_stroke, num_strokes, rest, affine, order, pieces, time_order, split=False):
    segments = segments.to(points.device)
    if points.shape[-3] < 2:
        return points.new_zeros(points.shape[:-3] + (0, num_strokes))
    if affine is not None:
        rest = rest.to(points)
        nodes, weights = composite_gauss_legendre(time_order, 1, device=points.device, dtype=points.dtype)
        positions, velocities = affine_interpolated_controls(rest, rest.mean(0), affine.to(points), points, nodes)
        # (..., F-1, N_t, S, 4, 2) -> (..., F-1, S, N_t, 4, 2): time nodes next to the control points
        ctrl = segment_control_points(positions, segments).movedim(-4, -3)
        ctrl_velocity = segment_control_points(velocities, segments).movedim(-4, -3)
        per_segment = cubic_surface_area(ctrl, ctrl_velocity, weights, order, pieces)
    else:
        ctrl = segment_control_points(points, segments)  # (..., F, S, 4, 2)
        per_segment = cubic_swept_area_linear(ctrl[..., :-1, :, :, :], ctrl[..., 1:, :, :, :], order, pieces, split)
    return sum_per_stroke(per_segment, segment_stroke, num_strokes)


class LengthAreaLoss(nn.Module):
    """``L_LA`` of one sketch as a module: ``loss(points (F, P, 2), affine=None) -> {"length", "area"}``.

    * ``"length"`` = λ_len · Σ_f Σ_k |L_{f+1,k} − L_{f,k}| (``length_mode="consecutive"``, the paper's
      equation), or Σ_f Σ_k |L_{f,k} − L⁰_k| against the input (``"initial"``), or both summed.
    * ``"area"`` = λ_area · Σ_i Σ_k A_{i,k}.

    ``periodic`` (a looping motion, ``--loop``): the consecutive sums run over the closing step
    from frame ``F − 1`` back to frame 0 as well (``|L_0 − L_{F−1}|``, its swept area).

    Lengths are rescaled to px of a ``config.reference_canvas`` (256) canvas — × 256 / canvas_size —
    and areas to px² of it — × (256 / canvas_size)² — so the paper's weights (0.1, 1e-5) mean the
    same at any canvas size. Terms are scalars already multiplied by their λ (a term whose λ is 0
    is not computed and returned as 0); both are
    differentiable w.r.t. ``points`` (and ``affine`` with ``area_interpolation="affine"``). Move it
    with ``.to(device, dtype)`` beside the model.
    """

    def __init__(self, sketch: Sketch, config: LossConfig | None = None, *, periodic: bool = False) -> None:
        super().__init__()
        self.sketch = sketch
        self.config = config or LossConfig()
        self.periodic = bool(periodic)
        self.unit = self.config.reference_canvas / sketch.canvas_size
        self.register_buffer("segments", sketch.segments.clone(), persistent=False)
        self.register_buffer("segment_stroke", sketch.segment_stroke.clone(), persistent=False)
        self.register_buffer("rest", sketch.points.clone(), persistent=False)
        with torch.no_grad():
            rest_lengths = self._lengths(sketch.points.double()).float()
        self.register_buffer("rest_lengths", rest_lengths, persistent=False)

    def _lengths(self, points: torch.Tensor) -> torch.Tensor:
        per_segment = segment_lengths(points, self.segments, self.config.length_order, self.config.length_pieces)
        return sum_per_stroke(per_segment, self.segment_stroke, self.sketch.num_strokes)

    def forward(self, points: torch.Tensor, affine: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """``points: (F, P, 2)`` canvas px, ``affine: (F, 2, 3) | None`` -> ``{"length": (), "area": ()}``."""
        _check_points(points, self.sketch)
        if points.ndim != 3:
            raise InputError(f"points must be (F, P, 2), got {tuple(points.shape)}")
        cfg = self.config
        length_term = area = points.new_zeros(())
        if cfg.lambda_length > 0:  # a zero weight costs nothing (ablation presets)
            lengths = self._lengths(points)  # (F, K)
            if cfg.length_mode in ("consecutive", "both"):
                steps = torch.cat([lengths, lengths[:1]]) if self.periodic else lengths  # the closing step too
                length_term = length_term + (steps[1:] - steps[:-1]).abs().sum()
            if cfg.length_mode in ("initial", "both"):
                length_term = length_term + (lengths - self.rest_lengths.to(lengths)).abs().sum()
        if cfg.lambda_area > 0:
            affine = affine if cfg.area_interpolation == "affine" else None
            if self.periodic:
                points, affine = close_loop(points), close_loop(affine) if affine is not None else None
            area = _swept_area(
                points, self.segments, self.segment_stroke, self.sketch.num_strokes, self.rest,
                affine,
                cfg.area_order, cfg.area_pieces, cfg.area_time_order, cfg.area_split,
            ).sum()
        return {
            "length": cfg.lambda_length * self.unit * length_term,
            "area": cfg.lambda_area * self.unit**2 * area,
        }
