"""Settings of the paper's regularisers (Length-Area and shape-preserving ARAP)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..conventions import REFERENCE_CANVAS
from ..errors import ConfigError


@dataclass
class LossConfig:
    """Weights and numerics of ``L_LA`` and ``L_ARAP``.

    All weights are defined in px / px² of a ``reference_canvas``-px canvas (the paper's 256 px):
    the losses rescale lengths by ``reference_canvas / canvas_size`` and areas and ARAP energies by
    its square, so the same weights mean the same thing at any canvas size.
    """

    lambda_length: float = 0.1
    """λ_len, weight of the stroke-length term (paper: 0.1)."""
    lambda_area: float = 1e-5
    """λ_area, weight of the swept-area term (paper: 1e-5)."""
    lambda_arap: float = 0.1
    """λ_arap, weight of the ARAP term (paper: 0.1)."""

    length_mode: Literal["consecutive", "initial", "both"] = "consecutive"
    """``consecutive``: Σ_f Σ_k |L_{f+1,k} − L_{f,k}| (the paper's equation); ``initial``:
    Σ_f Σ_k |L_{f,k} − L⁰_k| against the input sketch (the paper's text); ``both``: their sum."""
    area_interpolation: Literal["linear", "affine"] = "linear"
    """How control points move between frames for the swept area: ``linear`` (straight lines,
    time integral exact) or ``affine`` (through the interpolated global affine plus linear local
    offsets, as the paper describes; needs the model's ``affine``, falls back to linear without)."""

    length_order: int = 20
    """Gauss–Legendre points per piece for arc length (the rule is first broken at the speed
    minima: 3 × 20 nodes per segment, ≤ 4e-6 relative error against svgpathtools)."""
    length_pieces: int = 1
    """Equal pieces of each interval between speed minima (composite rule)."""
    area_order: int = 16
    """Gauss–Legendre points per piece along the curve for the swept area."""
    area_pieces: int = 2
    """Equal pieces along the curve for the swept area (an even count puts the midpoint on a piece
    end: rotation about a segment's midpoint is exact)."""
    area_split: bool = False
    """Also break the swept-area rule where a curve point stands still (the pivot of a rotation):
    exact for rotations about any point of the curve, ~3× slower; the default rule is within
    ~1e-3 per segment and ~1e-5 summed over a sketch."""
    area_time_order: int = 8
    """Gauss–Legendre points in time (``affine`` interpolation only; ``linear`` is exact in time)."""

    arap_variant: Literal["rigid", "similarity"] = "rigid"
    """``rigid``: best rotation per triangle (the paper); ``similarity``: rotation + uniform scale."""
    arap_drop_long_edges: float | None = None
    """Drop Delaunay triangles whose longest edge exceeds this multiple of the median edge length
    (hull slivers); ``None`` keeps every triangle (paper-faithful)."""
    arap_reduction: Literal["sum", "mean"] = "sum"
    """How per-frame ARAP energies are combined: ``sum`` over frames (like the Σ over frames of
    ``L_LA``; the per-frame gradient does not depend on F) or ``mean``."""

    reference_canvas: int = REFERENCE_CANVAS
    """Canvas size (px) in which the weights above are defined."""

    def __post_init__(self) -> None:
        for name in ("lambda_length", "lambda_area", "lambda_arap"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0 and value == value and value != float("inf")):
                raise ConfigError(f"losses.{name} must be a finite number >= 0, got {value!r}")
        _choice("length_mode", self.length_mode, ("consecutive", "initial", "both"))
        _choice("area_interpolation", self.area_interpolation, ("linear", "affine"))
        _choice("arap_variant", self.arap_variant, ("rigid", "similarity"))
        _choice("arap_reduction", self.arap_reduction, ("sum", "mean"))
        for name in ("length_order", "length_pieces", "area_order", "area_pieces", "area_time_order"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 256:
                raise ConfigError(f"losses.{name} must be an integer in [1, 256], got {value!r}")
        if self.arap_drop_long_edges is not None and not self.arap_drop_long_edges > 0:
            raise ConfigError(f"losses.arap_drop_long_edges must be > 0 or None, got {self.arap_drop_long_edges!r}")
        if not isinstance(self.reference_canvas, int) or self.reference_canvas < 1:
            raise ConfigError(f"losses.reference_canvas must be a positive integer, got {self.reference_canvas!r}")


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"losses.{name} must be one of {', '.join(allowed)}; got {value!r}")
