"""Raster frames of an animation, rendered by the export renderer (resvg) from the per-frame SVG.

Every raster writer (GIF, MP4, frames folder, filmstrip) and the evaluation use these, so exported
pixels are exactly what a browser shows for the per-frame SVG.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..animation import Animation
from ..svg.render import render_svg
from ..svg.writer import sketch_to_svg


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
    """
    indices = range(animation.num_frames) if frame_indices is None else frame_indices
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
