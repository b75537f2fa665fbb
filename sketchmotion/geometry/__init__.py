"""Differentiable geometry: cubic Béziers and affine maps on batched tensors."""

from .bezier import (
    bernstein,
    bernstein_derivative,
    cubic_points,
    cubic_tangents,
    gauss_legendre,
    segment_control_points,
)

__all__ = [
    "bernstein",
    "bernstein_derivative",
    "cubic_points",
    "cubic_tangents",
    "gauss_legendre",
    "segment_control_points",
]
