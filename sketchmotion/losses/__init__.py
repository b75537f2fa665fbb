"""The paper's regularisers: Length-Area (temporal consistency) and shape-preserving ARAP.

Pure functions on ``(F, P, 2)`` canvas-px points (:func:`stroke_lengths`, :func:`swept_area`,
:func:`arap_energy`) and thin modules (:class:`LengthAreaLoss`, :class:`ARAPLoss`) whose call
``loss(points, affine=None)`` returns named scalar terms already multiplied by their λ, in units of
the 256-px reference canvas (see :class:`LossConfig`).
"""

from .arap import ARAPLoss, arap_energy
from .config import LossConfig
from .length_area import LengthAreaLoss, stroke_lengths, swept_area

__all__ = ["ARAPLoss", "LengthAreaLoss", "LossConfig", "arap_energy", "stroke_lengths", "swept_area"]
