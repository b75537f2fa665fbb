"""Lottie: one shape layer per stroke whose path is keyframed once per frame (``.lottie.json``, ``.lottie``).

Written through the ``lottie`` package's object model and exporters (``.lottie`` is its zipped
dotLottie archive: ``manifest.json`` plus ``animations/sketchmotion.json``).

Geometry: vertices and tangents are in the sketch's **source units**, shifted so that the source
viewBox's origin is ``(0, 0)``; the composition is ``w x h`` = the viewBox's size in the same
units (rounded to whole px, as Lottie wants integers). Only a tiny viewBox (longest side under
:data:`MIN_COMPOSITION_SIDE` units, e.g. ``0 0 1 1``) is enlarged, by a uniform scale on every
layer's transform, so the path data stay in source units either way.

Timing: ``fr`` = fps, ``ip = 0``, ``op = F``; frame ``f`` is the keyframe at time ``f``. Keyframes
hold (the pose jumps at each frame, exactly like the GIF and the MP4); with
``svg_interpolation="linear"`` they interpolate linearly instead, like the smooth animated SVG.
The animation's own ``F`` frames are written whatever ``playback`` says (Lottie players loop
by themselves). Layers are listed top first, so the last stroke of the sketch (drawn last, on
top, in SVG) is the first layer.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..animation import Animation
from ..errors import MissingDependencyError
from ..io import atomic_path
from ..svg.sketch import Sketch, StrokeStyle
from .animated_svg import source_frame_points
from .frames import FrameCache
from .options import ExportOptions

MIN_COMPOSITION_SIDE = 64.0
"""A viewBox whose longer side is shorter than this (in its units) is scaled up to :data:`SMALL_VIEWBOX_SIDE` px."""

SMALL_VIEWBOX_SIDE = 512.0
"""Composition side (px) a tiny viewBox is scaled up to."""

SIGNIFICANT_DIGITS = 7
"""Coordinates are rounded to this many significant digits of the viewBox size (like the SVG writer)."""

DOTLOTTIE_ID = "sketchmotion"
"""Animation id inside a ``.lottie`` archive (``animations/sketchmotion.json``)."""

_LINECAPS = {"butt": "Butt", "round": "Round", "square": "Square"}
_LINEJOINS = {"miter": "Miter", "miter-clip": "Miter", "arcs": "Miter", "round": "Round", "bevel": "Bevel"}


def _lottie() -> Any:
    try:
        import lottie
    except ImportError as exc:  # pragma: no cover - lottie is a dependency of the package
        raise MissingDependencyError("the Lottie writer needs the 'lottie' package: pip install lottie") from exc
    return lottie


def composition_geometry(sketch: Sketch) -> tuple[int, int, float]:
    """``(w, h, scale)``: the composition size in px and the scale from source units to it."""
    _, _, vb_width, vb_height = sketch.mapping.view_box
    longest = max(vb_width, vb_height)
    scale = 1.0 if longest >= MIN_COMPOSITION_SIDE else SMALL_VIEWBOX_SIDE / longest
    return max(1, round(vb_width * scale)), max(1, round(vb_height * scale)), scale


def lottie_frame_points(animation: Animation) -> np.ndarray:
    """``(F, P, 2)`` float64 control points in source units shifted to the viewBox origin."""
    min_x, min_y = animation.sketch.mapping.view_box[:2]
    return source_frame_points(animation) - np.array([min_x, min_y])


def stroke_bezier_arrays(sketch: Sketch, points: np.ndarray, stroke_idx: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lottie's form of one stroke in every frame.

    Args:
        points: ``(F, P, 2)`` control points (any units).

    Returns:
        ``vertices, in_tangents, out_tangents``, each ``(F, V, 2)``: the ``V`` segment end points
        (a closed stroke's first point once) and the handles before / after each vertex relative
        to it (zero where a segment is missing: the open ends).
    """
    rows = sketch.stroke_segments(stroke_idx).numpy()
    closed = sketch.strokes[stroke_idx].closed
    vertex_idx = rows[:, 0] if closed else np.append(rows[:, 0], rows[-1, 3])
    vertices = points[:, vertex_idx]
    out_tangents = np.zeros_like(vertices)
    in_tangents = np.zeros_like(vertices)
    num_segments = rows.shape[0]
    out_tangents[:, :num_segments] = points[:, rows[:, 1]] - points[:, rows[:, 0]]
    # segment j ends on vertex j + 1 (vertex 0 again for a closed stroke's last segment)
    end_slot = (np.arange(num_segments) + 1) % vertices.shape[1]
    in_tangents[:, end_slot] = points[:, rows[:, 2]] - points[:, rows[:, 3]]
    return vertices, in_tangents, out_tangents


