"""Area swept by cubic Bézier segments moving between two frames (the paper's space-time surface).

For one segment with control points ``p_j(s)``, ``s ∈ [0, 1]`` from frame ``i`` to frame ``i + 1``,
the space-time surface is ``f(u, s) = Σ_j B_j(u) p_j(s)`` and the swept area is

    A = ∫₀¹ ∫₀¹ | ∂f/∂u × ∂f/∂s | du ds          (2-D cross product, px²)

i.e. the area of the surface counted with multiplicity (a region crossed twice counts twice).

Two time interpolations:

* **linear** (:func:`cubic_swept_area_linear`): ``p_j(s) = (1 − s) a_j + s b_j``. Then the cross
  product is linear in ``s`` and its absolute value is integrated over ``s`` exactly, in closed
  form; ``u`` uses composite Gauss–Legendre (optionally broken where the curve point stands still).
* **affine** (:func:`affine_interpolated_controls` + :func:`cubic_surface_area`): control points
  move through the interpolated global affine (rotation angle and symmetric stretch of the polar
  decomposition, and the translation, interpolated linearly) plus linearly interpolated local
  offsets — the paper's ``p_j(t) = M(t) p_{i,j} + Δp_{i,j} (t − t_i)/(t_{i+1} − t_i)``; tensor-product
  Gauss–Legendre in ``(u, s)``.

All functions are pure, batched over leading axes and differentiable w.r.t. their inputs.
"""

from __future__ import annotations

import torch

from .affine import polar_decompose, rotation_matrices, wrap_angle
from .polynomial import bezier_to_power, norm_minima, polyval
from .quadrature import broken_rule, composite_gauss_legendre


