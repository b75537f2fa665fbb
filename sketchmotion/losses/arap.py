"""The paper's shape-preserving ARAP loss ``L_ARAP = Σ_e α_e ‖e′ − R e‖²`` on a fixed Delaunay mesh.

The mesh is the Delaunay triangulation of the rest control points (``sketch.points``), made per
object (:func:`sketchmotion.svg.objects.sketch_triangles`, the same mesh ``inspect`` draws): each
object of :attr:`Sketch.objects <sketchmotion.svg.sketch.Sketch.objects>` is triangulated on its
own points, so no triangle spans two objects and objects may move apart freely; an object with
fewer than 3 distinct or only collinear points gets no triangles (nothing holds its shape). A
sketch of one object (the default) gets exactly the Delaunay mesh of all its points. The
topology is fixed for all frames. Per frame and triangle the best rotation ``R`` (or rotation and
uniform scale, ``similarity``) between the rest edges ``e`` and the deformed edges ``e′`` is found
in closed form (:mod:`sketchmotion.geometry.procrustes`) and the residual summed over the
triangle's three edges, then over all triangles (an interior edge counts once per triangle).

Edge weights: ``α_e = |e| / mean(|e|)`` — proportional to the rest edge length (the paper),
normalised to mean 1 over all (triangle, edge) pairs so that α is dimensionless and the energy is in
px² (canvas px; :class:`ARAPLoss` rescales it to px² of the 256-px reference canvas).
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import InputError
from ..geometry.procrustes import procrustes_cos_sin
from ..svg.objects import sketch_triangles
from ..svg.sketch import Sketch
from .config import LossConfig


def triangle_edge_vectors(points: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """The three edges ``b − a, c − b, a − c`` of every triangle.

    ``points: (..., P, 2)``, ``triangles: (T, 3)`` long -> ``(..., T, 3, 2)`` (units of ``points``).
    """
    corners = points[..., triangles.to(points.device), :]  # (..., T, 3, 2)
    return corners[..., [1, 2, 0], :] - corners


def _edge_index(triangles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat start / end vertex of every (triangle, edge): two ``(3T,)`` long tensors."""
    return triangles.reshape(-1), triangles[:, [1, 2, 0]].reshape(-1)


def _edge_components(points: torch.Tensor, start: torch.Tensor, end: torch.Tensor, num_triangles: int) -> tuple[torch.Tensor, torch.Tensor]:
    """x and y components ``(..., T, 3)`` of the triangle edges, gathered per component (fast)."""
    x, y = points[..., 0].contiguous(), points[..., 1].contiguous()
    ex = x.index_select(-1, end) - x.index_select(-1, start)
    ey = y.index_select(-1, end) - y.index_select(-1, start)
    return ex.unflatten(-1, (num_triangles, 3)), ey.unflatten(-1, (num_triangles, 3))


def edge_weights(rest_edges: torch.Tensor) -> torch.Tensor:
    """α proportional to rest edge length, mean 1. ``rest_edges: (T, 3, 2)`` -> ``(T, 3)`` dimensionless."""
    lengths = torch.linalg.vector_norm(rest_edges, dim=-1)
    if lengths.numel() == 0:
        return lengths
    return lengths / lengths.mean().clamp_min(1e-12)


def _energy_from_components(ex, ey, rx, ry, weights, variant):
    """Per-triangle energy from deformed ``(ex, ey)`` and rest ``(rx, ry)`` edge components, ``(..., T, 3)``."""
    if variant not in ("rigid", "similarity"):
        raise InputError(f"ARAP variant must be 'rigid' or 'similarity', got {variant!r}")
    cos, sin, rho = procrustes_cos_sin(rx, ry, ex, ey, weights)
    if variant == "similarity":
        scale = rho / (weights * (rx * rx + ry * ry)).sum(-1).clamp_min(1e-20)
        cos, sin = cos * scale, sin * scale
    cos, sin = cos[..., None], sin[..., None]
    residual_x = ex - (cos * rx - sin * ry)
    residual_y = ey - (sin * rx + cos * ry)
    return (weights * (residual_x * residual_x + residual_y * residual_y)).sum(-1)


def arap_energy_edges(
    deformed_edges: torch.Tensor, rest_edges: torch.Tensor, weights: torch.Tensor, variant: str = "rigid"
) -> torch.Tensor:
    """Per-triangle ARAP energy from edge vectors.

    Args:
        deformed_edges: ``(..., T, 3, 2)`` px.
        rest_edges: ``(T, 3, 2)`` px.
        weights: ``(T, 3)`` α per edge.
        variant: ``"rigid"`` (best rotation) or ``"similarity"`` (rotation + uniform scale).

    Returns:
        ``(..., T)`` energies ``Σ_edges α ‖e′ − R e‖²`` in px².
    """
    rest = rest_edges.to(deformed_edges)
    return _energy_from_components(
        deformed_edges[..., 0], deformed_edges[..., 1], rest[..., 0], rest[..., 1], weights.to(deformed_edges), variant
    )


