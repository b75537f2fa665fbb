"""Geometry of SVG elements as pure functions: each shape tag's subpaths, viewBox transforms.

:func:`shape_geometry` turns one ``<path>``, ``<line>``, ``<polyline>``, ``<polygon>``, ``<rect>``,
``<circle>`` or ``<ellipse>`` (its tag and attributes) into subpaths in the element's own user
units (no transform applied) and the notes it gives rise to (unreadable lengths, shapes of zero
size); the walker in :mod:`sketchmotion.svg.walker` records the notes and applies the transforms.
Lines become cubics exactly; rectangle corners, circles and ellipses are quarter
:class:`~sketchmotion.svg.curves.EllipticalArc` pieces (split finely enough when assembled).
"""

from __future__ import annotations

import math
import re
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from ..errors import SVGError
from .curves import EllipticalArc, line_to_cubic
from .pathdata import PathDataError, Primitive, Subpath, parse_path_data, parse_points
from .style import parse_length

MAX_SEGMENTS = 200_000
"""More cubic segments than this (after arc splitting and subdivision) are refused."""

SHAPE_TAGS = frozenset({"path", "line", "polyline", "polygon", "rect", "circle", "ellipse"})
"""The tags :func:`shape_geometry` reads."""

_NUMBER_TEXT_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_NON_FINITE_WORD_RE = re.compile(r"\b(nan|inf|infinity)\b", re.IGNORECASE)
_BOX_ATTRIBUTES = ("x", "y", "width", "height", "rx", "ry", "r", "cx", "cy")


class Geometry(NamedTuple):
    """The subpaths of one shape (local user units) and the notes reading it gave, in order."""

    subpaths: list[Subpath]
    notes: list[str]


def check_finite_text(text: str, what: str) -> None:
    """Refuse (:class:`SVGError`) attribute text with NaN, infinity or a number too large for a float."""
    if _NON_FINITE_WORD_RE.search(text):
        raise SVGError(f"{what} contains NaN or infinite numbers")
    for number in _NUMBER_TEXT_RE.findall(text):
        if not math.isfinite(float(number)):
            raise SVGError(f"{what} has a number too large to represent ({number})")


def read_length(text: str | None, attribute: str, reference: float, default: float, tag: str | None) -> tuple[float, str | None]:
    """The length ``text`` of ``attribute`` on ``<tag>`` in user units (``%`` of ``reference``).

    Missing, blank or ``auto``: ``default``. Unreadable: ``default`` and a note saying so.
    """
    if text is None or not text.strip() or text.strip() == "auto":
        return default, None
    try:
        return parse_length(text, reference), None
    except ValueError:
        return default, f"unreadable {attribute}={text.strip()[:30]!r} on <{tag}>; used {default:g}"


class _Lengths:
    """Reads lengths of one element's attributes, keeping the notes in order."""

    def __init__(self, attributes: Mapping[str, str], tag: str) -> None:
        self.attributes = attributes
        self.tag = tag
        self.notes: list[str] = []

    def __call__(self, attribute: str, reference: float, default: float = 0.0) -> float:
        value, note = read_length(self.attributes.get(attribute), attribute, reference, default, self.tag)
        if note:
            self.notes.append(note)
        return value


def shape_geometry(
    tag: str, attributes: Mapping[str, str], viewport: tuple[float, float], *, label: str, document: str, budget: int
) -> Geometry:
    """Subpaths of the shape ``<tag>`` with ``attributes``, in its own user units.

    ``viewport``: the nearest viewport's size in user units (for ``%`` lengths); ``label``: the
    element in messages (``rect#id``); ``document``: the file's name in errors; ``budget``:
    segments still allowed (:data:`MAX_SEGMENTS` minus those already read). Bad path data is drawn
    up to the error (with a note). Raises :class:`SVGError` for NaN/inf numbers or too many segments.
    """
    length = _Lengths(attributes, tag)
    if tag == "path":
        try:
            subpaths = parse_path_data(attributes.get("d") or "", max_segments=budget)
        except PathDataError as exc:
            length.notes.append(f"<{label}>: bad path data ({exc}); drawn up to the error")
            subpaths = exc.subpaths
        except SVGError as exc:
            raise SVGError(f"{document}: <{label}>: {exc}") from None
    elif tag == "line":
        subpaths = _line(attributes, viewport, label, length)
    elif tag in ("polyline", "polygon"):
        subpaths = _poly(tag, attributes, label, document, budget, length)
    elif tag in ("rect", "circle", "ellipse"):
        for attribute in _BOX_ATTRIBUTES:
            check_finite_text(attributes.get(attribute) or "", f"<{label}> {attribute}")
        subpaths = {"rect": _rect, "circle": _circle, "ellipse": _ellipse}[tag](viewport, length)
    else:
        subpaths = []
    return Geometry(subpaths, length.notes)