def cross2d(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """z-component of the cross product. ``a, b: (..., 2)`` -> ``(...)``."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def abs_linear_integral(start: torch.Tensor, end: torch.Tensor, eps: float = 1e-30) -> torch.Tensor:
    """Exact ``∫₀¹ |(1 − s)·start + s·end| ds`` elementwise. ``start, end: (...)`` -> ``(...)``.

    Same signs: ``(|a| + |b|) / 2``; opposite signs (a root inside): ``(a² + b²) / (2 (|a| + |b|))``.
    Differentiable everywhere except at ``a = b = 0`` where the gradient is taken as 0.
    """
    abs_a, abs_b = start.abs(), end.abs()
    total = abs_a + abs_b
    crossing = (start * end) < 0
    safe_total = torch.where(crossing, total, torch.ones_like(total)).clamp_min(eps)
    return torch.where(crossing, (start * start + end * end) / (2 * safe_total), total / 2)


def cubic_swept_area_linear(
    ctrl0: torch.Tensor, ctrl1: torch.Tensor, order: int = 16, pieces: int = 2, split_at_still_points: bool = False
) -> torch.Tensor:
    """Area swept by cubic segments whose control points move linearly from ``ctrl0`` to ``ctrl1``.

    With ``f(u, s) = (1 − s) f₀(u) + s f₁(u)``: ``∂f/∂s = f₁(u) − f₀(u)`` is constant in ``s`` and the
    cross product linear in ``s``, so the time integral is exact (:func:`abs_linear_integral`). The
    ``u`` integrand is C¹ except where the curve point does not move (``f₁ − f₀ = 0``, e.g. the pivot
    of a rotation), and sharply curved where the moving curve is nearly tangent to its own motion
    (fold lines of the sweep): the default 2 × 16 nodes are within ~1e-3 per segment (exact for
    translations and for rotations about a segment's midpoint). With ``split_at_still_points`` the
    rule is broken at the minima of ``|f₁(u) − f₀(u)|``, so rotation pivots sit on piece ends.

    Args:
        ctrl0: ``(..., 4, 2)`` control points at the start (canvas px).
        ctrl1: ``(..., 4, 2)`` control points at the end (same shape).
        order, pieces: composite Gauss–Legendre rule along ``u`` (per piece between break points).
        split_at_still_points: break the rule at the (at most two first) minima of the displacement.

    Returns:
        ``(...)`` swept area in px². Differentiable w.r.t. both (break points carry no gradient).
    """
    nodes, weights = composite_gauss_legendre(order, pieces, device=ctrl0.device, dtype=ctrl0.dtype)
    displacement = ctrl1 - ctrl0
    if split_at_still_points:
        nodes, weights = broken_rule(norm_minima(displacement, count=2), nodes, weights)  # (..., 3N)
    t0 = bezier_to_power(3.0 * (ctrl0[..., 1:, :] - ctrl0[..., :-1, :]))  # (..., 3, 2)
    t1 = bezier_to_power(3.0 * (ctrl1[..., 1:, :] - ctrl1[..., :-1, :]))
    dv = bezier_to_power(displacement)  # (..., 4, 2): ∂f/∂s, constant in s
    vx, vy = polyval(dv[..., 0], nodes), polyval(dv[..., 1], nodes)  # (..., N)
    cross0 = polyval(t0[..., 0], nodes) * vy - polyval(t0[..., 1], nodes) * vx
    cross1 = polyval(t1[..., 0], nodes) * vy - polyval(t1[..., 1], nodes) * vx
    integrand = abs_linear_integral(cross0, cross1)
    return (integrand * weights).sum(dim=-1)


def cubic_surface_area(ctrl: torch.Tensor, ctrl_velocity: torch.Tensor, time_weights: torch.Tensor, order: int = 16, pieces: int = 2) -> torch.Tensor:
    """``∫∫ |∂f/∂u × ∂f/∂s| du ds`` from control points sampled at time nodes.

    Args:
        ctrl: ``(..., N_t, 4, 2)`` control points at the time nodes (canvas px).
        ctrl_velocity: ``(..., N_t, 4, 2)`` their derivative w.r.t. ``s`` (px per unit ``s``).
        time_weights: ``(N_t,)`` quadrature weights of the time nodes (summing to the interval length).
        order, pieces: composite Gauss–Legendre rule along ``u``.

    Returns:
        ``(...)`` area in px².
    """
    nodes, weights = composite_gauss_legendre(order, pieces, device=ctrl.device, dtype=ctrl.dtype)
    tangent = bezier_to_power(3.0 * (ctrl[..., 1:, :] - ctrl[..., :-1, :]))  # (..., N_t, 3, 2)
    velocity = bezier_to_power(ctrl_velocity)  # (..., N_t, 4, 2)
    cross = polyval(tangent[..., 0], nodes) * polyval(velocity[..., 1], nodes) - polyval(tangent[..., 1], nodes) * polyval(
        velocity[..., 0], nodes
    )  # (..., N_t, N_u)
    return ((cross.abs() * weights).sum(-1) * time_weights.to(cross)).sum(-1)


def affine_interpolated_controls(
    rest: torch.Tensor,
    centre: torch.Tensor,
    affine: torch.Tensor,
    points: torch.Tensor,
    time_nodes: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Control points between consecutive frames, moving through the interpolated global affine.

    Frame ``f`` is ``p_f = G_f(rest) + δ_f`` with ``G_f(x) = c + M_f (x − c) + t_f``. Between frames
    ``i`` and ``i + 1``: ``M(s) = R(θ_i + s Δθ) ((1 − s) S_i + s S_{i+1})`` (polar decomposition,
    ``Δθ`` wrapped to (−π, π]), ``t(s)`` and ``δ(s)`` linear.

    Args:
        rest: ``(P, 2)`` rest control points (canvas px).
        centre: ``(2,)`` the centre the affines act about (canvas px).
        affine: ``(..., F, 2, 3)`` per-frame ``[M | t]``.
        points: ``(..., F, P, 2)`` the frames' control points (global + local).
        time_nodes: ``(N_t,)`` values of ``s`` in [0, 1].

    Returns:
        ``(positions, velocities)``, both ``(..., F − 1, N_t, P, 2)``: control points at the time
        nodes and their derivative w.r.t. ``s``.
    """
    linear, translation = affine[..., :2], affine[..., 2]
    rel = rest - centre  # (P, 2)
    global_points = centre + rel @ linear.transpose(-1, -2) + translation[..., None, :]
    local = points - global_points  # (..., F, P, 2)

    theta, stretch = polar_decompose(linear)  # (..., F), (..., F, 2, 2)
    d_theta = wrap_angle(theta[..., 1:] - theta[..., :-1])  # (..., F-1)
    d_stretch = stretch[..., 1:, :, :] - stretch[..., :-1, :, :]
    s = time_nodes.to(points)[:, None, None]  # (N_t, 1, 1)

    theta_s = theta[..., :-1, None] + time_nodes.to(points) * d_theta[..., None]  # (..., F-1, N_t)
    rot_s = rotation_matrices(theta_s)  # (..., F-1, N_t, 2, 2)
    stretch_s = stretch[..., :-1, None, :, :] + s * d_stretch[..., None, :, :]  # (..., F-1, N_t, 2, 2)
    quarter_turn = points.new_tensor([[0.0, -1.0], [1.0, 0.0]])  # dR/dθ = R J
    linear_s = rot_s @ stretch_s
    d_linear_s = rot_s @ (quarter_turn * d_theta[..., None, None, None]) @ stretch_s + rot_s @ d_stretch[..., None, :, :]

    d_translation = translation[..., 1:, :] - translation[..., :-1, :]  # (..., F-1, 2)
    translation_s = translation[..., :-1, None, :] + s[..., 0] * d_translation[..., None, :]  # (..., F-1, N_t, 2)
    d_local = local[..., 1:, :, :] - local[..., :-1, :, :]  # (..., F-1, P, 2)
    local_s = local[..., :-1, None, :, :] + s * d_local[..., None, :, :]  # (..., F-1, N_t, P, 2)

    positions = centre + rel @ linear_s.transpose(-1, -2) + translation_s[..., None, :] + local_s
    velocities = rel @ d_linear_s.transpose(-1, -2) + d_translation[..., None, None, :] + d_local[..., None, :, :]
    return positions, velocities
