"""Quadrature rules on [0, 1], fixed or cut at per-curve break points.

A *broken* rule integrates each curve over ``[0, 1]`` cut at its own break points (where its
integrand has a kink or a sharp dip), with a composite Gauss–Legendre rule on every piece, so that
kinks sit on piece ends instead of between nodes.
"""

from __future__ import annotations

import functools

import torch

from .bezier import gauss_legendre


def composite_gauss_legendre(order: int, pieces: int = 1, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Composite Gauss–Legendre rule on [0, 1].

    ``[0, 1]`` is cut into ``pieces`` equal intervals, each integrated with an ``order``-point rule.
    Built once in float64 on the CPU and cached per (order, pieces, device, dtype); do not modify
    the returned tensors in place.

    Returns:
        nodes ``(pieces * order,)`` in (0, 1) ascending and weights ``(pieces * order,)`` summing to 1.
    """
    if order < 1 or pieces < 1:
        raise ValueError(f"order and pieces must be >= 1, got {order}, {pieces}")
    return _cached_rule(int(order), int(pieces), torch.device(device) if device is not None else torch.device("cpu"), dtype)


@functools.lru_cache(maxsize=64)
def _cached_rule(order: int, pieces: int, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    nodes, weights = gauss_legendre(order, dtype=torch.float64)
    starts = torch.arange(pieces, dtype=torch.float64) / pieces
    all_nodes = (starts[:, None] + nodes[None, :] / pieces).reshape(-1)
    all_weights = (weights[None, :] / pieces).expand(pieces, -1).reshape(-1)
    return all_nodes.to(device, dtype), all_weights.to(device, dtype)


def broken_rule(breaks: torch.Tensor, nodes: torch.Tensor, weights: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Map a rule on [0, 1] onto every piece of ``[0, 1]`` cut at ``breaks``.

    Args:
        breaks: ``(..., m)`` break points in [0, 1], any order (a break at 0 or 1 gives an empty
            piece, which contributes nothing).
        nodes, weights: ``(N,)`` a rule on [0, 1] (e.g. :func:`composite_gauss_legendre`).

    Returns:
        ``(u, w)``, both ``(..., (m + 1) N)``: nodes and weights of the broken rule
        (differentiable w.r.t. ``breaks``, so a quadrature value's gradient includes the motion of
        its break points).
    """
    zero, one = torch.zeros_like(breaks[..., :1]), torch.ones_like(breaks[..., :1])
    bounds = torch.cat([zero, breaks, one], dim=-1).sort(dim=-1).values
    start, width = bounds[..., :-1], bounds[..., 1:] - bounds[..., :-1]
    u = (start[..., None] + width[..., None] * nodes.to(breaks)).flatten(-2)
    w = (width[..., None] * weights.to(breaks)).flatten(-2)
    return u, w