def _line(attributes: Mapping[str, str], viewport: tuple[float, float], label: str, length: _Lengths) -> list[Subpath]:
    for attribute in ("x1", "y1", "x2", "y2"):
        check_finite_text(attributes.get(attribute) or "", f"<{label}> {attribute}")
    width_ref, height_ref = viewport
    start = np.array([length("x1", width_ref), length("y1", height_ref)])
    end = np.array([length("x2", width_ref), length("y2", height_ref)])
    return [Subpath(start, [line_to_cubic(start, end)], False)]


def _poly(tag: str, attributes: Mapping[str, str], label: str, document: str, budget: int, length: _Lengths) -> list[Subpath]:
    try:
        points = parse_points(attributes.get("points") or "")
    except SVGError as exc:
        raise SVGError(f"{document}: <{label}>: {exc}") from None
    if points.shape[0] > budget + 1:
        raise SVGError(f"{document} has more than {MAX_SEGMENTS} segments; refused")
    if points.shape[0] < 2:
        if points.shape[0] == 1 or (attributes.get("points") or "").strip():
            length.notes.append(f"skipped <{tag}> with fewer than two points")
        return []
    segments: list[Primitive] = [line_to_cubic(points[k], points[k + 1]) for k in range(points.shape[0] - 1)]
    closed = tag == "polygon"
    if closed and not np.array_equal(points[-1], points[0]):
        segments.append(line_to_cubic(points[-1], points[0]))
    return [Subpath(points[0].copy(), segments, closed)]


def _rect(viewport: tuple[float, float], length: _Lengths) -> list[Subpath]:
    width_ref, height_ref = viewport
    x = length("x", width_ref)
    y = length("y", height_ref)
    width = length("width", width_ref)
    height = length("height", height_ref)
    if width <= 0 or height <= 0:
        length.notes.append("skipped <rect> of zero width or height")
        return []
    rx = length("rx", width_ref, -1.0)
    ry = length("ry", height_ref, -1.0)
    if rx < 0 and ry < 0:
        rx = ry = 0.0
    elif rx < 0:
        rx = ry
    elif ry < 0:
        ry = rx
    return [rect_subpath(x, y, width, height, min(rx, width / 2.0), min(ry, height / 2.0))]


def _circle(viewport: tuple[float, float], length: _Lengths) -> list[Subpath]:
    width_ref, height_ref = viewport
    radius = length("r", math.hypot(width_ref, height_ref) / math.sqrt(2.0))
    center = (length("cx", width_ref), length("cy", height_ref))
    if radius <= 0:
        length.notes.append("skipped <circle> of zero radius")
        return []
    return [ellipse_subpath(center, radius, radius)]


def _ellipse(viewport: tuple[float, float], length: _Lengths) -> list[Subpath]:
    width_ref, height_ref = viewport
    rx = length("rx", width_ref, -1.0)
    ry = length("ry", height_ref, -1.0)
    rx, ry = (ry if rx < 0 else rx), (rx if ry < 0 else ry)
    center = (length("cx", width_ref), length("cy", height_ref))
    if rx <= 0 or ry <= 0:
        length.notes.append("skipped <ellipse> of zero radius")
        return []
    return [ellipse_subpath(center, rx, ry)]


