"""Coverage of a round-capped stroke as a function of a pixel's distance to its centre line.

A stroke of half width ``r`` covers the pixels within ``r`` of its centre line. Seen across the
stroke, that is a box of width ``2 r``; we filter it with a smooth kernel of width ``edge`` (the
anti-aliasing band, output px), the parabola ``6 x (1 - x)`` on ``[0, 1]``, whose integral is the
smoothstep ``x**2 (3 - 2 x)``. With ``E(u) = smoothstep(u + 1/2)`` (clamped):

    coverage(d) = E((r - d) / edge) - E((-r - d) / edge)

* It is exact in one dimension: a straight line of width ``w`` puts exactly ``w`` px of ink in
  every column it crosses, even a line thinner than a pixel.
* It is C1 in ``d`` and ``r``, so gradients are continuous; they are non-zero only where
  ``|d - r| < edge / 2`` (and, for lines thinner than the edge, ``d < edge / 2 - r``).
* Ink ends exactly at ``d = r + edge / 2`` (the "support"), which makes culling exact.

Since ``1 - E(u) = E(-u)``, the uncovered fraction ``1 - coverage`` is computed without
cancellation, which keeps ``T / (1 - a)`` in the compositing gradient accurate.
"""

from __future__ import annotations

import torch


def smoothstep(x: torch.Tensor) -> torch.Tensor:
    """``x**2 (3 - 2 x)`` of ``x`` clamped to [0, 1]; any shape."""
    x = x.clamp(0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def edge_cdf(u: torch.Tensor) -> torch.Tensor:
    """``E(u)``: the fraction of the kernel (width 1, centred on 0) below ``u``; any shape."""
    return smoothstep(u + 0.5)


def stroke_coverage(distance: torch.Tensor, radius: torch.Tensor, edge: float) -> torch.Tensor:
    """Coverage in [0, 1] of a pixel ``distance`` px from a stroke of half width ``radius`` px.

    Broadcasting shapes; differentiable (C1) w.r.t. ``distance`` and ``radius``.
    """
    return edge_cdf((radius - distance) / edge) - edge_cdf((-radius - distance) / edge)


def stroke_clearance(distance: torch.Tensor, radius: torch.Tensor, edge: float) -> torch.Tensor:
    """``1 - stroke_coverage(distance, radius, edge)`` computed without cancellation."""
    return edge_cdf((distance - radius) / edge) + edge_cdf((-radius - distance) / edge)


def profile_with_derivatives(
    distance: torch.Tensor, radius: torch.Tensor, edge: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(coverage, clearance, d coverage / d distance, d coverage / d radius)``, same shapes.

    Hand-written derivatives for the rasterizer's backward: with ``x1 = (r - d) / e + 1/2`` and
    ``x2 = (-r - d) / e + 1/2`` (clamped), ``E'`` is ``6 x (1 - x) / e`` and vanishes outside.
    """
    x1 = ((radius - distance) / edge + 0.5).clamp(0.0, 1.0)
    x2 = ((-radius - distance) / edge + 0.5).clamp(0.0, 1.0)
    y1 = 1.0 - x1
    s1 = x1 * x1 * (3.0 - 2.0 * x1)
    s1c = y1 * y1 * (3.0 - 2.0 * y1)  # 1 - s1
    s2 = x2 * x2 * (3.0 - 2.0 * x2)
    k1 = 6.0 * x1 * y1 / edge
    k2 = 6.0 * x2 * (1.0 - x2) / edge
    return s1 - s2, s1c + s2, k2 - k1, k1 + k2
