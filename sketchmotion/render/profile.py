"""Coverage of a round-capped stroke as a function of a pixel's distance to its centre line.

A stroke of half width ``r`` covers the points within ``r`` of its centre line. Seen across the
stroke that is a box of width ``2 r``; we filter it with a box of width ``edge`` (the
anti-aliasing band, output px), as area-coverage renderers do. With ``E(u) = clamp(u + 1/2, 0, 1)``:

    coverage(d) = E((r - d) / edge) - E((-r - d) / edge)

* With ``edge = 1`` (or any whole number of px) the filtered profile sampled at pixel centres is
  exact: a straight horizontal or vertical line of width ``w`` puts ``w`` px of ink in every
  column or row it crosses at any sub-pixel offset, even a line thinner than a pixel (a box of
  whole-pixel width, shifted by whole pixels, sums to one everywhere). A smooth (C1) kernel such
  as the smoothstep breaks this by up to 0.2 px per column, which is why it is not used.
* It is continuous, and piecewise linear in ``d`` and ``r``: the gradient is ``1 / edge`` in the
  band ``|d - r| < edge / 2`` (and, for lines thinner than the edge, ``d < edge / 2 - r``) and
  zero elsewhere, so a 1-px line has gradient on every pixel it touches.
* Ink ends exactly at ``d = r + edge / 2`` (the "reach"), which makes culling exact.

The uncovered fraction ``1 - coverage = E((d - r) / edge) + E((-r - d) / edge)`` is computed
directly, without cancellation, which keeps ``T / (1 - a)`` in the compositing gradient accurate.
"""

from __future__ import annotations

import torch


def edge_cdf(u: torch.Tensor) -> torch.Tensor:
    """``E(u) = clamp(u + 1/2, 0, 1)``: the fraction of a unit box centred on 0 below ``u``."""
    return (u + 0.5).clamp(0.0, 1.0)


def stroke_coverage(distance: torch.Tensor, radius: torch.Tensor, edge: float) -> torch.Tensor:
    """Coverage in [0, 1] of a pixel ``distance`` px from a stroke of half width ``radius`` px.

    Broadcasting shapes; differentiable (piecewise linear) w.r.t. ``distance`` and ``radius``.
    """
    return edge_cdf((radius - distance) / edge) - edge_cdf((-radius - distance) / edge)


def stroke_clearance(distance: torch.Tensor, radius: torch.Tensor, edge: float) -> torch.Tensor:
    """``1 - stroke_coverage(distance, radius, edge)`` computed without cancellation."""
    return edge_cdf((distance - radius) / edge) + edge_cdf((-radius - distance) / edge)


def profile_with_derivatives(
    distance: torch.Tensor, radius: torch.Tensor, edge: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(coverage, clearance, d coverage / d distance, d coverage / d radius)``, same shapes.

    Hand-written derivatives for the rasterizer's backward: ``E'(u)`` is ``1`` inside the ramp
    (``0 < E < 1``) and ``0`` outside; the chain rule brings ``1 / edge``.
    """
    outer = edge_cdf((distance - radius) / edge)  # 1 - E((r - d) / e), without cancellation
    inner = edge_cdf((-radius - distance) / edge)  # only lines thinner than the edge reach here
    slope_outer = ((outer > 0) & (outer < 1)).to(distance.dtype) / edge
    slope_inner = ((inner > 0) & (inner < 1)).to(distance.dtype) / edge
    coverage = (1.0 - outer) - inner
    return coverage, outer + inner, slope_inner - slope_outer, slope_outer + slope_inner
