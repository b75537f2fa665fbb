"""Arc length of cubic Bézier segments by Gauss–Legendre quadrature, broken at speed minima.

``L = ∫₀¹ |f′(u)| du`` for each segment. The paper samples 1000 points per curve. A fixed rule is
slow near cusps (the speed has a kink there; real sketches have them), so ``[0, 1]`` is first cut at
the interior minima of the speed and each piece integrated with a composite Gauss–Legendre rule:
3 × 20 nodes per segment give ≤ 4e-6 relative error on the LiveSketch corpus and on random control
points (checked against svgpathtools in ``tests/test_losses.py``). Differentiable w.r.t. the control
points; units are those of the control points (canvas px throughout sketchmotion).
"""

from __future__ import annotations

import torch

from .polynomial import bezier_to_power, norm_minima, polyval
from .quadrature import broken_rule, composite_gauss_legendre


def derivative_control_points(ctrl: torch.Tensor) -> torch.Tensor:
    """Bézier control points of ``f′``: ``ctrl: (..., 4, 2)`` -> ``(..., 3, 2)`` (``3 (p_{j+1} − p_j)``)."""
    return 3.0 * (ctrl[..., 1:, :] - ctrl[..., :-1, :])


def speed_minima(ctrl: torch.Tensor) -> torch.Tensor:
    """Interior local minima of ``|f′(u)|`` (cusps, near-cusps). ``ctrl: (..., 4, 2)`` -> ``(..., 2)``.

    A cubic's speed has at most two interior minima; missing ones are 0. No gradient.
    """
    return norm_minima(derivative_control_points(ctrl), count=2)


def cubic_arc_length(ctrl: torch.Tensor, order: int = 20, pieces: int = 1, split_at_cusps: bool = True) -> torch.Tensor:
    """Arc length of cubic Bézier segments.

    Args:
        ctrl: ``(..., 4, 2)`` control points (canvas px).
        order: Gauss–Legendre points per piece.
        pieces: equal sub-intervals of every cusp-free interval (composite rule).
        split_at_cusps: cut ``[0, 1]`` at the speed minima first (3 × ``pieces`` × ``order`` nodes per
            segment). The break points carry no gradient; the integrand is continuous there, so
            the exact length's gradient does not depend on them.

    Returns:
        ``(...)`` lengths in the units of ``ctrl``. Differentiable w.r.t. ``ctrl``.
    """
    nodes, weights = composite_gauss_legendre(order, pieces, device=ctrl.device, dtype=ctrl.dtype)
    if split_at_cusps:
        nodes, weights = broken_rule(speed_minima(ctrl), nodes, weights)  # (..., 3N)
    coefficients = bezier_to_power(derivative_control_points(ctrl))  # (..., 3, 2)
    tx, ty = polyval(coefficients[..., 0], nodes), polyval(coefficients[..., 1], nodes)  # (..., N)
    speed = torch.sqrt(torch.clamp(tx * tx + ty * ty, min=1e-24))
    return (speed * weights).sum(dim=-1)
