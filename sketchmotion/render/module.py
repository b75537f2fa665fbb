"""RGB compositing and the ``nn.Module`` twin of :func:`~sketchmotion.render.rasterize`."""

from __future__ import annotations

import torch
from torch import nn

from ..errors import InputError
from ..svg.sketch import Sketch
from .polyline import DEFAULT_TOLERANCE
from .rasterizer import rasterize


def coverage_to_rgb(coverage: torch.Tensor) -> torch.Tensor:
    """Black ink over white: ``coverage (F, H, W)`` in [0, 1] -> ``(F, 3, H, W)`` RGB in [0, 1].

    Differentiable; the result is a fresh contiguous tensor (safe to modify in place).
    """
    if coverage.dim() != 3:
        raise InputError(f"coverage must be (F, H, W), got {tuple(coverage.shape)}")
    return (1.0 - coverage)[:, None].expand(-1, 3, -1, -1).contiguous()


def visible_widths(widths: torch.Tensor, size: int, canvas_size: int, min_width: float = 1.0) -> torch.Tensor:
    """Stroke widths as the guidance draws them: each at least ``min_width`` px of a ``size``-px frame.

    ``widths: (S,)`` canvas px (of a ``canvas_size`` canvas) -> ``(S,)`` canvas px, those below
    ``min_width · canvas_size / size`` raised to it, the others unchanged; ``min_width`` 0 returns
    ``widths`` itself. A stroke thinner than a pixel of the frames is drawn as a faint smear that a
    prior barely sees: the 1-px outline of a filled icon is a quarter of a pixel on the toy's 64-px
    frames. Drawn a pixel wide it is a hairline, as PostScript and PDF draw a line thinner than the
    device's pixel. Differentiable in ``widths`` (no gradient where raised).
    """
    if min_width <= 0:
        return widths
    return widths.clamp_min(float(min_width) * float(canvas_size) / float(size))


class Rasterizer(nn.Module):
    """Renders frames of one sketch: ``Rasterizer(sketch, size, edge)(points) -> (F, 3, H, W)``.

    Holds the sketch's topology and styles (segments, widths, opacity, stroke of every segment)
    as buffers, so it moves with ``.to(device)``. ``edge`` (output px) is a plain attribute that a
    schedule may change between steps, e.g. wide early in an optimisation, then 1.
    """

    def __init__(self, sketch: Sketch, size: int, edge: float = 1.0, tolerance: float = DEFAULT_TOLERANCE) -> None:
        super().__init__()
        self.size = int(size)
        self.edge = float(edge)
        self.tolerance = float(tolerance)
        self.canvas_size = int(sketch.canvas_size)
        self.register_buffer("segments", sketch.segments.clone(), persistent=False)
        self.register_buffer("widths", sketch.segment_widths.clone(), persistent=False)
        self.register_buffer("opacity", sketch.segment_opacity.clone(), persistent=False)
        self.register_buffer("segment_stroke", sketch.segment_stroke.clone(), persistent=False)

    def coverage(self, points: torch.Tensor, widths: torch.Tensor | None = None) -> torch.Tensor:
        """``points: (F, P, 2)`` or ``(P, 2)`` canvas px -> ``(F, H, W)`` ink coverage.

        ``widths``: optional ``(S,)`` canvas px replacing the sketch's (e.g. learnable widths).
        """
        if points.dim() == 2:
            points = points[None]
        return rasterize(
            points,
            self.segments,
            self.widths.to(points.dtype) if widths is None else widths,
            self.size,
            canvas_size=self.canvas_size,
            edge=self.edge,
            opacity=self.opacity.to(points.dtype),
            segment_stroke=self.segment_stroke,
            tolerance=self.tolerance,
        )

    def forward(self, points: torch.Tensor, widths: torch.Tensor | None = None) -> torch.Tensor:
        """``points: (F, P, 2)`` or ``(P, 2)`` canvas px -> ``(F, 3, H, W)`` RGB, black ink over white."""
        return coverage_to_rgb(self.coverage(points, widths))

    def extra_repr(self) -> str:
        return f"size={self.size}, edge={self.edge}, canvas_size={self.canvas_size}, segments={self.segments.shape[0]}"
