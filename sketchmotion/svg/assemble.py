"""Assembling the raw strokes the reader gathered into a :class:`~sketchmotion.svg.sketch.Sketch`.

Each :class:`RawStroke` is one subpath in its element's user units with the matrix to the root's
user space and its paint. :func:`assemble_sketch` checks the coordinates, fits the drawing's
bounds (or the document's frame) into the square canvas, splits arcs finely enough on the canvas
(:data:`ARC_TOLERANCE_PX`) and long cubics (``max_segment_length``), shares the joints of
consecutive segments (a closed stroke ends on its first point) and sets the stroke widths in
canvas px (:data:`FILL_OUTLINE_WIDTH_PX` for the outline of a filled shape).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import ConfigError, SVGError
from .curves import EllipticalArc, arc_piece_counts, arcs_to_cubics, cubic_bounds, pieces_for_length, quarter_pieces, subdivide_cubics
from .pathdata import Primitive
from .shapes import MAX_SEGMENTS
from .sketch import Sketch, Stroke, StrokeStyle, fit_mapping

MAX_COORDINATE = 1e9
"""Source coordinates beyond this magnitude (after transforms) are refused as absurd."""
ARC_TOLERANCE_PX = 0.02
"""Largest distance (canvas px) between an arc and its cubic pieces."""
FILL_OUTLINE_WIDTH_PX = 1.0
"""Stroke width (canvas px) of the outline drawn for a filled shape that has no stroke."""
from ..limits import MAX_FRAME_ASPECT  # noqa: F401  (the budget lives with the others)


class Notes:
    """The warnings of one reading: each message once, in first-seen order, with its count."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def add(self, message: str) -> None:
        self.counts[message] = self.counts.get(message, 0) + 1

    def messages(self) -> list[str]:
        return [message if count == 1 else f"{message} (x{count})" for message, count in self.counts.items()]


@dataclass
class RawStroke:
    """One subpath to draw, as the reader found it (before fitting into the canvas)."""

    segments: list[Primitive]  # local user units
    matrix: np.ndarray  # (3, 3) local -> root user units
    closed: bool
    color: str
    opacity: float
    source_width: float | None  # root user units; None: a fill outline (width set after fitting)
    linecap: str
    linejoin: str
    element: str
    subpath: int
    group: str = ""  # the object the document's structure gives the stroke (``Stroke.group``)


@dataclass(frozen=True)
class DocumentFrame:
    """What the root ``<svg>`` says about its frame: its viewBox, its absolute size in px (None when
    unknown) and its ``width``/``height`` attributes as written ("" when absent)."""

    view_box: tuple[float, float, float, float] | None
    width_px: float | None
    height_px: float | None
    width_text: str
    height_text: str

    def frame(
        self, bounds: tuple[float, float, float, float], max_width: float
    ) -> tuple[tuple[float, float, float, float], str | None, str | None]:
        """``(viewBox, width, height)`` to write results back with (see :class:`CanvasMapping`).

        The input's viewBox when it has one; else its absolute size from the origin; else (no
        size at all) a frame around the drawing. ``width``/``height`` as written when they are
        absolute lengths (``em`` converted to px, ``%`` dropped).
        """
        width_attr = _size_attribute(self.width_text, self.width_px)
        height_attr = _size_attribute(self.height_text, self.height_px)
        if self.view_box is not None:
            return self.view_box, width_attr, height_attr
        if self.width_px and self.height_px:
            return (0.0, 0.0, self.width_px, self.height_px), width_attr, height_attr
        min_x, min_y, max_x, max_y = bounds
        pad = max_width / 2.0 + 0.05 * max(max_x - min_x, max_y - min_y, 1e-9)
        return (min_x - pad, min_y - pad, max_x - min_x + 2 * pad, max_y - min_y + 2 * pad), None, None


def _size_attribute(text: str, pixels: float | None) -> str | None:
    text = text.strip()
    if pixels is None or not text:
        return None
    if text.endswith(("em", "ex")):
        return f"{pixels:g}"
    return text


