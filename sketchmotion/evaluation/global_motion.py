"""The whole-drawing motion of an animation: translation, rotation and scale of every frame.

Each frame's control points are fitted to the rest sketch's by a similarity (closed-form
Procrustes about the centroids): what a whole-drawing prompt ("moving left", "spinning
clockwise", "growing") asks for, measured. The toy prior's oracle tests and ``bench/toy_prior.py``
read their signs and sizes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..geometry.procrustes import procrustes_cos_sin


@dataclass(frozen=True)
class GlobalMotion:
    """Similarity of every frame to the rest pose, each ``(F,)`` float64 tensor.

    ``dx``, ``dy``: centroid displacement, canvas px (y down); ``angle``: rotation in degrees,
    positive = clockwise on screen (y down); ``scale``: uniform scale factor.
    """

    dx: torch.Tensor
    dy: torch.Tensor
    angle: torch.Tensor
    scale: torch.Tensor

    def last(self) -> dict[str, float]:
        """The last frame's motion as plain floats (``dx``, ``dy``, ``angle``, ``scale``)."""
        return {"dx": float(self.dx[-1]), "dy": float(self.dy[-1]), "angle": float(self.angle[-1]),
                "scale": float(self.scale[-1])}


def global_motion(points: torch.Tensor, rest: torch.Tensor) -> GlobalMotion:
    """Fit every frame of ``points (F, P, 2)`` (canvas px) to ``rest (P, 2)`` by a similarity.

    The rotation is the Procrustes angle of the centred points (``atan2`` of the summed cross and
    dot products), the scale the ratio of RMS radii, so a rotation does not shrink the scale.
    """
    points, rest = points.double(), rest.double()
    rest_centre = rest.mean(0)
    centre = points.mean(1)  # (F, 2)
    source = (rest - rest_centre).expand(points.shape[0], -1, -1)
    target = points - centre[:, None]
    cos, sin, _ = procrustes_cos_sin(source[..., 0], source[..., 1], target[..., 0], target[..., 1])
    angle = torch.atan2(sin, cos) * (180.0 / math.pi)
    scale = target.pow(2).sum((-1, -2)).sqrt() / source.pow(2).sum((-1, -2)).sqrt().clamp_min(1e-12)
    shift = centre - rest_centre
    return GlobalMotion(dx=shift[:, 0], dy=shift[:, 1], angle=angle, scale=scale)
