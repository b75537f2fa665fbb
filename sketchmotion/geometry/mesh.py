"""Delaunay triangulation of control points (the mesh the ARAP loss and ``inspect`` use)."""

from __future__ import annotations

import numpy as np
import torch


def delaunay_triangles(points: torch.Tensor | np.ndarray, drop_long_edges: float | None = None) -> torch.Tensor:
    """Triangulate rest control points with scipy's Delaunay (Qhull).

    Args:
        points: ``(P, 2)`` canvas px. Duplicate points (e.g. a closed stroke drawn twice) are merged
            for the triangulation and mapped back to their first index.
        drop_long_edges: optional filter, off by default (paper-faithful). When given, a triangle is
            dropped if its longest edge is longer than ``drop_long_edges`` times the median edge
            length of the mesh (removes hull slivers spanning empty space).

    Returns:
        ``(T, 3)`` long vertex indices, counter-clockwise in a y-up frame. ``T`` is 0 when the points
        are fewer than 3 or all collinear.
    """
    from scipy.spatial import Delaunay, QhullError

    pts = np.asarray(torch.as_tensor(points).detach().cpu().double().numpy()).reshape(-1, 2)
    if pts.shape[0] < 3:
        return torch.zeros((0, 3), dtype=torch.long)
    unique, first_index = np.unique(np.round(pts, 6), axis=0, return_index=True)
    if unique.shape[0] < 3:
        return torch.zeros((0, 3), dtype=torch.long)
    try:
        tri = Delaunay(pts[first_index])
    except QhullError:  # all collinear
        return torch.zeros((0, 3), dtype=torch.long)
    simplices = first_index[tri.simplices]
    # Drop zero-area triangles Qhull may keep for nearly collinear input.
    a, b, c = pts[simplices[:, 0]], pts[simplices[:, 1]], pts[simplices[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = np.abs(cross) > 1e-9
    if drop_long_edges is not None and keep.any():
        edges = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)], 1)
        median = np.median(edges[keep])
        keep &= edges.max(axis=1) <= drop_long_edges * median
    return torch.as_tensor(simplices[keep], dtype=torch.long)


def triangle_edges(triangles: torch.Tensor) -> torch.Tensor:
    """Unique undirected edges of a mesh. ``triangles: (T, 3)`` -> ``(E, 2)`` long, sorted pairs."""
    if triangles.numel() == 0:
        return torch.zeros((0, 2), dtype=torch.long)
    pairs = torch.cat([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    pairs = torch.sort(pairs, dim=1).values
    return torch.unique(pairs, dim=0)