def assemble_sketch(
    raws: list[RawStroke],
    document: DocumentFrame,
    notes: Notes,
    *,
    name: str,
    canvas_size: int,
    margin: float,
    max_segment_length: float | None,
    source: str | None,
    fit: str = "content",
) -> Sketch:
    """The sketch of ``raws`` fitted into the canvas (see the module docstring and :func:`~.reader.load_sketch`).

    ``notes`` gets the warnings of fitting and gives the sketch's ``warnings``; ``name`` names the
    file in errors. Raises :class:`SVGError` (nothing drawable, absurd coordinates, too many
    segments) or :class:`ConfigError` (a ``max_segment_length`` that makes too many segments).
    """
    if not raws:
        found = notes.messages()
        detail = f" ({'; '.join(found[:3])}{'; …' if len(found) > 3 else ''})" if found else ""
        raise SVGError(f"no drawable strokes in {name}{detail}")
    coarse = [stroke_cubics(raw, None) for raw in raws]
    everything = np.concatenate(coarse)
    if not np.all(np.isfinite(everything)):
        raise SVGError(f"{name}: transformed coordinates overflow to infinity")
    largest = float(np.abs(everything).max())
    if largest > MAX_COORDINATE:
        raise SVGError(f"{name} has absurdly large coordinates (up to {largest:.3g}; the limit is {MAX_COORDINATE:.0e})")
    bounds = cubic_bounds(everything)
    widths = [raw.source_width for raw in raws if raw.source_width is not None]
    view_box, width_attr, height_attr = document.frame(bounds, max(widths, default=0.0))
    _check_frame_aspect(view_box, document, width_attr, height_attr, name)
    if fit == "viewbox":
        vx, vy, vw, vh = view_box
        frame = (vx, vy, vx + vw, vy + vh)
        mapping = fit_mapping(frame, canvas_size, 0.0, view_box, width_attr, height_attr)
        if min(bounds[0] - frame[0], bounds[1] - frame[1], frame[2] - bounds[2], frame[3] - bounds[3]) < -1e-9:
            notes.add("part of the drawing lies outside its viewBox and is off the canvas (use --fit content to fit the drawing)")
    else:
        mapping = fit_mapping(bounds, canvas_size, margin, view_box, width_attr, height_attr)
    offset = np.array([mapping.offset_x, mapping.offset_y])
    # pieces counted before any is built: a drawing over the limit is refused without the work
    counts = [stroke_piece_counts(raw, mapping.scale) for raw in raws]
    total = sum(int(count.sum()) for count in counts)
    if total > MAX_SEGMENTS:
        raise SVGError(f"{name} has {total} segments after splitting arcs (the limit is {MAX_SEGMENTS}); refused")
    stroke_ctrl = [stroke_cubics(raw, mapping.scale, count) * mapping.scale + offset for raw, count in zip(raws, counts)]
    if max_segment_length is not None:
        estimate = sum(int(pieces_for_length(ctrl, max_segment_length).sum()) for ctrl in stroke_ctrl)
        if estimate > MAX_SEGMENTS:
            raise ConfigError(
                f"max_segment_length={max_segment_length:g} px would make about {estimate} segments "
                f"(the limit is {MAX_SEGMENTS}); use a larger value"
            )
        stroke_ctrl = [subdivide_cubics(ctrl, max_segment_length) for ctrl in stroke_ctrl]
    total = sum(ctrl.shape[0] for ctrl in stroke_ctrl)
    if total > MAX_SEGMENTS:
        raise SVGError(f"{name} has {total} segments after splitting arcs (the limit is {MAX_SEGMENTS}); refused")
    point_blocks: list[np.ndarray] = []
    row_blocks: list[np.ndarray] = []
    strokes: list[Stroke] = []
    base = 0
    segment_start = 0
    for raw, ctrl in zip(raws, stroke_ctrl, strict=True):
        num_segments = ctrl.shape[0]
        points = np.concatenate([ctrl[:1, 0], ctrl[:, 1:].reshape(-1, 2)])  # (3n + 1, 2): joints once
        rows = base + 3 * np.arange(num_segments)[:, None] + np.arange(4)[None, :]
        if raw.closed:
            points = points[:-1]
            rows[-1, 3] = base
        if raw.source_width is None:
            width = FILL_OUTLINE_WIDTH_PX
            source_width = width / mapping.scale
        else:
            source_width = raw.source_width
            width = source_width * mapping.scale
        style = StrokeStyle(raw.color, float(width), float(source_width), float(raw.opacity), raw.linecap, raw.linejoin)
        strokes.append(Stroke(segment_start, num_segments, raw.closed, style, raw.element, raw.subpath, group=raw.group))
        segment_start += num_segments
        point_blocks.append(points)
        row_blocks.append(rows)
        base += points.shape[0]
    _check_values(strokes, mapping, name)
    points = torch.from_numpy(np.concatenate(point_blocks)).to(torch.float32)
    segments = torch.from_numpy(np.concatenate(row_blocks)).to(torch.long)
    if not torch.isfinite(points).all():
        raise SVGError(f"{name}: its coordinates on the canvas overflow the float range (a viewBox far smaller than the drawing?)")
    return Sketch(points, segments, strokes, canvas_size, mapping, notes.messages(), source)


