"""Raster frames of an animation, rendered by the export renderer (resvg) from the per-frame SVG.

Every raster writer (GIF, MP4, frames folder, filmstrip) and the evaluation use these, so exported
pixels are exactly what a browser shows for the per-frame SVG.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..animation import Animation
from ..errors import InputError
from ..svg.render import MAX_RASTER_PIXELS, check_raster_pixels, render_svg
from ..svg.writer import document_geometry, sketch_to_svg

__all__ = ["MAX_RASTER_PIXELS", "FrameCache", "check_raster_size", "frame_svg", "raster_size", "render_frames"]


def raster_size(sketch, width: int) -> tuple[int, int]:
    """``(width, height)`` in px of a frame of ``sketch`` rendered ``width`` px wide.

    The height follows the written document's aspect (its ``width``/``height``, else its
    viewBox), as resvg computes it: the document's size rounded to whole px, then the height
    rounded up. Computed from the mapping alone: nothing is rendered.
    """
    from ..svg.style import parse_length

    view_box, width_text, height_text = document_geometry(sketch, "source")

    def px(text: str, fallback: float) -> float:
        try:
            value = parse_length(text, fallback)
        except (ValueError, InputError):  # an unreadable size (a hand-made animation file): the viewBox's
            return fallback
        return value if math.isfinite(value) and value > 0 else fallback

    doc_width = max(1.0, math.floor(px(width_text, view_box[2]) + 0.5))
    doc_height = max(1.0, math.floor(px(height_text, view_box[3]) + 0.5))
    height = math.ceil(width * doc_height / doc_width) if math.isfinite(doc_width * doc_height) else math.inf
    return int(width), height if math.isinf(height) else int(height)


def check_raster_size(sketch, width: int, what: str = "a raster frame") -> tuple[int, int]:
    """:func:`raster_size`, or :class:`~sketchmotion.errors.ConfigError` (naming ``what`` and the
    drawing's frame) when it exceeds :data:`~sketchmotion.svg.render.MAX_RASTER_PIXELS`."""
    frame_width, frame_height = raster_size(sketch, width)
    view_box = sketch.mapping.view_box
    check_raster_pixels(
        frame_width, frame_height, what,
        f": the drawing's frame is {view_box[2]:g} x {view_box[3]:g}; use a smaller size or a vector output (.svg)",
    )
    return frame_width, frame_height


def frame_svg(animation: Animation, frame_idx: int, background: str | None = None) -> str:
    """Frame ``frame_idx`` as a standalone SVG document in the sketch's source viewBox and coordinates."""
    return sketch_to_svg(animation.sketch, animation.points[frame_idx], coordinates="source", background=background)


def render_frames(
    animation: Animation,
    size: int = 512,
    *,
    background: str = "white",
    frame_indices: Sequence[int] | None = None,
) -> np.ndarray:
    """Render frames with resvg.

    Args:
        animation: the animation (points ``(F, P, 2)`` canvas px).
        size: output width in px; the height follows the source viewBox's aspect.
        background: colour the frames are composited over (painted in the SVG and behind it).
        frame_indices: which frames, in this order (default all ``F``).

    Returns:
        ``(N, H, W, 3)`` uint8 RGB, ``N = len(frame_indices)``.

    Raises:
        ConfigError: a frame would exceed :data:`MAX_RASTER_PIXELS` (see :func:`check_raster_size`).
    """
    indices = range(animation.num_frames) if frame_indices is None else frame_indices
    check_raster_size(animation.sketch, size)  # before resvg, which aborts on a pixmap it cannot allocate
    # One resvg call per frame: this runs once per export, not per optimisation step, and resvg
    # holds the GIL, so threads would not help.
    images = [render_svg(frame_svg(animation, frame_idx, background), size=size, background=background) for frame_idx in indices]
    if not images:
        return np.zeros((0, 0, 0, 3), dtype=np.uint8)
    return np.stack(images)


class FrameCache:
    """Frames rendered on demand at one size and background, each frame at most once.

    Shared by the writers of one :func:`~sketchmotion.writers.write_outputs` call so that a GIF,
    an MP4 and a frames folder of the same export render every frame only once.
    """

    def __init__(self, animation: Animation, size: int, background: str = "white") -> None:
        self.animation = animation
        self.size = int(size)
        self.background = background
        self._frames: dict[int, np.ndarray] = {}

    def get(self, frame_indices: Sequence[int] | None = None) -> np.ndarray:
        """``(N, H, W, 3)`` uint8 frames in the order of ``frame_indices`` (default all)."""
        indices = list(range(self.animation.num_frames)) if frame_indices is None else [int(i) for i in frame_indices]
        missing = sorted({i for i in indices if i not in self._frames})
        if missing:
            rendered = render_frames(self.animation, self.size, background=self.background, frame_indices=missing)
            self._frames.update(zip(missing, rendered))
        return np.stack([self._frames[i] for i in indices])
