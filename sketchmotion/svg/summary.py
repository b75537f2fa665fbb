"""Facts about a loaded sketch, as plain JSON-ready data (what ``sketchmotion inspect`` shows)."""

from __future__ import annotations

from typing import Any

import torch

from ..geometry.bezier import cubic_tangents, gauss_legendre, segment_control_points
from .objects import object_facts, sketch_triangles
from .sketch import Sketch


def anchor_and_handle_indices(sketch: Sketch) -> tuple[torch.Tensor, torch.Tensor]:
    """Control-point indices split by role: ``(anchors, handles)``, each sorted and unique.

    Anchors are segment end points (where the curve passes); handles the two inner control points
    of each cubic (which only pull the curve).
    """
    anchors = torch.unique(sketch.segments[:, [0, 3]].reshape(-1))
    handles = torch.unique(sketch.segments[:, [1, 2]].reshape(-1))
    return anchors, handles


def segment_lengths(sketch: Sketch, order: int = 16) -> torch.Tensor:
    """``(S,)`` float64 arc length of every segment, canvas px (Gauss–Legendre on the speed)."""
    ctrl = segment_control_points(sketch.points.double(), sketch.segments)  # (S, 4, 2)
    nodes, weights = gauss_legendre(order, dtype=torch.float64)
    speed = cubic_tangents(ctrl, nodes).norm(dim=-1)  # (S, order)
    return (speed * weights).sum(dim=-1)


def sketch_summary(sketch: Sketch, triangles: torch.Tensor | None = None) -> dict[str, Any]:
    """Counts, mapping, per-stroke details and warnings of a sketch.

    Args:
        sketch: the sketch.
        triangles: ``(T, 3)`` mesh to count; default the per-object Delaunay triangulation of the
            control points (:func:`~sketchmotion.svg.objects.sketch_triangles`, the one the ARAP
            loss uses).

    Returns:
        A JSON-ready dict; ``strokes``, ``segments``, ``control_points``, ``triangles`` are counts,
        ``canvas_size`` px, ``warnings`` a list of str; ``mapping``, ``bounds`` (canvas px of
        the control points) and ``stroke_details`` (one dict per stroke, with its ``object`` id
        and the reader's ``group``) give the rest. ``objects``: one dict per object,
        ``{"id", "strokes" (stroke indices), "triangles" (count), "points" (count)}``
        (:func:`~sketchmotion.svg.objects.object_facts`); their triangles sum to ``triangles``.
    """
    if triangles is None:
        triangles = sketch_triangles(sketch)
    objects = sketch.objects
    stroke_object = sketch.stroke_object.tolist()
    anchors, handles = anchor_and_handle_indices(sketch)
    lengths = segment_lengths(sketch)
    mapping = sketch.mapping
    details = []
    for stroke_idx, stroke in enumerate(sketch.strokes):
        start, count = stroke.segment_start, stroke.segment_count
        style = stroke.style
        details.append(
            {
                "index": stroke_idx,
                "element": stroke.element,
                "subpath": stroke.subpath,
                "object": objects[stroke_object[stroke_idx]].id,
                "group": stroke.group,
                "segments": count,
                "control_points": len(sketch.stroke_point_indices(stroke_idx)),
                "closed": stroke.closed,
                "length": round(float(lengths[start : start + count].sum()), 4),
                "color": style.color,
                "width": round(style.width, 4),
                "source_width": round(style.source_width, 4),
                "opacity": round(style.opacity, 4),
                "linecap": style.linecap,
                "linejoin": style.linejoin,
            }
        )
    points = sketch.points
    return {
        "source": sketch.source,
        "canvas_size": sketch.canvas_size,
        "strokes": sketch.num_strokes,
        "closed_strokes": sum(1 for stroke in sketch.strokes if stroke.closed),
        "segments": sketch.num_segments,
        "control_points": sketch.num_points,
        "anchors": int(anchors.numel()),
        "handles": int(handles.numel()),
        "triangles": int(triangles.shape[0]),
        "objects": object_facts(sketch, triangles),
        "total_length": round(float(lengths.sum()), 4),
        "bounds": [round(float(v), 4) for v in (*points.min(dim=0).values, *points.max(dim=0).values)],
        "mapping": {
            "scale": mapping.scale,
            "offset": [mapping.offset_x, mapping.offset_y],
            "view_box": list(mapping.view_box),
            "width": mapping.width,
            "height": mapping.height,
        },
        "warnings": list(sketch.warnings),
        "stroke_details": details,
    }