def rect_subpath(x: float, y: float, width: float, height: float, rx: float, ry: float) -> Subpath:
    """A rectangle from its top-left corner clockwise (on screen), corners as quarter arcs."""
    if rx <= 0 or ry <= 0:
        corners = [np.array(p, float) for p in ((x, y), (x + width, y), (x + width, y + height), (x, y + height))]
        segments: list[Primitive] = [line_to_cubic(corners[k], corners[(k + 1) % 4]) for k in range(4)]
        return Subpath(corners[0], segments, True)
    right, bottom = x + width, y + height
    # (line start, line end, arc centre, arc start angle in quarter turns) per side, clockwise
    points = [
        ((x + rx, y), (right - rx, y), (right - rx, y + ry), -1, (right, y + ry)),
        ((right, y + ry), (right, bottom - ry), (right - rx, bottom - ry), 0, (right - rx, bottom)),
        ((right - rx, bottom), (x + rx, bottom), (x + rx, bottom - ry), 1, (x, bottom - ry)),
        ((x, bottom - ry), (x, y + ry), (x + rx, y + ry), 2, (x + rx, y)),
    ]
    segments = []
    for line_start, line_end, center, quarter, arc_end in points:
        if line_start != line_end:
            segments.append(line_to_cubic(np.array(line_start), np.array(line_end)))
        segments.append(EllipticalArc(center, (rx, ry), 0.0, quarter * math.pi / 2.0, math.pi / 2.0, line_end, arc_end))
    return Subpath(np.array([x + rx, y], float), segments, True)


def ellipse_subpath(center: tuple[float, float], rx: float, ry: float) -> Subpath:
    """A full ellipse from its rightmost point, clockwise on screen, as four quarter arcs."""
    cx, cy = center
    quarter_points = [(cx + rx, cy), (cx, cy + ry), (cx - rx, cy), (cx, cy - ry)]
    segments: list[Primitive] = [
        EllipticalArc((cx, cy), (rx, ry), 0.0, k * math.pi / 2.0, math.pi / 2.0, quarter_points[k], quarter_points[(k + 1) % 4])
        for k in range(4)
    ]
    return Subpath(np.array(quarter_points[0], float), segments, True)


def encloses_area(subpath: Subpath) -> bool:
    """Whether filling the subpath paints anything: its control points are not all on one line."""
    points = [subpath.start[None]]
    for segment in subpath.segments:
        points.append(segment.to_cubics().reshape(-1, 2) if isinstance(segment, EllipticalArc) else segment)
    cloud = np.concatenate(points)
    extent = float(np.abs(cloud).max())
    if not math.isfinite(extent):
        return True  # drawn, so that assembling refuses the overflowing coordinates
    if extent == 0.0:
        return False
    cloud = cloud / extent  # relative: the mean of coordinates near the float limit would overflow
    cloud = cloud - cloud.mean(axis=0)
    singular = np.linalg.svd(cloud, compute_uv=False)
    return bool(singular.shape[0] > 1 and singular[1] > 1e-9 * max(singular[0], 1e-300))


def translate(tx: float, ty: float) -> np.ndarray:
    """``(3, 3)`` translation by ``(tx, ty)``."""
    matrix = np.eye(3)
    matrix[0, 2], matrix[1, 2] = tx, ty
    return matrix


def viewbox_transform(
    view_box: Sequence[float], width: float, height: float, preserve_aspect_ratio: str | None = None
) -> np.ndarray:
    """``(3, 3)`` map from a viewBox into a ``width`` x ``height`` viewport (SVG ``preserveAspectRatio``)."""
    vb_x, vb_y, vb_w, vb_h = view_box
    scale_x, scale_y = width / vb_w, height / vb_h
    words = (preserve_aspect_ratio or "xMidYMid meet").split()
    if words and words[0] == "defer":
        words = words[1:]
    align = words[0] if words else "xMidYMid"
    slice_ = len(words) > 1 and words[1] == "slice"
    if align != "none":
        scale_x = scale_y = max(scale_x, scale_y) if slice_ else min(scale_x, scale_y)
    tx, ty = -vb_x * scale_x, -vb_y * scale_y
    if align != "none":
        free_x, free_y = width - vb_w * scale_x, height - vb_h * scale_y
        tx += {"xMin": 0.0, "xMid": free_x / 2.0, "xMax": free_x}.get(align[:4], free_x / 2.0)
        ty += {"YMin": 0.0, "YMid": free_y / 2.0, "YMax": free_y}.get(align[4:], free_y / 2.0)
    matrix = np.diag([scale_x, scale_y, 1.0])
    matrix[0, 2], matrix[1, 2] = tx, ty
    return matrix