def _color(lottie: Any, hex_color: str) -> Any:
    text = hex_color.lstrip("#")
    rgb = [int(text[i : i + 2], 16) / 255.0 for i in (0, 2, 4)] if len(text) == 6 else [0.0, 0.0, 0.0]
    return lottie.Color(*rgb)


def _stroke_style(lottie: Any, style: StrokeStyle) -> Any:
    shapes = lottie.objects.shapes
    stroke = shapes.Stroke(_color(lottie, style.color), style.source_width)
    stroke.opacity.value = 100.0 * style.opacity
    stroke.line_cap = getattr(shapes.LineCap, _LINECAPS.get(style.linecap, "Butt"))
    stroke.line_join = getattr(shapes.LineJoin, _LINEJOINS.get(style.linejoin, "Miter"))
    stroke.miter_limit = 4.0  # SVG's default stroke-miterlimit
    return stroke


def lottie_animation(animation: Animation, options: ExportOptions | None = None) -> Any:
    """The ``lottie.objects.Animation`` of ``animation`` (see the module docstring)."""
    options = options or ExportOptions()
    lottie = _lottie()
    objects = lottie.objects
    sketch = animation.sketch
    num_frames = animation.num_frames
    width, height, scale = composition_geometry(sketch)
    points = lottie_frame_points(animation)
    magnitude = math.ceil(math.log10(max(*sketch.mapping.view_box[2:], 1e-12)))
    digits = min(12, max(0, SIGNIFICANT_DIGITS - magnitude))
    points = np.round(points, digits)
    easing = objects.easing.Linear() if options.svg_interpolation == "linear" else objects.easing.Hold()

    comp = objects.Animation(n_frames=num_frames, framerate=animation.fps)
    comp.width, comp.height = width, height
    comp.in_point, comp.out_point = 0, num_frames
    prompt = animation.metadata.get("prompt")
    comp.name = str(prompt) if prompt else "sketchmotion animation"
    comp.metadata = objects.animation.Metadata()
    comp.metadata.generator = "sketchmotion"
    if prompt:
        comp.metadata.description = str(prompt)

    for stroke_idx in reversed(range(sketch.num_strokes)):
        vertices, in_tangents, out_tangents = stroke_bezier_arrays(sketch, points, stroke_idx)
        # rounding again after the subtraction keeps the written tangents short
        in_tangents, out_tangents = np.round(in_tangents, digits), np.round(out_tangents, digits)
        closed = sketch.strokes[stroke_idx].closed
        path = objects.shapes.Path()
        path.name = "path"
        for frame_idx in range(num_frames):
            bezier = objects.bezier.Bezier()
            bezier.closed = closed
            for vertex, in_tan, out_tan in zip(vertices[frame_idx].tolist(), in_tangents[frame_idx].tolist(), out_tangents[frame_idx].tolist()):
                bezier.add_point(lottie.NVector(*vertex), lottie.NVector(*in_tan), lottie.NVector(*out_tan))
            path.shape.add_keyframe(frame_idx, bezier, easing)

        group = objects.shapes.Group()
        group.name = f"stroke {stroke_idx}"
        group.add_shape(path)
        group.add_shape(_stroke_style(lottie, sketch.strokes[stroke_idx].style))

        layer = objects.layers.ShapeLayer()
        layer.name = f"stroke-{stroke_idx}"
        layer.in_point, layer.out_point, layer.start_time = 0, num_frames, 0
        layer.transform.scale.value = lottie.NVector(100.0 * scale, 100.0 * scale)
        layer.add_shape(group)
        comp.add_layer(layer)
    return comp


def lottie_json(animation: Animation, options: ExportOptions | None = None) -> dict[str, Any]:
    """The Lottie JSON document of ``animation`` as a dict."""
    return lottie_animation(animation, options).to_dict()


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write ``.lottie.json`` (plain JSON) or ``.lottie`` (dotLottie zip) atomically; ``frames`` is unused."""
    comp = lottie_animation(animation, options)
    if path.name.lower().endswith(".lottie"):
        from lottie.exporters.dot_lottie import export_dotlottie

        with atomic_path(path, suffix=".lottie") as tmp:
            export_dotlottie(comp, str(tmp), id=DOTLOTTIE_ID)
        return path
    from lottie.exporters.core import export_lottie

    with atomic_path(path, suffix=".json") as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            export_lottie(comp, handle)
    return path


def read_lottie(path: str | Path) -> Any:
    """Load a ``.lottie.json`` or ``.lottie`` file back as a ``lottie.objects.Animation``."""
    _lottie()
    path = Path(path)
    if path.name.lower().endswith(".lottie"):
        from lottie.importers.dot_lottie import import_dotlottie

        return import_dotlottie(str(path))
    from lottie.objects import Animation as LottieAnimation

    with open(path, encoding="utf-8") as handle:
        return LottieAnimation.load(json.load(handle))
