"""Filmstrip PNG: ``N = min(F, filmstrip_frames)`` evenly spaced frames side by side, like the paper's figures.

Frames ``round(linspace(0, F - 1, N))`` (always the first and the last) are rendered at the export
size and separated by a thin light-grey rule, so that frames with a white background stay apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..io import atomic_path
from .frames import FrameCache
from .options import ExportOptions

SEPARATOR_RGB = (208, 208, 208)


def filmstrip_indices(num_frames: int, max_frames: int) -> list[int]:
    """``min(num_frames, max_frames)`` evenly spaced frame indices, first and last included."""
    count = max(1, min(num_frames, max_frames))
    if count == 1:
        return [0]
    return [int(round(v)) for v in np.linspace(0, num_frames - 1, count)]


def separator_width(size: int) -> int:
    """Width in px of the rule between frames: 1/128 of the frame width, at least 1 px."""
    return max(1, size // 128)


def filmstrip_image(frames: np.ndarray, gap: int) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 frames -> ``(H, N W + (N - 1) gap, 3)`` uint8 strip."""
    num, height, width, _ = frames.shape
    strip = np.empty((height, num * width + (num - 1) * gap, 3), dtype=np.uint8)
    strip[...] = np.asarray(SEPARATOR_RGB, dtype=np.uint8)
    for slot, frame in enumerate(frames):
        left = slot * (width + gap)
        strip[:, left : left + width] = frame
    return strip


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the filmstrip PNG to ``path`` atomically."""
    from PIL import Image

    indices = filmstrip_indices(animation.num_frames, options.filmstrip_frames)
    strip = filmstrip_image(frames.get(indices), separator_width(options.size))
    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(strip).save(tmp, format="PNG")
    return path
