"""A picture of what the tool sees: strokes, control points, objects and the Delaunay mesh (``inspect -o``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import svgwrite
import torch

from ..errors import ConfigError
from ..geometry.mesh import triangle_edges
from ..io import atomic_path, atomic_write_text
from .objects import sketch_triangles, triangle_object
from .summary import anchor_and_handle_indices
from .writer import frame_points, stroke_attributes, stroke_path_data

MESH_COLOR = "#7fb3e6"
HANDLE_LINE_COLOR = "#9a9a9a"
ANCHOR_COLOR = "#c0392b"
HANDLE_COLOR = "#1f5fa8"
PICTURE_FORMATS = (".svg", ".png")
OBJECT_COLORS = (MESH_COLOR, "#f0a04b", "#6cc08b", "#b48ede", "#e89ac0", "#c9b458", "#5fc4c4", "#a0a0a0")
"""Mesh (and halo) colour of object 0, 1, …, cycled; object 0 keeps the one-object picture's :data:`MESH_COLOR`."""
OBJECT_HALO_OPACITY = "0.35"


def _fmt(value: float) -> str:
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def mesh_picture_svg(sketch, triangles: torch.Tensor | None = None, show_mesh: bool = True) -> str:
    """SVG text, in canvas px, of the sketch with its control points and Delaunay triangulation.

    Layers, bottom to top: white background, object halos (only with several objects: every
    stroke underlaid, 4 px wider, in its object's colour of :data:`OBJECT_COLORS`), mesh edges
    (thin, in the colour of the triangle's object; blue for one object), strokes (their own colour
    and width, at 60 % opacity so the points stay readable), handle lines (grey, from each handle
    to its anchor), anchors (filled red squares: points the curve passes through), handles
    (hollow blue circles: points that only pull the curve). Object groups have ids
    ``object-<index>`` and a ``<title>`` with the object's id.

    Args:
        sketch: the :class:`~sketchmotion.svg.sketch.Sketch` (its :attr:`~Sketch.objects`).
        triangles: ``(T, 3)`` long mesh; default the per-object mesh
            :func:`~sketchmotion.svg.objects.sketch_triangles`.
        show_mesh: draw the mesh edges.
    """
    size = sketch.canvas_size
    unit = size / 256.0  # marker sizes follow the canvas so the picture reads the same at any size
    pts = frame_points(sketch, None, "canvas")
    drawing = svgwrite.Drawing(size=(str(size), str(size)), profile="full", debug=False)
    drawing.viewbox(0, 0, size, size)
    drawing.add(drawing.rect(insert=(0, 0), size=(size, size), fill="white"))
    objects = sketch.objects
    if len(objects) > 1:
        halos = drawing.g(id="objects", fill="none", stroke_linecap="round", stroke_linejoin="round", stroke_opacity=OBJECT_HALO_OPACITY)
        for object_idx, obj in enumerate(objects):
            group = drawing.g(id=f"object-{object_idx}", stroke=OBJECT_COLORS[object_idx % len(OBJECT_COLORS)])
            group.set_desc(title=obj.id)
            for stroke_idx in obj.strokes:
                width = sketch.strokes[stroke_idx].style.width + 4 * unit
                group.add(drawing.path(d=stroke_path_data(sketch, pts, stroke_idx), stroke_width=_fmt(width)))
            halos.add(group)
        drawing.add(halos)
    if show_mesh:
        if triangles is None:
            triangles = sketch_triangles(sketch)
        triangles = torch.as_tensor(triangles, dtype=torch.long).reshape(-1, 3)
        owner = triangle_object(sketch, triangles)
        for object_idx in range(len(objects)):
            edges = triangle_edges(triangles[owner == object_idx]).numpy()
            if not edges.shape[0]:
                continue
            data = " ".join(
                f"M {_fmt(pts[a, 0])} {_fmt(pts[a, 1])} L {_fmt(pts[b, 0])} {_fmt(pts[b, 1])}" for a, b in edges
            )
            color = OBJECT_COLORS[object_idx % len(OBJECT_COLORS)]
            drawing.add(drawing.path(d=data, fill="none", stroke=color, stroke_width=_fmt(0.6 * unit), stroke_opacity="0.9"))
    strokes = drawing.g(id="strokes", opacity="0.6")  # lighter, so points on top of them stand out
    for stroke_idx in range(sketch.num_strokes):
        strokes.add(drawing.path(d=stroke_path_data(sketch, pts, stroke_idx), **stroke_attributes(sketch, stroke_idx, "canvas")))
    drawing.add(strokes)
    segments = sketch.segments.numpy()
    handle_lines = []
    for first, handle1, handle2, last in segments:
        handle_lines.append(f"M {_fmt(pts[first, 0])} {_fmt(pts[first, 1])} L {_fmt(pts[handle1, 0])} {_fmt(pts[handle1, 1])}")
        handle_lines.append(f"M {_fmt(pts[last, 0])} {_fmt(pts[last, 1])} L {_fmt(pts[handle2, 0])} {_fmt(pts[handle2, 1])}")
    drawing.add(drawing.path(d=" ".join(handle_lines), fill="none", stroke=HANDLE_LINE_COLOR, stroke_width=_fmt(0.5 * unit)))
    anchors, handles = anchor_and_handle_indices(sketch)
    half = 1.6 * unit
    anchor_group = drawing.g(id="anchors", fill=ANCHOR_COLOR)
    for idx in anchors.tolist():
        anchor_group.add(drawing.rect(insert=(_fmt(pts[idx, 0] - half), _fmt(pts[idx, 1] - half)), size=(_fmt(2 * half), _fmt(2 * half))))
    drawing.add(anchor_group)
    handle_group = drawing.g(id="handles", fill="white", stroke=HANDLE_COLOR, stroke_width=_fmt(0.6 * unit))
    for idx in handles.tolist():
        handle_group.add(drawing.circle(center=(_fmt(pts[idx, 0]), _fmt(pts[idx, 1])), r=_fmt(1.4 * unit)))
    drawing.add(handle_group)
    return drawing.tostring()


def write_mesh_picture(
    sketch, path: str | os.PathLike, size: int | None = None, triangles: torch.Tensor | None = None
) -> Path:
    """Write :func:`mesh_picture_svg` to ``path`` atomically: ``.svg`` as is, ``.png`` rendered by resvg.

    ``size``: PNG width in px (default twice the canvas, at least 512).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in PICTURE_FORMATS:
        raise ConfigError(f"the picture must be .svg or .png, got {path.name!r}")
    svg_text = mesh_picture_svg(sketch, triangles)
    if suffix == ".svg":
        return atomic_write_text(path, svg_text)
    from PIL import Image

    from .render import check_raster_pixels, render_svg

    width = size or max(512, 2 * sketch.canvas_size)
    check_raster_pixels(width, width, f"the picture {path.name}")  # before resvg, which aborts when it cannot allocate
    pixels = render_svg(svg_text, width)
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(pixels)).save(tmp, format="PNG")
    return path
