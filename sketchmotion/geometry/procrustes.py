"""Closed-form weighted 2-D Procrustes fits (rotation, or rotation + uniform scale).

For source vectors ``e_k`` and target vectors ``e′_k`` with weights ``α_k`` the best rotation
``R(θ)`` minimising ``Σ_k α_k ‖e′_k − R e_k‖²`` has

    cos θ = D / ρ,  sin θ = C / ρ,   D = Σ α e·e′,  C = Σ α e × e′,  ρ = √(D² + C²),

and the best uniform scale with it is ``s = ρ / Σ α ‖e‖²``. No SVD, no Python loops; batched over
any leading axes and differentiable (by the envelope theorem the energy's gradient does not flow
through ``R`` at the optimum, but autograd handles it either way).
"""

from __future__ import annotations

import torch


def procrustes_cos_sin(
    source_x: torch.Tensor,
    source_y: torch.Tensor,
    target_x: torch.Tensor,
    target_y: torch.Tensor,
    weights: torch.Tensor | None = None,
    eps: float = 1e-20,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Best rotation from vector components (the fast core of the fits below).

    Args:
        source_x, source_y, target_x, target_y: ``(..., N)`` components of the source and target
            vectors (a contiguous ``N`` axis is much faster than ``(..., N, 2)``).
        weights: ``(..., N)`` or ``None``.
        eps: where ``D² + C² < eps`` the identity (``cos = 1, sin = 0, ρ = 0``) with zero gradient.

    Returns:
        ``(cos θ, sin θ, ρ)``, each ``(...)``.
    """
    dot_terms = source_x * target_x + source_y * target_y
    cross_terms = source_x * target_y - source_y * target_x
    if weights is not None:
        dot_terms, cross_terms = weights * dot_terms, weights * cross_terms
    dot, cross = dot_terms.sum(-1), cross_terms.sum(-1)
    squared = dot * dot + cross * cross
    degenerate = squared < eps
    rho = torch.sqrt(torch.where(degenerate, torch.ones_like(squared), squared))
    cos = torch.where(degenerate, torch.ones_like(dot), dot / rho)
    sin = torch.where(degenerate, torch.zeros_like(cross), cross / rho)
    return cos, sin, torch.where(degenerate, torch.zeros_like(rho), rho)


def procrustes_rotation(source: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None, eps: float = 1e-20) -> torch.Tensor:
    """Best rotation mapping ``source`` vectors onto ``target`` vectors.

    Args:
        source: ``(..., N, 2)`` vectors (e.g. rest edges, px).
        target: ``(..., N, 2)`` vectors (deformed edges, px).
        weights: ``(..., N)`` non-negative weights, or ``None`` for 1.
        eps: where ``D² + C² < eps`` (target collapsed, or orthogonal to everything) the
            identity is returned, with zero gradient.

    Returns:
        ``(..., 2, 2)`` rotation matrices.
    """
    cos, sin, _ = procrustes_cos_sin(source[..., 0], source[..., 1], target[..., 0], target[..., 1], weights, eps)
    return torch.stack([torch.stack([cos, -sin], -1), torch.stack([sin, cos], -1)], -2)


def procrustes_similarity(
    source: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None, eps: float = 1e-20
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best rotation and uniform scale ``s R`` mapping ``source`` onto ``target``.

    Shapes as :func:`procrustes_rotation`. Returns ``(R (..., 2, 2), scale (...))``; scale is 0
    when ``source`` is all zero.
    """
    cos, sin, rho = procrustes_cos_sin(source[..., 0], source[..., 1], target[..., 0], target[..., 1], weights, eps)
    squared = (source * source).sum(-1)
    source_norm = (squared if weights is None else weights * squared).sum(-1)
    scale = rho / source_norm.clamp_min(eps)
    rotation = torch.stack([torch.stack([cos, -sin], -1), torch.stack([sin, cos], -1)], -2)
    return rotation, scale
