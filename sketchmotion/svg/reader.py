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

Bad input raises :class:`~sketchmotion.errors.SVGError` with a one-line message.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
from xml.etree.ElementTree import Element

import numpy as np
import torch

from ..errors import ConfigError, SVGError
from .curves import EllipticalArc, cubic_bounds, line_to_cubic, pieces_for_length, subdivide_cubics
from .document import MAX_FILE_BYTES, parse_svg_root, read_svg_bytes, split_tag
from .pathdata import PathDataError, Primitive, Subpath, parse_path_data, parse_points
from .sketch import Sketch, Stroke, StrokeStyle, fit_mapping
from .style import (
    Paint,
    StyleSheet,
    cascade,
    is_absolute_length,
    parse_color,
    parse_declarations,
    parse_length,
    parse_number_list,
    parse_paint,
    root_style,
)

XLINK_HREF = "{http://www.w3.org/1999/xlink}href"

MAX_SEGMENTS = 200_000
"""More cubic segments than this (after arc splitting and subdivision) are refused."""
MAX_COORDINATE = 1e9
"""Source coordinates beyond this magnitude (after transforms) are refused as absurd."""
MAX_DEPTH = 200
"""Element nesting (``<use>`` included) deeper than this is refused."""
MAX_ELEMENT_VISITS = 1_000_000
"""Element visits (``<use>`` instances count again) beyond this are refused (``<use>`` bombs)."""
ARC_TOLERANCE_PX = 0.02
"""Largest distance (canvas px) between an arc and its cubic pieces."""
FILL_OUTLINE_WIDTH_PX = 1.0
"""Stroke width (canvas px) of the outline drawn for a filled shape that has no stroke."""
DEFAULT_VIEWPORT = (300.0, 150.0)
"""Viewport (px) a browser gives an SVG with neither viewBox nor size; used for ``%`` lengths only."""

_GROUPS = {"g", "a"}
_SHAPES = {"path", "line", "polyline", "polygon", "rect", "circle", "ellipse"}
# Not drawn and nothing to report: metadata, paint servers, animation elements, ...
_SILENT = {
    "title", "desc", "metadata", "style", "script", "linearGradient", "radialGradient", "filter", "font",
    "font-face", "color-profile", "view", "cursor", "animate", "animateTransform", "animateMotion", "set", "discard",
}
_CONTAINERS_NOT_DRAWN = {
    "defs": "drawn only through <use>",
    "symbol": "drawn only through <use>",
    "clipPath": "clip paths are not drawn (clipping is ignored)",
    "mask": "masks are not drawn (masking is ignored)",
    "marker": "markers are not drawn",
    "pattern": "patterns are not drawn",
}
_LEAVES_NOT_DRAWN = {
    "text": "text is not converted to strokes (convert text to paths to keep it)",
    "image": "raster images are not strokes",
    "foreignObject": "foreign content is not SVG graphics",
}
_LINECAPS = {"butt", "round", "square"}
_LINEJOINS = {"miter": "miter", "round": "round", "bevel": "bevel", "miter-clip": "miter", "arcs": "miter"}
_NUMBER_TEXT_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_NON_FINITE_WORD_RE = re.compile(r"\b(nan|inf|infinity)\b", re.IGNORECASE)


# ------------------------------------------------------------------------------------------ API
FITS = ("content", "viewbox")
"""How a drawing is placed in the square canvas (see :func:`load_sketch`)."""


