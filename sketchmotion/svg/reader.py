"""Reading any real-world SVG into a :class:`~sketchmotion.svg.sketch.Sketch` of cubic Bézier strokes.

What is read: ``<path>`` (every command, several subpaths: one stroke each), ``<line>``,
``<polyline>``, ``<polygon>``, ``<rect>`` (rounded too), ``<circle>``, ``<ellipse>``, inside nested
``<g>``/``<a>``/``<svg>``/``<switch>`` with their transforms flattened, and ``<use>`` of any of
these (``<symbol>`` included). Styles come from presentation attributes, ``style="…"`` and
``<style>`` CSS, inherited as in SVG (see :mod:`sketchmotion.svg.style`).

How it becomes a sketch:

* every segment becomes cubic: lines and quadratics exactly, elliptical arcs in pieces of at most
  90° and enough of them to stay within :data:`ARC_TOLERANCE_PX` of the true arc on the canvas;
* consecutive segments of a stroke share their joint (ONE point index); a closed subpath's last
  segment ends on its first point's index;
* the drawing's tight bounds are fitted into the square canvas with
  :func:`~sketchmotion.svg.sketch.fit_mapping` (aspect kept, centred, ``margin``); the mapping
  keeps the source viewBox and size so results can be written back in the file's coordinates;
* stroke widths are scaled by the element's transform (by ``sqrt|det|``, exact for uniform
  scales): ``style.source_width`` in root user units, ``style.width`` in canvas px;
* a filled shape without a stroke is drawn as an outline in its fill colour, of width
  :data:`FILL_OUTLINE_WIDTH_PX` canvas px (the fill itself is never drawn: strokes only), except
  white fills (backgrounds, highlights), which are skipped; a shape with both keeps its stroke.

What is skipped, with a warning in ``Sketch.warnings``: ``display:none``, ``visibility:hidden``,
``<defs>``/``<symbol>`` content not drawn through ``<use>``, ``<text>``, ``<image>``,
``<foreignObject>``, ``<clipPath>``, ``<mask>``, ``<marker>``, ``<pattern>``; clip paths, masks,
filters, markers and dashes are ignored (the strokes are drawn plain).

Objects: every stroke records in ``Stroke.group`` the object the document's structure gives it:
the outermost ``<g>`` (or element directly under the root ``<svg>``) among the stroke element's
ancestors, the element itself included, that has an ``id`` (else an ``inkscape:label``), named by
it; without one, the top-level element the stroke is drawn under, named by its id or
``"element-N"`` (N its position among the root's children, from 1). What a ``<use>`` draws belongs
to the ``<use>``'s object, whatever ids the referenced content has. ``load_sketch(objects=...)``
(default ``"none"``: one object) decides whether these become the sketch's objects
(:mod:`sketchmotion.svg.objects`).

Bad input raises :class:`~sketchmotion.errors.SVGError` with a one-line message.

This module is the entry point (options, file size, parsing); :mod:`.walker` walks the tree
(``<use>``, nested viewports, styles) and enforces the limits (re-exported here); each shape's
geometry comes from :mod:`.shapes`, how it is painted from :mod:`.painting`, and the raw strokes
become the sketch in :mod:`.assemble`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError, SVGError
from .. import names as _names
from .assemble import ARC_TOLERANCE_PX, FILL_OUTLINE_WIDTH_PX, MAX_COORDINATE, assemble_sketch
from .document import MAX_FILE_BYTES, parse_svg_root, read_svg_bytes
from .shapes import MAX_SEGMENTS, viewbox_transform
from .sketch import Sketch
from .walker import (  # the walk over the tree and its limits live in .walker; re-exported here
    DEFAULT_VIEWPORT,
    INKSCAPE_LABEL,
    MAX_DEPTH,
    MAX_ELEMENT_VISITS,
    MAX_STYLE_WORK,
    XLINK_HREF,
    _CONTAINERS_NOT_DRAWN,
    _GROUPS,
    _LEAVES_NOT_DRAWN,
    _SILENT,
    _compose,
    _Context,
    _DocumentReader,
    _href,
    _label,
    _local_reference,
    _object_name,
    _opacity,
)

__all__ = [
    "ARC_TOLERANCE_PX",
    "DEFAULT_VIEWPORT",
    "FILL_OUTLINE_WIDTH_PX",
    "FITS",
    "MAX_COORDINATE",
    "MAX_DEPTH",
    "MAX_ELEMENT_VISITS",
    "MAX_SEGMENTS",
    "MAX_STYLE_WORK",
    "load_sketch",
    "sketch_from_svg",
    "viewbox_transform",
]


# ------------------------------------------------------------------------------------------ API
FITS = _names.FITS
"""How a drawing is placed in the square canvas (see :func:`load_sketch`)."""


def load_sketch(
    path: str | os.PathLike,
    canvas_size: int = 256,
    max_segment_length: float | None = None,
    margin: float = 0.05,
    fit: str = "content",
    objects: str | os.PathLike = "none",
) -> Sketch:
    """Read an SVG file (or gzipped ``.svgz``) into a :class:`Sketch` fitted into the canvas.

    Args:
        path: the SVG file.
        canvas_size: side of the square canvas, px.
        max_segment_length: optional, canvas px: cubics longer than this (arc length) are split
            by de Casteljau (the shape is unchanged; more control points to deform).
        margin: free border on the longer side of the drawing, as a fraction of the canvas
            (``fit="content"`` only).
        fit: ``"content"`` fits the drawing's tight bounds into the canvas (with ``margin``);
            ``"viewbox"`` fits the document's own frame (its viewBox, else its width × height from
            the origin) as a browser shows it, so stroke widths and the framing keep their
            proportions to the page (LiveSketch's sketches are drawn on a 256 viewBox for this).
        objects: how strokes are grouped into objects (``Stroke.object_id``), see
            :func:`~sketchmotion.svg.objects.assign_objects`: ``"none"`` (one object, the default),
            ``"groups"`` (the document's groups, see the module docstring), ``"auto"`` (strokes that
            touch) or the path of an objects JSON file. ``Stroke.group`` is recorded in every mode.

    Returns:
        The sketch: ``points (P, 2)`` float32 canvas px, ``segments (S, 4)`` long with shared
        joints, one :class:`Stroke` per subpath in painting order, ``mapping`` back to the
        file's coordinates and the loading ``warnings``.

    Raises:
        SVGError: missing/unreadable/empty/binary file, not XML, not SVG, an entity-expansion
            bomb, nothing drawable, NaN/inf coordinates or an absurd size.
        ConfigError: an option out of range.
        InputError: a bad ``objects`` mode or objects file.
    """
    data = read_svg_bytes(path)
    sketch = sketch_from_svg(data, canvas_size, max_segment_length, margin, source=str(path), fit=fit)
    if objects == "none":
        return sketch
    from .objects import assign_objects

    return assign_objects(sketch, objects)


def sketch_from_svg(
    svg: str | bytes,
    canvas_size: int = 256,
    max_segment_length: float | None = None,
    margin: float = 0.05,
    source: str | None = None,
    fit: str = "content",
) -> Sketch:
    """Like :func:`load_sketch` for SVG text or bytes already in memory. ``source`` names it in messages."""
    _check_options(canvas_size, max_segment_length, margin)
    if fit not in FITS:
        raise ConfigError(f"fit must be one of {', '.join(FITS)}, got {fit!r}")
    name = Path(source).name if source else "the SVG"
    data = svg.encode("utf-8") if isinstance(svg, str) else bytes(svg)
    if len(data) > MAX_FILE_BYTES:
        raise SVGError(f"{name} is too large ({len(data) / 2**20:.0f} MB; the limit is {MAX_FILE_BYTES // 2**20} MB)")
    root = parse_svg_root(data, name)
    reader = _DocumentReader(root, name)
    reader.read()
    return assemble_sketch(
        reader.raws, reader.document_frame(), reader.notes, name=name, canvas_size=int(canvas_size), margin=margin,
        max_segment_length=max_segment_length, source=source, fit=fit,
    )


# ------------------------------------------------------------------------------------------ file checks
def _check_options(canvas_size: int, max_segment_length: float | None, margin: float) -> None:
    if isinstance(canvas_size, bool) or not isinstance(canvas_size, (int, np.integer)) or not 8 <= int(canvas_size) <= 16384:
        raise ConfigError(f"canvas_size must be an integer from 8 to 16384 px, got {canvas_size!r}")
    if max_segment_length is not None and not (math.isfinite(max_segment_length) and max_segment_length > 0):
        raise ConfigError(f"max_segment_length must be a positive number of canvas px, got {max_segment_length!r}")
    if not (0.0 <= margin < 0.5):
        raise ConfigError(f"margin must be in [0, 0.5), got {margin!r}")
