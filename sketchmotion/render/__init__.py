"""Differentiable stroke rasterizer in pure PyTorch: what the optimiser renders every step.

* :func:`rasterize` ``(points (F, P, 2), segments, widths, size) -> (F, size, size)`` coverage;
* :func:`coverage_to_rgb` ``(F, H, W) -> (F, 3, H, W)`` black ink over white;
* :func:`visible_widths`: stroke widths of at least one pixel of the frames (what the guidance draws);
* :class:`Rasterizer`, the ``nn.Module`` twin built from a :class:`~sketchmotion.svg.sketch.Sketch`;
* :func:`rasterize_dense`, the unculled reference it is tested and benchmarked against;
* :func:`gaussian_blur`, the separable blur the fitters' searches read coverage through.

Exported images still go through the SVG renderer (:mod:`sketchmotion.svg.render`).
"""

from .blur import gaussian_blur
from .module import Rasterizer, coverage_to_rgb, visible_widths
from .polyline import Polyline, infer_segment_stroke, sample_polyline
from .profile import stroke_coverage
from .rasterizer import rasterize, rasterize_polyline
from .reference import rasterize_dense

__all__ = [
    "Polyline",
    "Rasterizer",
    "coverage_to_rgb",
    "gaussian_blur",
    "infer_segment_stroke",
    "rasterize",
    "rasterize_dense",
    "rasterize_polyline",
    "sample_polyline",
    "stroke_coverage",
    "visible_widths",
]