def _check_frame_aspect(view_box, document: DocumentFrame, width_attr: str | None, height_attr: str | None, name: str) -> None:
    """Refuse (:class:`SVGError`) a frame longer than :data:`MAX_FRAME_ASPECT` times its width: the
    document written back (:func:`~.writer.document_geometry`) has the root's absolute width and
    height where it gives them, else the viewBox's."""
    width = document.width_px if width_attr and document.width_px else view_box[2]
    height = document.height_px if height_attr and document.height_px else view_box[3]
    what = "viewBox" if (width, height) == (view_box[2], view_box[3]) else "size"
    aspect = max(width / height, height / width) if width > 0 and height > 0 else float("inf")
    if not aspect <= MAX_FRAME_ASPECT:
        raise SVGError(
            f"{name}: its {what} {width:g} x {height:g} is {aspect:.3g} times as long as it is wide; at most "
            f"{MAX_FRAME_ASPECT:g} is accepted (MAX_FRAME_ASPECT)"
        )


def _check_values(strokes: list[Stroke], mapping, name: str) -> None:
    """Refuse (:class:`SVGError`) a sketch whose widths, opacities or mapping are not finite, once
    every unit, transform and the canvas fit are applied (each was finite where it was read)."""
    frame = [mapping.scale, mapping.offset_x, mapping.offset_y, *mapping.view_box]
    if not (np.all(np.isfinite(frame)) and mapping.scale > 0):
        raise SVGError(f"{name}: its frame on the canvas overflows the float range (an absurd viewBox or stroke width?)")
    for stroke in strokes:
        style = stroke.style
        if not (np.isfinite([style.width, style.source_width, style.opacity]).all() and 0.0 <= style.opacity <= 1.0):
            raise SVGError(f"{name}: <{stroke.element}> has a stroke width or opacity that is not a finite number once transformed")
        if style.width > MAX_COORDINATE:
            raise SVGError(
                f"{name}: <{stroke.element}> has an absurd stroke width ({style.width:.3g} canvas px; the limit is {MAX_COORDINATE:.0e})"
            )


def stroke_piece_counts(raw: RawStroke, units_to_px: float | None) -> np.ndarray:
    """``(n,)`` cubic pieces each segment of a stroke becomes (see :func:`stroke_cubics`): 1 for a
    cubic, an arc's quarter turns (``units_to_px`` None) or enough pieces for :data:`ARC_TOLERANCE_PX`."""
    counts = np.ones(len(raw.segments), np.int64)
    arc_idx = [idx for idx, segment in enumerate(raw.segments) if isinstance(segment, EllipticalArc)]
    arcs = [raw.segments[idx] for idx in arc_idx]
    if units_to_px is None:
        counts[arc_idx] = [quarter_pieces(arc.delta) for arc in arcs]
    else:
        counts[arc_idx] = arc_piece_counts(arcs, raw.matrix[:2, :2], units_to_px, ARC_TOLERANCE_PX)
    return counts


def stroke_cubics(raw: RawStroke, units_to_px: float | None, counts: np.ndarray | None = None) -> np.ndarray:
    """``(n, 4, 2)`` cubics of one stroke in root user units.

    Arcs are split into quarter turns when ``units_to_px`` is ``None`` (for the bounds), else into
    enough pieces to stay within :data:`ARC_TOLERANCE_PX` once scaled by ``units_to_px``;
    ``counts`` (:func:`stroke_piece_counts`) when already known. All arcs of the stroke are
    converted at once.
    """
    linear, shift = raw.matrix[:2, :2], raw.matrix[:2, 2]
    if counts is None:
        counts = stroke_piece_counts(raw, units_to_px)
    is_arc = np.array([isinstance(segment, EllipticalArc) for segment in raw.segments], bool)
    row_is_arc = np.repeat(is_arc, counts)  # (rows,) pieces of arcs, in segment order
    ctrl = np.empty((row_is_arc.shape[0], 4, 2))
    if not is_arc.all():
        ctrl[~row_is_arc] = np.stack([segment for segment in raw.segments if not isinstance(segment, EllipticalArc)])
    if is_arc.any():
        ctrl[row_is_arc] = arcs_to_cubics([segment for segment in raw.segments if isinstance(segment, EllipticalArc)], counts[is_arc])
    with np.errstate(all="ignore"):  # overflow is refused by the caller
        return ctrl @ linear.T + shift
