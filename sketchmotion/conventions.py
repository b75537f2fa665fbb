"""Tensor conventions, written once and cited by every docstring ("see conventions").

Coordinates
    * 2-D points are stored as ``(..., 2)`` with **x before y**.
    * **Canvas pixels**: the sketch is fitted into a square canvas of ``canvas_size`` px (default
      256); the origin is the top-left corner of the top-left pixel, **y points down** as in SVG, and
      pixel ``(i, j)`` (row, column) has its centre at ``(x, y) = (j + 0.5, i + 0.5)``.
    * **Source units**: the coordinates of the input SVG's user space (its viewBox); the
      :class:`~sketchmotion.svg.sketch.CanvasMapping` of a sketch converts both ways.

Axes and shapes
    * ``F`` frames, ``P`` control points, ``S`` cubic segments, ``K`` strokes, ``T`` triangles.
    * ``points``: ``(P, 2)`` for one sketch, ``(F, P, 2)`` for an animation, float, canvas px.
    * ``segments``: ``(S, 4)`` long, indices into the point axis; consecutive segments of a stroke
      share their joint point (segment ``s`` ends at the index segment ``s + 1`` starts with).
    * ``segment_stroke``: ``(S,)`` long, the stroke each segment belongs to.
    * Images: ink coverage ``(F, H, W)`` in [0, 1]; RGB frames ``(F, 3, H, W)`` in [0, 1], ink
      composited over white. Guidance converts to ``[-1, 1]`` only right before the VAE.
    * Lengths are in px and areas in px² **of a 256-px canvas** when used as loss terms (see
      :mod:`sketchmotion.losses`), so the paper's weights mean the same at any canvas size.
"""

REFERENCE_CANVAS = 256
"""Canvas size (px) in which the paper's loss weights are defined."""