def arap_energy(
    points: torch.Tensor,
    sketch: Sketch,
    variant: str = "rigid",
    triangles: torch.Tensor | None = None,
) -> torch.Tensor:
    """ARAP energy of every frame against the rest pose ``sketch.points``.

    Args:
        points: ``(F, P, 2)`` canvas px (any leading axes, or ``(P, 2)``).
        sketch: rest pose and point count.
        variant: ``"rigid"`` (the paper) or ``"similarity"``.
        triangles: ``(T, 3)`` mesh; default the per-object Delaunay mesh of ``sketch.points``
            (:func:`~sketchmotion.svg.objects.sketch_triangles`).

    Returns:
        ``(F,)`` energies in canvas px² (leading axes as ``points``); zeros when the rest points
        cannot be triangulated (fewer than 3, or collinear). Differentiable w.r.t. ``points``.
    """
    if points.ndim < 2 or points.shape[-2:] != (sketch.num_points, 2):
        raise InputError(f"points must be (..., {sketch.num_points}, 2) for this sketch, got {tuple(points.shape)}")
    if triangles is None:
        triangles = sketch_triangles(sketch)
    triangles = triangles.to(points.device)
    start, end = _edge_index(triangles)
    rx, ry = _edge_components(sketch.points.to(points), start, end, triangles.shape[0])
    weights = edge_weights(torch.stack([rx, ry], dim=-1))
    ex, ey = _edge_components(points, start, end, triangles.shape[0])
    return _energy_from_components(ex, ey, rx, ry, weights, variant).sum(-1)


class ARAPLoss(nn.Module):
    """``L_ARAP`` of one sketch as a module: ``loss(points (F, P, 2), affine=None) -> {"arap": ()}``.

    ``"arap"`` = λ_arap · (Σ_f or mean_f) E_f · (256 / canvas_size)², with E_f the paper's
    ``Σ_e α_e ‖e′ − R e‖²`` summed over all triangles' edges (see :func:`arap_energy`). The
    reduction over frames is ``config.arap_reduction`` (default ``sum``). ``affine`` is accepted
    for a uniform regulariser interface and unused. The mesh is built once, here, per object of
    ``sketch.objects`` (see the module docstring); ``config.arap_drop_long_edges`` takes its
    median per object.
    """

    def __init__(self, sketch: Sketch, config: LossConfig | None = None) -> None:
        super().__init__()
        self.sketch = sketch
        self.config = config or LossConfig()
        self.unit = self.config.reference_canvas / sketch.canvas_size
        triangles = sketch_triangles(sketch, drop_long_edges=self.config.arap_drop_long_edges)
        start, end = _edge_index(triangles)
        rest_edges = triangle_edge_vectors(sketch.points, triangles)
        self.register_buffer("triangles", triangles, persistent=False)
        self.register_buffer("edge_start", start, persistent=False)
        self.register_buffer("edge_end", end, persistent=False)
        self.register_buffer("rest_x", rest_edges[..., 0].contiguous(), persistent=False)
        self.register_buffer("rest_y", rest_edges[..., 1].contiguous(), persistent=False)
        self.register_buffer("weights", edge_weights(rest_edges), persistent=False)

    @property
    def num_triangles(self) -> int:
        """``T``, triangles of the fixed mesh."""
        return int(self.triangles.shape[0])

    def energy(self, points: torch.Tensor) -> torch.Tensor:
        """``points: (F, P, 2)`` canvas px -> ``(F,)`` energies in canvas px²."""
        if points.ndim < 2 or points.shape[-2:] != (self.sketch.num_points, 2):
            raise InputError(f"points must be (..., {self.sketch.num_points}, 2) for this sketch, got {tuple(points.shape)}")
        ex, ey = _edge_components(points, self.edge_start, self.edge_end, self.num_triangles)
        return _energy_from_components(ex, ey, self.rest_x, self.rest_y, self.weights, self.config.arap_variant).sum(-1)

    def forward(self, points: torch.Tensor, affine: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """``points: (F, P, 2)`` canvas px -> ``{"arap": scalar}`` (already × λ_arap)."""
        if self.config.lambda_arap == 0:
            return {"arap": points.new_zeros(())}
        energy = self.energy(points)
        total = energy.sum() if self.config.arap_reduction == "sum" else energy.mean()
        return {"arap": self.config.lambda_arap * self.unit**2 * total}
