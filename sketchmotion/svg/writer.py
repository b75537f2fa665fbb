"""Writing a sketch (with any control points) back to SVG text, in source or canvas coordinates."""

from __future__ import annotations

from typing import Literal

import numpy as np
import svgwrite
import torch

from .sketch import Sketch

Coordinates = Literal["source", "canvas"]


def _fmt(value: float) -> str:
    # 9 significant digits: float32 round trips whatever the file's units
    text = f"{value:.9g}"
    if "e" in text:
        text = f"{value:.10f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def stroke_path_data(sketch: Sketch, points: np.ndarray, stroke_idx: int) -> str:
    """SVG path data ``M … C … [Z]`` of one stroke.

    ``points``: ``(P, 2)`` float array in whatever coordinates the caller wants written.
    """
    stroke = sketch.strokes[stroke_idx]
    rows = sketch.segments[stroke.segment_start : stroke.segment_start + stroke.segment_count].numpy()
    start = points[rows[0, 0]]
    parts = [f"M {_fmt(start[0])} {_fmt(start[1])}"]
    for row in rows:
        c1, c2, end = points[row[1]], points[row[2]], points[row[3]]
        parts.append(
            f"C {_fmt(c1[0])} {_fmt(c1[1])} {_fmt(c2[0])} {_fmt(c2[1])} {_fmt(end[0])} {_fmt(end[1])}"
        )
    if stroke.closed:
        parts.append("Z")
    return " ".join(parts)


def frame_points(sketch: Sketch, points: torch.Tensor | np.ndarray | None, coordinates: Coordinates) -> np.ndarray:
    """``(P, 2)`` float64 numpy points in the requested coordinates (``points`` in canvas px, default rest)."""
    pts = sketch.points if points is None else torch.as_tensor(points)
    pts = pts.detach().to("cpu", torch.float64)
    if coordinates == "source":
        pts = sketch.mapping.to_source(pts)
    return pts.numpy()


def stroke_attributes(sketch: Sketch, stroke_idx: int, coordinates: Coordinates) -> dict[str, str]:
    """Presentation attributes of one stroke (colour, width in the requested units, caps, opacity)."""
    style = sketch.strokes[stroke_idx].style
    width = style.source_width if coordinates == "source" else style.width
    attrs = {
        "fill": "none",
        "stroke": style.color,
        "stroke-width": _fmt(width),
        "stroke-linecap": style.linecap,
        "stroke-linejoin": style.linejoin,
    }
    if style.opacity < 1.0:
        attrs["stroke-opacity"] = _fmt(style.opacity)
    return attrs


def document_geometry(sketch: Sketch, coordinates: Coordinates) -> tuple[tuple[float, float, float, float], str, str]:
    """``(viewBox, width, height)`` of the written document."""
    if coordinates == "canvas":
        size = str(sketch.canvas_size)
        return (0.0, 0.0, float(sketch.canvas_size), float(sketch.canvas_size)), size, size
    vb = sketch.mapping.view_box
    width = sketch.mapping.width or _fmt(vb[2])
    height = sketch.mapping.height or _fmt(vb[3])
    return vb, width, height


def new_drawing(sketch: Sketch, coordinates: Coordinates, background: str | None = None) -> svgwrite.Drawing:
    """An empty ``svgwrite.Drawing`` with the sketch's viewBox and size (and an optional background)."""
    vb, width, height = document_geometry(sketch, coordinates)
    drawing = svgwrite.Drawing(size=(width, height), profile="full", debug=False)
    drawing.viewbox(*vb)
    if background:
        drawing.add(drawing.rect(insert=(vb[0], vb[1]), size=(vb[2], vb[3]), fill=background))
    return drawing


def sketch_to_svg(
    sketch: Sketch,
    points: torch.Tensor | np.ndarray | None = None,
    coordinates: Coordinates = "source",
    background: str | None = None,
) -> str:
    """One frame as a standalone SVG document: every stroke as ``M … C … [Z]``, no transforms.

    Args:
        sketch: topology and styles.
        points: ``(P, 2)`` canvas px (default: the sketch's rest points).
        coordinates: ``"source"`` writes the input's own viewBox and coordinates (renders like the
            input); ``"canvas"`` writes the ``canvas_size`` px square the tool works in.
        background: optional fill colour painted under the strokes (e.g. ``"white"``).
    """
    pts = frame_points(sketch, points, coordinates)
    drawing = new_drawing(sketch, coordinates, background)
    for stroke_idx in range(sketch.num_strokes):
        drawing.add(drawing.path(d=stroke_path_data(sketch, pts, stroke_idx), **stroke_attributes(sketch, stroke_idx, coordinates)))
    return drawing.tostring()
