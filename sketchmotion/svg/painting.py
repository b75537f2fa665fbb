"""How a styled shape is drawn, as a pure function: as its stroke, as the outline of its fill, or not.

sketchmotion draws strokes only. A shape with a stroke is drawn as that stroke (a fill as well is
ignored); a filled shape without a stroke as an outline in its fill colour (its width is set when
the sketch is assembled: :data:`~sketchmotion.svg.assemble.FILL_OUTLINE_WIDTH_PX` canvas px), only
its subpaths that enclose an area, except white fills (backgrounds, highlights), which are skipped.
Stroke widths are scaled by the element's transform (by ``sqrt|det|``, exact for uniform scales),
except with ``vector-effect: non-scaling-stroke``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..errors import SVGError
from .assemble import FILL_OUTLINE_WIDTH_PX
from .pathdata import Subpath
from .shapes import encloses_area
from .style import Paint, parse_length, parse_opacity, parse_paint

LINECAPS = frozenset({"butt", "round", "square"})
LINEJOINS: Mapping[str, str] = {"miter": "miter", "round": "round", "bevel": "bevel", "miter-clip": "miter", "arcs": "miter"}
"""``stroke-linejoin`` values and the join drawn for each."""


@dataclass(frozen=True)
class Painting:
    """What to draw of one shape: its ``subpaths`` as strokes of one colour, opacity and width.

    ``alpha``: the paint's opacity times the ancestors' (may exceed 1 before clamping);
    ``source_width``: root user units, or None for a fill outline.
    """

    subpaths: list[Subpath]
    color: str
    alpha: float
    source_width: float | None
    linecap: str
    linejoin: str


def paint_shape(
    tag: str,
    style: Mapping[str, str],
    subpaths: list[Subpath],
    viewport: tuple[float, float],
    matrix: np.ndarray,
    opacity: float,
    resolve_url: Callable[[str], Paint | None],
    root_width_scale: Callable[[], float],
) -> tuple[Painting | None, list[str]]:
    """How the shape ``<tag>`` with computed ``style`` is drawn, and the notes it gives, in order.

    ``subpaths``: its non-empty subpaths (local user units); ``viewport``: for ``%`` widths;
    ``matrix``: ``(3, 3)`` local -> root user units; ``opacity``: the ancestors' product;
    ``resolve_url(id)``: a paint server's colour; ``root_width_scale()``: viewport px per root
    user unit (``sqrt|det|`` of the root's viewBox scale; asked for non-scaling strokes only).
    None: not drawn (hidden, no paint, transparent, degenerate transform), with the reason in the notes.
    Raises :class:`SVGError` when the transform or the stroke width overflows the float range.
    """
    notes: list[str] = []
    if style["visibility"].strip() in ("hidden", "collapse"):
        notes.append(f"skipped <{tag}> hidden by visibility:{style['visibility'].strip()}")
        return None, notes
    stroke, stroke_note = parse_paint(style["stroke"], style["color"], resolve_url)
    fill, fill_note = parse_paint(style["fill"], style["color"], resolve_url)
    diagonal_ref = math.hypot(*viewport) / math.sqrt(2.0)
    try:
        stroke_width = parse_length(style["stroke-width"], diagonal_ref)
    except ValueError:
        notes.append(f"unreadable stroke-width {style['stroke-width'][:30]!r}; used 1")
        stroke_width = 1.0
    if stroke_width < 0:
        notes.append(f"negative stroke-width {style['stroke-width'][:30]!r}; used 1")
        stroke_width = 1.0
    stroke_alpha = parse_opacity(style["stroke-opacity"], 1.0) * (stroke.alpha if stroke else 0.0)
    fill_alpha = parse_opacity(style["fill-opacity"], 1.0) * (fill.alpha if fill else 0.0)
    has_stroke = stroke is not None and stroke_width > 0
    has_fill = fill is not None and fill_alpha > 0 and tag != "line"
    with np.errstate(all="ignore"):  # an overflowing determinant is refused below, not warned about
        area_scale = abs(float(np.linalg.det(matrix[:2, :2])))
    if not area_scale > 1e-300:
        notes.append(f"skipped <{tag}> with a degenerate (zero-scale) transform")
        return None, notes
    if not math.isfinite(area_scale):
        raise SVGError("its transform scales it beyond the float range")
    if has_stroke:
        color, alpha = stroke.color, stroke_alpha * opacity
        if style["vector-effect"].strip() == "non-scaling-stroke":
            root_scale = root_width_scale()
            source_width = stroke_width / root_scale if root_scale > 0 else math.inf
        else:
            source_width = stroke_width * math.sqrt(area_scale)
        if not math.isfinite(source_width):
            raise SVGError(f"its stroke-width {style['stroke-width'][:30]!r} is too large to represent once transformed")
        linecap = style["stroke-linecap"].strip()
        linecap = linecap if linecap in LINECAPS else "butt"
        linejoin = LINEJOINS.get(style["stroke-linejoin"].strip(), "miter")
        if has_fill:
            notes.append("fill ignored: shapes with both fill and stroke are drawn as their strokes only")
        if stroke_note:
            notes.append(stroke_note)
        if style["stroke-dasharray"].strip() not in ("none", "", "0"):
            notes.append("stroke-dasharray ignored: dashed strokes are drawn solid")
    elif has_fill and any(encloses_area(sub) for sub in subpaths):
        if near_white(fill.color):
            # A white fill is a background or a highlight: as an outline it would be invisible
            # on white, yet it would count in the fitted bounds and be drawn as ink by the rasterizer.
            notes.append(f"skipped white-filled <{tag}> without stroke (a background or highlight)")
            return None, notes
        subpaths = [sub for sub in subpaths if encloses_area(sub)]
        color, alpha = fill.color, fill_alpha * opacity
        source_width = None
        linecap = linejoin = "round"
        notes.append(f"filled shape without stroke drawn as a {FILL_OUTLINE_WIDTH_PX:g} px outline in its fill colour")
        if fill_note:
            notes.append(fill_note)
    else:
        notes.append(f"skipped <{tag}> with neither stroke nor fill")
        return None, notes
    if alpha <= 0:
        notes.append(f"skipped fully transparent <{tag}>")
        return None, notes
    if any(style[name].strip() != "none" for name in ("marker-start", "marker-mid", "marker-end")):
        notes.append("markers are not drawn")
    return Painting(subpaths, color, alpha, source_width, linecap, linejoin), notes


def near_white(color: str) -> bool:
    """``#rrggbb`` with every channel at least 240 of 255."""
    return all(int(color[k : k + 2], 16) >= 240 for k in (1, 3, 5))
