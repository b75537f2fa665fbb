"""Animated SVG: one ``<path>`` per stroke whose ``d`` is animated with SMIL, in source coordinates.

Every frame of a stroke is written as ``M … C … [Z]`` with the same commands, so browsers can also
interpolate between frames (``svg_interpolation="linear"``). By default the animation is discrete:
frame ``f`` of the playback order is shown from ``f / fps`` to ``(f + 1) / fps`` seconds, exactly
like the GIF and MP4, and ``dur`` is one playback cycle (``N / fps`` for ``N`` playback frames).
The static ``d`` attribute is frame 0, which viewers without SMIL (and resvg) show. No background
is painted, so the file loads back as exactly the sketch's strokes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..animation import Animation
from ..io import atomic_write_text
from ..svg.writer import new_drawing, stroke_attributes, stroke_path_data
from .frames import FrameCache
from .options import ExportOptions, playback_order


def _number(value: float, digits: int = 6) -> str:
    text = f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return text or "0"


def source_frame_points(animation: Animation) -> np.ndarray:
    """``(F, P, 2)`` float64 control points of every frame in the sketch's source coordinates."""
    return animation.sketch.mapping.to_source(animation.points.to(torch.float64)).numpy()


def animated_svg(animation: Animation, options: ExportOptions | None = None) -> str:
    """The animated SVG document as text (see the module docstring for timing)."""
    options = options or ExportOptions()
    sketch = animation.sketch
    order = playback_order(animation.num_frames, options.playback)
    num_values = len(order)
    linear = options.svg_interpolation == "linear"
    if linear:
        # A smooth cycle ends on its first pose: N + 1 values at keyTimes i / N, i = 0 … N.
        order = order + order[:1]
        key_times = [idx / num_values for idx in range(num_values + 1)]
    else:
        key_times = [idx / num_values for idx in range(num_values)]
    duration = num_values / animation.fps
    points = source_frame_points(animation)

    drawing = new_drawing(sketch, "source")
    prompt = animation.metadata.get("prompt")
    drawing.set_desc(
        title=str(prompt) if prompt else None,
        desc=f"sketchmotion animation: {animation.num_frames} frames at {animation.fps:g} fps, {options.playback}",
    )
    timing = {
        "keyTimes": ";".join(_number(t) for t in key_times),
        "dur": f"{_number(duration)}s",
        "begin": "0s",
        "repeatCount": "indefinite",
        "calcMode": "linear" if linear else "discrete",
    }
    for stroke_idx in range(sketch.num_strokes):
        per_frame = [stroke_path_data(sketch, points[frame_idx], stroke_idx) for frame_idx in range(animation.num_frames)]
        path = drawing.path(d=per_frame[0], id=f"stroke-{stroke_idx}", **stroke_attributes(sketch, stroke_idx, "source"))
        path.add(drawing.animate(attributeName="d", values=";".join(per_frame[f] for f in order), **timing))
        drawing.add(path)
    return drawing.tostring()


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the animated SVG to ``path`` atomically (``frames`` is unused: nothing is rendered)."""
    atomic_write_text(path, animated_svg(animation, options))
    return path