def load_sketch(
    path: str | os.PathLike,
    canvas_size: int = 256,
    max_segment_length: float | None = None,
    margin: float = 0.05,
    fit: str = "content",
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

    Returns:
        The sketch: ``points (P, 2)`` float32 canvas px, ``segments (S, 4)`` long with shared
        joints, one :class:`Stroke` per subpath in painting order, ``mapping`` back to the
        file's coordinates and the loading ``warnings``.

    Raises:
        SVGError: missing/unreadable/empty/binary file, not XML, not SVG, an entity-expansion
            bomb, nothing drawable, NaN/inf coordinates or an absurd size.
        ConfigError: an option out of range.
    """
    data = read_svg_bytes(path)
    return sketch_from_svg(data, canvas_size, max_segment_length, margin, source=str(path), fit=fit)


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
    return reader.build(int(canvas_size), margin, max_segment_length, source, fit)


# ------------------------------------------------------------------------------------------ file checks
def _check_options(canvas_size: int, max_segment_length: float | None, margin: float) -> None:
    if isinstance(canvas_size, bool) or not isinstance(canvas_size, (int, np.integer)) or not 8 <= int(canvas_size) <= 16384:
        raise ConfigError(f"canvas_size must be an integer from 8 to 16384 px, got {canvas_size!r}")
    if max_segment_length is not None and not (math.isfinite(max_segment_length) and max_segment_length > 0):
        raise ConfigError(f"max_segment_length must be a positive number of canvas px, got {max_segment_length!r}")
    if not (0.0 <= margin < 0.5):
        raise ConfigError(f"margin must be in [0, 0.5), got {margin!r}")


# ------------------------------------------------------------------------------------------ affine helpers
def _translate(tx: float, ty: float) -> np.ndarray:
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


def _check_finite_text(text: str, what: str) -> None:
    if _NON_FINITE_WORD_RE.search(text):
        raise SVGError(f"{what} contains NaN or infinite numbers")
    for number in _NUMBER_TEXT_RE.findall(text):
        if not math.isfinite(float(number)):
            raise SVGError(f"{what} has a number too large to represent ({number})")


# ------------------------------------------------------------------------------------------ the reader
@dataclass
class _Context:
    matrix: np.ndarray  # (3, 3) element user space -> root user space
    style: dict[str, str]  # computed style of the parent
    opacity: float  # product of the ancestors' opacity
    viewport: tuple[float, float]  # nearest viewport size in user units (for % lengths)
    depth: int
    use_chain: tuple[int, ...]  # elements being instanced by <use>, to break cycles


@dataclass
class _RawStroke:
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


class _DocumentReader:
    """Walks one parsed document and gathers :class:`_RawStroke` records, then builds the sketch."""

    def __init__(self, root: Element, name: str) -> None:
        self.root = root
        self.name = name
        self.namespace = split_tag(root.tag)[0]
        self.notes: dict[str, int] = {}
        self.raws: list[_RawStroke] = []
        self.visits = 0
        self.segment_count = 0
        self.parents: dict[Element, Element] = {}
        self.ids: dict[str, Element] = {}
        self.referenced: set[str] = set()
        self.sheet = StyleSheet()
        for parent in root.iter():
            for child in parent:
                self.parents[child] = parent
            ident = parent.get("id")
            if ident and ident not in self.ids:
                self.ids[ident] = parent
            local = self.local(parent)
            if local == "use":
                href = parent.get("href") or parent.get(XLINK_HREF) or ""
                if href.startswith("#"):
                    self.referenced.add(href[1:])
            elif local == "style" and (parent.get("type") or "text/css").lower() == "text/css":
                self.sheet.add("".join(parent.itertext()))
        for selector in dict.fromkeys(self.sheet.unsupported):
            self.note(f"CSS rule {selector[:60]!r} is not supported and was ignored")
        self.view_box: tuple[float, float, float, float] | None = None
        self.width_px: float | None = None
        self.height_px: float | None = None

    # ---------------------------------------------------------------- small helpers
    def note(self, message: str) -> None:
        self.notes[message] = self.notes.get(message, 0) + 1

    def warnings(self) -> list[str]:
        return [message if count == 1 else f"{message} (x{count})" for message, count in self.notes.items()]

    def local(self, element: Element) -> str | None:
        """The element's SVG tag name, or ``None`` for foreign-namespace elements, comments, ..."""
        namespace, local = split_tag(element.tag)
        if namespace == "#" or namespace != self.namespace:
            return None
        return local

    def ancestors(self, element: Element) -> list[Element]:
        chain = []
        node = self.parents.get(element)
        while node is not None:
            chain.append(node)
            node = self.parents.get(node)
        return chain[::-1]

    def computed_style(self, element: Element, parent_style: dict[str, str]) -> dict[str, str]:
        declarations = self.sheet.matching(element, self.ancestors(element), lambda e: self.local(e) or "") if self.sheet.rules else []
        return cascade(element, parent_style, declarations)

    def transform(self, element: Element) -> np.ndarray:
        text = element.get("transform")
        if not text or not text.strip():
            return np.eye(3)
        _check_finite_text(text, f"the transform of <{self.local(element)}>")
        from svgpathtools import parse_transform

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            matrix = parse_transform(text)
        for warning in caught:
            self.note(f"ignored part of a transform: {str(warning.message)[:80]}")
        return np.asarray(matrix, dtype=float)

    def length(self, element: Element, attribute: str, reference: float, default: float = 0.0) -> float:
        text = element.get(attribute)
        if text is None or not text.strip() or text.strip() == "auto":
            return default
        try:
            return parse_length(text, reference)
        except ValueError:
            self.note(f"unreadable {attribute}={text.strip()[:30]!r} on <{self.local(element)}>; used {default:g}")
            return default

    def paint_server(self, ident: str) -> Paint | None:
        """A representative colour of a gradient: its first stop (following ``href`` chains)."""
        seen = set()
        element = self.ids.get(ident)
        while element is not None and id(element) not in seen:
            seen.add(id(element))
            stops = [child for child in element if self.local(child) == "stop"]
            if stops:
                stop = stops[0]
                declared = dict((name, value) for name, value, _ in parse_declarations(stop.get("style") or ""))
                color = declared.get("stop-color", stop.get("stop-color", "black"))
                opacity = declared.get("stop-opacity", stop.get("stop-opacity", "1"))
                try:
                    paint = parse_color(color)
                    return Paint(paint.color, paint.alpha * _clamp01(float(opacity)))
                except ValueError:
                    return None
            href = element.get("href") or element.get(XLINK_HREF) or ""
            element = self.ids.get(href[1:]) if href.startswith("#") else None
        return None

    # ---------------------------------------------------------------- traversal
    def read(self) -> None:
        root = self.root
        view_box = self.parse_view_box(root)
        width_text, height_text = root.get("width"), root.get("height")
        if is_absolute_length(width_text) or (width_text or "").strip().endswith(("em", "ex")):
            self.width_px = self.length(root, "width", 0.0) or None
        if is_absolute_length(height_text) or (height_text or "").strip().endswith(("em", "ex")):
            self.height_px = self.length(root, "height", 0.0) or None
        self.view_box = view_box
        if view_box is not None:
            viewport = (view_box[2], view_box[3])
            par = (root.get("preserveAspectRatio") or "").strip()
            if par and par not in ("xMidYMid", "xMidYMid meet") and self.width_px and self.height_px:
                if abs(self.width_px / self.height_px - view_box[2] / view_box[3]) > 1e-6:
                    self.note(f"preserveAspectRatio={par!r} of the root is not kept when writing back")
        else:
            viewport = (self.width_px or DEFAULT_VIEWPORT[0], self.height_px or DEFAULT_VIEWPORT[1])
        self.check_expanded_size()
        style = self.computed_style(root, root_style())
        if style["display"] == "none":
            self.note("the root <svg> has display:none")
            return
        context = _Context(self.transform(root), style, _opacity(style), viewport, 0, ())
        self.note_ignored_effects(root, style)
        for child in root:
            self.visit(child, context)

    def check_expanded_size(self) -> None:
        """Refuse, before drawing anything, documents whose ``<use>`` expansion is absurd or too deep.

        Each element counts once per time it would be drawn (a ``<use>`` adds its target's count),
        so exponential ``<use>`` bombs are caught at once instead of after a million visits.
        """
        memo: dict[int, int] = {}
        active: set[int] = set()

        def expanded(element: Element, depth: int) -> int:
            if depth > MAX_DEPTH:
                raise SVGError(f"{self.name} nests elements more than {MAX_DEPTH} deep; refused")
            key = id(element)
            if key in memo:
                return memo[key]
            if key in active:  # a <use> cycle: skipped (with a warning) while drawing
                return 0
            active.add(key)
            total = 1 + sum(expanded(child, depth + 1) for child in element)
            if self.local(element) == "use":
                href = element.get("href") or element.get(XLINK_HREF) or ""
                target = self.ids.get(href[1:]) if href.startswith("#") else None
                if target is not None:
                    total += expanded(target, depth + 1)
            active.discard(key)
            if total > MAX_ELEMENT_VISITS:
                raise SVGError(f"{self.name} expands to more than {MAX_ELEMENT_VISITS} elements (a <use> bomb?); refused")
            memo[key] = total
            return total

        try:
            expanded(self.root, 0)
        except RecursionError:
            raise SVGError(f"{self.name} nests elements too deeply to read") from None

    def parse_view_box(self, element: Element) -> tuple[float, float, float, float] | None:
        text = element.get("viewBox")
        if text is None or not text.strip():
            return None
        _check_finite_text(text, "the viewBox")
        try:
            values = parse_number_list(text)
        except ValueError:
            values = []
        if len(values) != 4 or values[2] <= 0 or values[3] <= 0:
            self.note(f"ignored an invalid viewBox {text.strip()[:40]!r}")
            return None
        return tuple(values)  # type: ignore[return-value]

    def visit(self, element: Element, context: _Context) -> None:
        self.visits += 1
        if self.visits > MAX_ELEMENT_VISITS:
            raise SVGError(f"{self.name} has more than {MAX_ELEMENT_VISITS} elements to draw (a <use> bomb?); refused")
        if context.depth >= MAX_DEPTH:
            raise SVGError(f"{self.name} nests elements more than {MAX_DEPTH} deep; refused")
        tag = self.local(element)
        if tag is None or tag in _SILENT:
            return
        if tag in _CONTAINERS_NOT_DRAWN:
            self.note_container(element, tag)
            return
        if tag in _LEAVES_NOT_DRAWN:
            self.note(f"skipped <{tag}>: {_LEAVES_NOT_DRAWN[tag]}")
            return
        style = self.computed_style(element, context.style)
        if style["display"].strip() == "none":
            self.note(f"skipped <{tag}> hidden by display:none")
            return
        self.note_ignored_effects(element, style)
        matrix = context.matrix @ self.transform(element)
        inner = _Context(matrix, style, context.opacity * _opacity(style), context.viewport, context.depth + 1, context.use_chain)
        if tag in _GROUPS:
            for child in element:
                self.visit(child, inner)
        elif tag == "switch":
            for child in element:
                child_tag = self.local(child)
                if child_tag is None or child.get("requiredExtensions") is not None or child_tag == "foreignObject":
                    continue
                self.visit(child, inner)
                break
        elif tag == "svg":
            self.visit_nested_svg(element, inner)
        elif tag == "use":
            self.visit_use(element, inner)
        elif tag in _SHAPES:
            self.draw_shape(element, tag, inner)
        else:
            self.note(f"ignored unknown element <{tag}>")

    def note_container(self, element: Element, tag: str) -> None:
        """Warn about a container that is not drawn when it holds shapes no ``<use>`` draws."""
        shapes, referenced = 0, False
        stack = [element]
        while stack:
            node = stack.pop()
            if node.get("id") in self.referenced:
                referenced = True
                break
            local = self.local(node)
            if node is not element and local in _CONTAINERS_NOT_DRAWN and tag == "defs":
                continue  # a clip path inside <defs> is reported where it is used
            if local in _SHAPES or local == "use":
                shapes += 1
            stack.extend(list(node))
        if shapes and not referenced:
            self.note(f"skipped <{tag}> content: {_CONTAINERS_NOT_DRAWN[tag]}")

    def note_ignored_effects(self, element: Element, style: dict[str, str]) -> None:
        declared = {name for name, _, _ in parse_declarations(element.get("style") or "")}
        for effect, message in (
            ("clip-path", "clip-path ignored: strokes are not clipped"),
            ("mask", "mask ignored: strokes are not masked"),
            ("filter", "filter ignored: strokes are drawn without filter effects"),
        ):
            value = element.get(effect)
            if (value and value.strip() != "none") or effect in declared:
                self.note(message)

    def visit_nested_svg(self, element: Element, context: _Context) -> None:
        parent_w, parent_h = context.viewport
        x = self.length(element, "x", parent_w)
        y = self.length(element, "y", parent_h)
        width = self.length(element, "width", parent_w, parent_w)
        height = self.length(element, "height", parent_h, parent_h)
        if width <= 0 or height <= 0:
            self.note("skipped a nested <svg> of zero size")
            return
        matrix = context.matrix @ _translate(x, y)
        view_box = self.parse_view_box(element)
        viewport = (width, height)
        if view_box is not None:
            matrix = matrix @ viewbox_transform(view_box, width, height, element.get("preserveAspectRatio"))
            viewport = (view_box[2], view_box[3])
        inner = _Context(matrix, context.style, context.opacity, viewport, context.depth, context.use_chain)
        for child in element:
            self.visit(child, inner)

    def visit_use(self, element: Element, context: _Context) -> None:
        href = (element.get("href") or element.get(XLINK_HREF) or "").strip()
        if not href:
            self.note("skipped a <use> without href")
            return
        if not href.startswith("#"):
            self.note(f"skipped <use> of an external reference {href[:60]!r}")
            return
        target = self.ids.get(href[1:])
        if target is None:
            self.note(f"skipped <use> of {href[:60]!r}, which does not exist")
            return
        if id(target) in context.use_chain or target is element or target in self.ancestors(element):
            self.note(f"skipped <use> of {href[:60]!r}, which contains the <use> itself")
            return
        width_ref, height_ref = context.viewport
        x = self.length(element, "x", width_ref)
        y = self.length(element, "y", height_ref)
        matrix = context.matrix @ _translate(x, y)
        chain = context.use_chain + (id(target),)
        target_tag = self.local(target)
        if target_tag == "symbol":
            style = self.computed_style(target, context.style)
            if style["display"].strip() == "none":
                self.note("skipped <symbol> hidden by display:none")
                return
            width = self.length(element, "width", width_ref, width_ref)
            height = self.length(element, "height", height_ref, height_ref)
            view_box = self.parse_view_box(target)
            viewport = context.viewport
            if view_box is not None and width > 0 and height > 0:
                matrix = matrix @ viewbox_transform(view_box, width, height, target.get("preserveAspectRatio"))
                viewport = (view_box[2], view_box[3])
            matrix = matrix @ self.transform(target)
            inner = _Context(matrix, style, context.opacity * _opacity(style), viewport, context.depth + 1, chain)
            for child in target:
                self.visit(child, inner)
            return
        self.visit(target, _Context(matrix, context.style, context.opacity, context.viewport, context.depth + 1, chain))

    # ---------------------------------------------------------------- shapes
    def shape_subpaths(self, element: Element, tag: str, viewport: tuple[float, float]) -> list[Subpath]:
        """Geometry of one shape in its own user units (no transform applied yet)."""
        width_ref, height_ref = viewport
        diagonal_ref = math.hypot(width_ref, height_ref) / math.sqrt(2.0)
        label = _label(element, tag)
        if tag == "path":
            data = element.get("d") or ""
            remaining = MAX_SEGMENTS - self.segment_count
            try:
                return parse_path_data(data, max_segments=remaining)
            except PathDataError as exc:
                self.note(f"<{label}>: bad path data ({exc}); drawn up to the error")
                return exc.subpaths
            except SVGError as exc:
                raise SVGError(f"{self.name}: <{label}>: {exc}") from None
        if tag == "line":
            for attribute in ("x1", "y1", "x2", "y2"):
                _check_finite_text(element.get(attribute) or "", f"<{label}> {attribute}")
            start = np.array([self.length(element, "x1", width_ref), self.length(element, "y1", height_ref)])
            end = np.array([self.length(element, "x2", width_ref), self.length(element, "y2", height_ref)])
            return [Subpath(start, [line_to_cubic(start, end)], False)]
        if tag in ("polyline", "polygon"):
            try:
                points = parse_points(element.get("points") or "")
            except SVGError as exc:
                raise SVGError(f"{self.name}: <{label}>: {exc}") from None
            if points.shape[0] > MAX_SEGMENTS - self.segment_count + 1:
                raise SVGError(f"{self.name} has more than {MAX_SEGMENTS} segments; refused")
            if points.shape[0] < 2:
                if points.shape[0] == 1 or (element.get("points") or "").strip():
                    self.note(f"skipped <{tag}> with fewer than two points")
                return []
            segments: list[Primitive] = [line_to_cubic(points[k], points[k + 1]) for k in range(points.shape[0] - 1)]
            closed = tag == "polygon"
            if closed and not np.array_equal(points[-1], points[0]):
                segments.append(line_to_cubic(points[-1], points[0]))
            return [Subpath(points[0].copy(), segments, closed)]
        for attribute in ("x", "y", "width", "height", "rx", "ry", "r", "cx", "cy"):
            _check_finite_text(element.get(attribute) or "", f"<{label}> {attribute}")
        if tag == "rect":
            x = self.length(element, "x", width_ref)
            y = self.length(element, "y", height_ref)
            width = self.length(element, "width", width_ref)
            height = self.length(element, "height", height_ref)
            if width <= 0 or height <= 0:
                self.note("skipped <rect> of zero width or height")
                return []
            rx = self.length(element, "rx", width_ref, -1.0)
            ry = self.length(element, "ry", height_ref, -1.0)
            if rx < 0 and ry < 0:
                rx = ry = 0.0
            elif rx < 0:
                rx = ry
            elif ry < 0:
                ry = rx
            return [_rect_subpath(x, y, width, height, min(rx, width / 2.0), min(ry, height / 2.0))]
        if tag == "circle":
            radius = self.length(element, "r", diagonal_ref)
            center = (self.length(element, "cx", width_ref), self.length(element, "cy", height_ref))
            if radius <= 0:
                self.note("skipped <circle> of zero radius")
                return []
            return [_ellipse_subpath(center, radius, radius)]
        if tag == "ellipse":
            rx = self.length(element, "rx", width_ref, -1.0)
            ry = self.length(element, "ry", height_ref, -1.0)
            rx, ry = (ry if rx < 0 else rx), (rx if ry < 0 else ry)
            center = (self.length(element, "cx", width_ref), self.length(element, "cy", height_ref))
            if rx <= 0 or ry <= 0:
                self.note("skipped <ellipse> of zero radius")
                return []
            return [_ellipse_subpath(center, rx, ry)]
        return []

    def draw_shape(self, element: Element, tag: str, context: _Context) -> None:
        style = context.style
        subpaths = [sub for sub in self.shape_subpaths(element, tag, context.viewport) if sub.segments]
        if not subpaths:
            return
        if style["visibility"].strip() in ("hidden", "collapse"):
            self.note(f"skipped <{tag}> hidden by visibility:{style['visibility'].strip()}")
            return
        stroke, stroke_note = parse_paint(style["stroke"], style["color"], self.paint_server)
        fill, fill_note = parse_paint(style["fill"], style["color"], self.paint_server)
        diagonal_ref = math.hypot(*context.viewport) / math.sqrt(2.0)
        try:
            stroke_width = parse_length(style["stroke-width"], diagonal_ref)
        except ValueError:
            self.note(f"unreadable stroke-width {style['stroke-width'][:30]!r}; used 1")
            stroke_width = 1.0
        if stroke_width < 0:
            self.note(f"negative stroke-width {style['stroke-width'][:30]!r}; used 1")
            stroke_width = 1.0
        stroke_alpha = _number(style["stroke-opacity"], 1.0) * (stroke.alpha if stroke else 0.0)
        fill_alpha = _number(style["fill-opacity"], 1.0) * (fill.alpha if fill else 0.0)
        has_stroke = stroke is not None and stroke_width > 0
        has_fill = fill is not None and fill_alpha > 0 and tag != "line"
        linear = context.matrix[:2, :2]
        area_scale = abs(float(np.linalg.det(linear)))
        if not area_scale > 1e-300:
            self.note(f"skipped <{tag}> with a degenerate (zero-scale) transform")
            return
        if has_stroke:
            color, alpha = stroke.color, stroke_alpha * context.opacity
            if style["vector-effect"].strip() == "non-scaling-stroke":
                source_width = stroke_width / math.sqrt(abs(float(np.linalg.det(self._root_viewport_scale()))))
            else:
                source_width = stroke_width * math.sqrt(area_scale)
            linecap = style["stroke-linecap"].strip()
            linecap = linecap if linecap in _LINECAPS else "butt"
            linejoin = _LINEJOINS.get(style["stroke-linejoin"].strip(), "miter")
            if has_fill:
                self.note("fill ignored: shapes with both fill and stroke are drawn as their strokes only")
            if stroke_note:
                self.note(stroke_note)
            if style["stroke-dasharray"].strip() not in ("none", "", "0"):
                self.note("stroke-dasharray ignored: dashed strokes are drawn solid")
        elif has_fill and any(_encloses_area(sub) for sub in subpaths):
            if _near_white(fill.color):
                # A white fill is a background or a highlight: as an outline it would be invisible
                # on white, yet it would count in the fitted bounds and be drawn as ink by the rasterizer.
                self.note(f"skipped white-filled <{tag}> without stroke (a background or highlight)")
                return
            subpaths = [sub for sub in subpaths if _encloses_area(sub)]
            color, alpha = fill.color, fill_alpha * context.opacity
            source_width = None
            linecap = linejoin = "round"
            self.note(f"filled shape without stroke drawn as a {FILL_OUTLINE_WIDTH_PX:g} px outline in its fill colour")
            if fill_note:
                self.note(fill_note)
        else:
            self.note(f"skipped <{tag}> with neither stroke nor fill")
            return
        if alpha <= 0:
            self.note(f"skipped fully transparent <{tag}>")
            return
        if any(style[name].strip() != "none" for name in ("marker-start", "marker-mid", "marker-end")):
            self.note("markers are not drawn")
        label = _label(element, tag)
        for subpath_idx, subpath in enumerate(subpaths):
            self.segment_count += len(subpath.segments)
            if self.segment_count > MAX_SEGMENTS:
                raise SVGError(f"{self.name} has more than {MAX_SEGMENTS} segments; refused")
            self.raws.append(
                _RawStroke(
                    subpath.segments, context.matrix, subpath.closed, color, min(alpha, 1.0), source_width,
                    linecap, linejoin, label, subpath_idx,
                )
            )

    def _root_viewport_scale(self) -> np.ndarray:
        if self.view_box is not None and self.width_px and self.height_px:
            return viewbox_transform(self.view_box, self.width_px, self.height_px, self.root.get("preserveAspectRatio"))[:2, :2]
        return np.eye(2)

    # ---------------------------------------------------------------- building the sketch
    def build(self, canvas_size: int, margin: float, max_segment_length: float | None, source: str | None, fit: str = "content") -> Sketch:
        if not self.raws:
            notes = self.warnings()
            detail = f" ({'; '.join(notes[:3])}{'; …' if len(notes) > 3 else ''})" if notes else ""
            raise SVGError(f"no drawable strokes in {self.name}{detail}")
        coarse = [_stroke_cubics(raw, None) for raw in self.raws]
        everything = np.concatenate(coarse)
        if not np.all(np.isfinite(everything)):
            raise SVGError(f"{self.name}: transformed coordinates overflow to infinity")
        largest = float(np.abs(everything).max())
        if largest > MAX_COORDINATE:
            raise SVGError(f"{self.name} has absurdly large coordinates (up to {largest:.3g}; the limit is {MAX_COORDINATE:.0e})")
        bounds = cubic_bounds(everything)
        widths = [raw.source_width for raw in self.raws if raw.source_width is not None]
        view_box, width_attr, height_attr = self.document_frame(bounds, max(widths, default=0.0))
        if fit == "viewbox":
            vx, vy, vw, vh = view_box
            frame = (vx, vy, vx + vw, vy + vh)
            mapping = fit_mapping(frame, canvas_size, 0.0, view_box, width_attr, height_attr)
            if min(bounds[0] - frame[0], bounds[1] - frame[1], frame[2] - bounds[2], frame[3] - bounds[3]) < -1e-9:
                self.note("part of the drawing lies outside its viewBox and is off the canvas (use --fit content to fit the drawing)")
        else:
            mapping = fit_mapping(bounds, canvas_size, margin, view_box, width_attr, height_attr)
        offset = np.array([mapping.offset_x, mapping.offset_y])
        stroke_ctrl = [_stroke_cubics(raw, mapping.scale) * mapping.scale + offset for raw in self.raws]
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
            raise SVGError(f"{self.name} has {total} segments after splitting arcs (the limit is {MAX_SEGMENTS}); refused")
        point_blocks: list[np.ndarray] = []
        row_blocks: list[np.ndarray] = []
        strokes: list[Stroke] = []
        base = 0
        segment_start = 0
        for raw, ctrl in zip(self.raws, stroke_ctrl, strict=True):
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
            strokes.append(Stroke(segment_start, num_segments, raw.closed, style, raw.element, raw.subpath))
            segment_start += num_segments
            point_blocks.append(points)
            row_blocks.append(rows)
            base += points.shape[0]
        points = torch.from_numpy(np.concatenate(point_blocks)).to(torch.float32)
        segments = torch.from_numpy(np.concatenate(row_blocks)).to(torch.long)
        return Sketch(points, segments, strokes, canvas_size, mapping, self.warnings(), source)

    def document_frame(
        self, bounds: tuple[float, float, float, float], max_width: float
    ) -> tuple[tuple[float, float, float, float], str | None, str | None]:
        """``(viewBox, width, height)`` to write results back with (see :class:`CanvasMapping`).

        The input's viewBox when it has one; else its absolute size from the origin; else (no
        size at all) a frame around the drawing. ``width``/``height`` as written when they are
        absolute lengths (``em`` converted to px, ``%`` dropped).
        """
        width_attr = self._size_attribute("width", self.width_px)
        height_attr = self._size_attribute("height", self.height_px)
        if self.view_box is not None:
            return self.view_box, width_attr, height_attr
        if self.width_px and self.height_px:
            return (0.0, 0.0, self.width_px, self.height_px), width_attr, height_attr
        min_x, min_y, max_x, max_y = bounds
        pad = max_width / 2.0 + 0.05 * max(max_x - min_x, max_y - min_y, 1e-9)
        return (min_x - pad, min_y - pad, max_x - min_x + 2 * pad, max_y - min_y + 2 * pad), None, None

    def _size_attribute(self, name: str, pixels: float | None) -> str | None:
        text = (self.root.get(name) or "").strip()
        if pixels is None or not text:
            return None
        if text.endswith(("em", "ex")):
            return f"{pixels:g}"
        return text


# ------------------------------------------------------------------------------------------ geometry helpers
def _stroke_cubics(raw: _RawStroke, units_to_px: float | None) -> np.ndarray:
    """``(n, 4, 2)`` cubics of one stroke in root user units.

    Arcs are split into quarter turns when ``units_to_px`` is ``None`` (for the bounds), else into
    enough pieces to stay within :data:`ARC_TOLERANCE_PX` once scaled by ``units_to_px``.
    """
    linear, shift = raw.matrix[:2, :2], raw.matrix[:2, 2]
    pieces = []
    for segment in raw.segments:
        if isinstance(segment, EllipticalArc):
            count = None if units_to_px is None else segment.pieces_needed(linear, units_to_px, ARC_TOLERANCE_PX)
            pieces.append(segment.to_cubics(count))
        else:
            pieces.append(segment[None])
    ctrl = np.concatenate(pieces)
    return ctrl @ linear.T + shift


def _rect_subpath(x: float, y: float, width: float, height: float, rx: float, ry: float) -> Subpath:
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


def _ellipse_subpath(center: tuple[float, float], rx: float, ry: float) -> Subpath:
    """A full ellipse from its rightmost point, clockwise on screen, as four quarter arcs."""
    cx, cy = center
    quarter_points = [(cx + rx, cy), (cx, cy + ry), (cx - rx, cy), (cx, cy - ry)]
    segments: list[Primitive] = [
        EllipticalArc((cx, cy), (rx, ry), 0.0, k * math.pi / 2.0, math.pi / 2.0, quarter_points[k], quarter_points[(k + 1) % 4])
        for k in range(4)
    ]
    return Subpath(np.array(quarter_points[0], float), segments, True)


def _encloses_area(subpath: Subpath) -> bool:
    """Whether filling the subpath paints anything: its control points are not all on one line."""
    points = [subpath.start[None]]
    for segment in subpath.segments:
        points.append(segment.to_cubics().reshape(-1, 2) if isinstance(segment, EllipticalArc) else segment)
    cloud = np.concatenate(points)
    cloud = cloud - cloud.mean(axis=0)
    singular = np.linalg.svd(cloud, compute_uv=False)
    return bool(singular.shape[0] > 1 and singular[1] > 1e-9 * max(singular[0], 1e-300))


def _near_white(color: str) -> bool:
    """``#rrggbb`` with every channel at least 240 of 255."""
    return all(int(color[k : k + 2], 16) >= 240 for k in (1, 3, 5))


def _label(element: Element, tag: str) -> str:
    ident = element.get("id")
    return f"{tag}#{ident}" if ident else tag


def _clamp01(value: float) -> float:
    return min(max(value, 0.0), 1.0) if math.isfinite(value) else 1.0


def _number(text: str, default: float) -> float:
    text = text.strip()
    try:
        value = float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
    except ValueError:
        return default
    return _clamp01(value)


def _opacity(style: dict[str, str]) -> float:
    return _number(style["opacity"], 1.0)
