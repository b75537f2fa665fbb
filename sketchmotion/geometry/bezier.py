"""Cubic Bézier geometry as small pure functions on batched tensors (kornia style).

Control points are ``(..., 4, 2)`` (x before y); parameters ``t`` are ``(N,)`` in [0, 1].
Everything here is differentiable with respect to the control points.
"""

from __future__ import annotations

import functools

import numpy as np
import torch


def bernstein(t: torch.Tensor) -> torch.Tensor:
    """Cubic Bernstein basis. ``t: (N,)`` -> ``(N, 4)``."""
    s = 1.0 - t
    return torch.stack([s**3, 3 * s * s * t, 3 * s * t * t, t**3], dim=-1)


def bernstein_derivative(t: torch.Tensor) -> torch.Tensor:
    """Derivative of the cubic Bernstein basis with respect to ``t``. ``t: (N,)`` -> ``(N, 4)``."""
    s = 1.0 - t
    return torch.stack([-3 * s * s, 3 * s * s - 6 * s * t, 6 * s * t - 3 * t * t, 3 * t * t], dim=-1)


def cubic_points(ctrl: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Points on cubic curves. ``ctrl: (..., 4, 2)``, ``t: (N,)`` -> ``(..., N, 2)``."""
    basis = bernstein(t.to(ctrl))
    return torch.einsum("nj,...jd->...nd", basis, ctrl)


def cubic_tangents(ctrl: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``d f / d t`` on cubic curves. ``ctrl: (..., 4, 2)``, ``t: (N,)`` -> ``(..., N, 2)``."""
    basis = bernstein_derivative(t.to(ctrl))
    return torch.einsum("nj,...jd->...nd", basis, ctrl)


@functools.lru_cache(maxsize=32)
def _gauss_legendre_np(order: int) -> tuple[np.ndarray, np.ndarray]:
    nodes, weights = np.polynomial.legendre.leggauss(order)
    return (nodes + 1.0) / 2.0, weights / 2.0


def gauss_legendre(order: int, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Gauss–Legendre nodes and weights on [0, 1]: two ``(order,)`` tensors (weights sum to 1)."""
    nodes, weights = _gauss_legendre_np(int(order))
    return (
        torch.as_tensor(nodes, device=device, dtype=dtype),
        torch.as_tensor(weights, device=device, dtype=dtype),
    )


def segment_control_points(points: torch.Tensor, segments: torch.Tensor) -> torch.Tensor:
    """Gather control points per segment. ``points: (..., P, 2)``, ``segments: (S, 4)`` -> ``(..., S, 4, 2)``."""
    return points[..., segments, :]
