"""2-D affine maps about a centre, composed from (scale, shear, rotation, translation) parameters.

An affine of sketchmotion is ``(..., 2, 3)`` = ``[M | t]`` acting **about a centre** ``c``
(the sketch's centre of mass): ``x′ = c + M (x − c) + t``. ``M`` is dimensionless, ``t`` and ``c``
are in canvas px. This is the form LiveSketch's global path predicts and the one the motion models
return as ``MotionOutput.affine``.
"""

from __future__ import annotations

import torch


def rotation_matrices(theta: torch.Tensor) -> torch.Tensor:
    """``theta: (...)`` radians -> ``(..., 2, 2)``; positive θ turns +x towards +y (clockwise on a y-down screen)."""
    cos, sin = torch.cos(theta), torch.sin(theta)
    return torch.stack([torch.stack([cos, -sin], -1), torch.stack([sin, cos], -1)], -2)


def compose_affine(scale: torch.Tensor, shear: torch.Tensor, rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """LiveSketch's global transform ``M = R(θ) · H · S`` with ``H = [[1, shear_y], [shear_x, 1]]``.

    Args:
        scale: ``(..., 2)`` ``(s_x, s_y)`` (1 = unchanged).
        shear: ``(..., 2)`` ``(shear_x, shear_y)`` (0 = none).
        rotation: ``(...)`` angle θ in radians.
        translation: ``(..., 2)`` canvas px.

    Returns:
        ``(..., 2, 3)`` affine ``[M | t]`` about the centre (see module docstring).
    """
    ones = torch.ones_like(shear[..., 0])
    shear_m = torch.stack([torch.stack([ones, shear[..., 1]], -1), torch.stack([shear[..., 0], ones], -1)], -2)
    linear = rotation_matrices(rotation) @ shear_m * scale[..., None, :]  # scales the columns
    return torch.cat([linear, translation[..., :, None]], dim=-1)


def apply_affine(points: torch.Tensor, affine: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
    """``c + M (x − c) + t``.

    ``points: (..., P, 2)``, ``affine: (..., 2, 3)``, ``centre: (2,)`` (all canvas px) -> ``(..., P, 2)``.
    """
    linear, translation = affine[..., :2], affine[..., 2]
    rel = points - centre
    return centre + rel @ linear.transpose(-1, -2) + translation[..., None, :]


def polar_angle(linear: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Angle θ of the polar decomposition ``M = R(θ) S`` (``S`` symmetric) of ``(..., 2, 2)`` -> ``(...)``.

    Closed form ``θ = atan2(M₁₀ − M₀₁, M₀₀ + M₁₁)``; where both arguments vanish (e.g. a reflection
    ``diag(1, −1)``) θ = 0 with a zero gradient instead of NaN.
    """
    y = linear[..., 1, 0] - linear[..., 0, 1]
    x = linear[..., 0, 0] + linear[..., 1, 1]
    degenerate = (x * x + y * y) < eps * eps
    return torch.atan2(torch.where(degenerate, torch.zeros_like(y), y), torch.where(degenerate, torch.ones_like(x), x))


def polar_decompose(linear: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``M = R(θ) S``: returns ``θ (...)`` and the symmetric ``S (..., 2, 2)`` of ``linear (..., 2, 2)``."""
    theta = polar_angle(linear)
    stretch = rotation_matrices(theta).transpose(-1, -2) @ linear
    return theta, stretch


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """``theta (...)`` wrapped into (−π, π]."""
    return torch.atan2(torch.sin(theta), torch.cos(theta))
