"""The walk over a parsed SVG behind :func:`~.reader.sketch_from_svg`.

:class:`_DocumentReader` visits the tree (nested ``<g>``/``<a>``/``<svg>``/``<switch>``, ``<use>``
and ``<symbol>``, inherited styles and ``<style>`` CSS, flattened transforms), enforces the
document limits (:data:`MAX_DEPTH`, :data:`MAX_ELEMENT_VISITS`, :data:`MAX_STYLE_WORK`), notes what
it skips, and gathers one :class:`~.assemble.RawStroke` per drawn subpath; :mod:`.reader` turns
them into the sketch (through :mod:`.assemble`). Each shape's geometry comes from :mod:`.shapes`,
how it is painted from :mod:`.painting`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from xml.etree.ElementTree import Element

import numpy as np

from ..errors import SVGError
from .assemble import DocumentFrame, Notes, RawStroke
from .curves import EllipticalArc, quarter_pieces
from .document import split_tag
from .painting import paint_shape
from .shapes import MAX_SEGMENTS, SHAPE_TAGS, check_finite_text, read_length, shape_geometry, translate, viewbox_transform
from .style import (
    Paint,
    StyleSheet,
    cascade,
    clamp01,
    is_absolute_length,
    parse_color,
    parse_declarations,
    parse_number_list,
    parse_opacity,
    root_style,
)

XLINK_HREF = "{http://www.w3.org/1999/xlink}href"
INKSCAPE_LABEL = "{http://www.inkscape.org/namespaces/inkscape}label"

MAX_DEPTH = 200
"""Element nesting (``<use>`` included) deeper than this is refused."""
MAX_ELEMENT_VISITS = 1_000_000
"""Element visits (``<use>`` instances count again) beyond this are refused (``<use>`` bombs)."""
MAX_STYLE_WORK = 20_000_000
"""Elements times CSS selector compounds beyond this are refused (matching is linear in both)."""
DEFAULT_VIEWPORT = (300.0, 150.0)
"""Viewport (px) a browser gives an SVG with neither viewBox nor size; used for ``%`` lengths only."""

_GROUPS = {"g", "a"}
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


# ------------------------------------------------------------------------------------------ the reader
@dataclass
class _Context:
    matrix: np.ndarray  # (3, 3) element user space -> root user space
    style: dict[str, str]  # computed style of the parent
    opacity: float  # product of the ancestors' opacity
    viewport: tuple[float, float]  # nearest viewport size in user units (for % lengths)
    depth: int
    use_chain: tuple[int, ...]  # elements being instanced by <use>, to break cycles
    group: str = ""  # the object the strokes drawn here belong to (see the module docstring)
    group_fixed: bool = False  # True once a named <g>/top-level element or a <use> decided ``group``


class _DocumentReader:
    """Walks one parsed document, enforcing the limits, and gathers :class:`RawStroke` records."""

    def __init__(self, root: Element, name: str) -> None:
        self.root = root
        self.name = name
        self.namespace = split_tag(root.tag)[0]
        self.notes = Notes()
        self.raws: list[RawStroke] = []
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
                reference = _local_reference(parent)
                if reference is not None:
                    self.referenced.add(reference)
            elif local == "style" and (parent.get("type") or "text/css").lower() == "text/css":
                self.sheet.add("".join(parent.itertext()))
        style_work = (len(self.parents) + 1) * self.sheet.compound_count
        if style_work > MAX_STYLE_WORK:
            raise SVGError(
                f"{name}: matching its <style> CSS ({self.sheet.compound_count} selector compounds) against "
                f"{len(self.parents) + 1} elements is too much work (the limit is {MAX_STYLE_WORK:.0e} checks); refused"
            )
        for selector in dict.fromkeys(self.sheet.unsupported):
            self.note(f"CSS rule {selector[:60]!r} is not supported and was ignored")
        self.view_box: tuple[float, float, float, float] | None = None
        self.width_px: float | None = None
        self.height_px: float | None = None

    # ---------------------------------------------------------------- small helpers
    def note(self, message: str) -> None:
        self.notes.add(message)

    def located(self, exc: SVGError, label: str) -> SVGError:
        """``exc`` with the document and element named in front, unless it names them already."""
        message = str(exc)
        return SVGError(message if message.startswith(self.name) else f"{self.name}: <{label}>: {message}")

    def referenced_element(self, element: Element) -> Element | None:
        """The element of this document that ``element``'s ``href="#id"`` names, if any."""
        reference = _local_reference(element)
        return self.ids.get(reference) if reference is not None else None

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
        check_finite_text(text, f"the transform of <{self.local(element)}>")
        from svgpathtools import parse_transform

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            matrix = parse_transform(text)
        for warning in caught:
            if not issubclass(warning.category, RuntimeWarning):  # numpy's overflow warnings: refused below
                self.note(f"ignored part of a transform: {str(warning.message)[:80]}")
        matrix = np.asarray(matrix, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise SVGError(f"{self.name}: the transform of <{self.local(element)}> overflows the float range")
        return matrix

    def length(self, element: Element, attribute: str, reference: float, default: float = 0.0) -> float:
        try:
            value, note = read_length(element.get(attribute), attribute, reference, default, self.local(element))
        except SVGError as exc:
            raise self.located(exc, f"{_label(element, self.local(element) or '?')} {attribute}") from None
        if note:
            self.note(note)
        return value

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
                    return Paint(paint.color, paint.alpha * clamp01(float(opacity)))
                except ValueError:
                    return None
            element = self.referenced_element(element)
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
        for position, child in enumerate(root, start=1):
            name = _object_name(child)
            self.visit(child, replace(context, group=name or f"element-{position}", group_fixed=bool(name)))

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
                target = self.referenced_element(element)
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
        check_finite_text(text, "the viewBox")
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
        matrix = _compose(context.matrix, self.transform(element), self.name, tag)
        inner = _Context(
            matrix, style, context.opacity * _opacity(style), context.viewport, context.depth + 1, context.use_chain,
            context.group, context.group_fixed,
        )
        if tag == "g" and not context.group_fixed:
            name = _object_name(element)
            if name:
                inner = replace(inner, group=name, group_fixed=True)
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
        elif tag in SHAPE_TAGS:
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
            if local in SHAPE_TAGS or local == "use":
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
        matrix = _compose(context.matrix, translate(x, y), self.name, "svg")
        view_box = self.parse_view_box(element)
        viewport = (width, height)
        if view_box is not None:
            matrix = _compose(matrix, viewbox_transform(view_box, width, height, element.get("preserveAspectRatio")), self.name, "svg")
            viewport = (view_box[2], view_box[3])
        inner = replace(context, matrix=matrix, viewport=viewport)
        for child in element:
            self.visit(child, inner)

    def visit_use(self, element: Element, context: _Context) -> None:
        href = _href(element).strip()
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
        matrix = _compose(context.matrix, translate(x, y), self.name, "use")
        chain = context.use_chain + (id(target),)
        context = replace(context, group_fixed=True)  # what a <use> draws belongs to the <use>'s object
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
                matrix = _compose(matrix, viewbox_transform(view_box, width, height, target.get("preserveAspectRatio")), self.name, "symbol")
                viewport = (view_box[2], view_box[3])
            matrix = _compose(matrix, self.transform(target), self.name, "symbol")
            inner = _Context(matrix, style, context.opacity * _opacity(style), viewport, context.depth + 1, chain, context.group, True)
            for child in target:
                self.visit(child, inner)
            return
        self.visit(target, replace(context, matrix=matrix, depth=context.depth + 1, use_chain=chain))

    # ---------------------------------------------------------------- shapes
    def draw_shape(self, element: Element, tag: str, context: _Context) -> None:
        style = context.style
        label = _label(element, tag)
        try:
            geometry = shape_geometry(
                tag, element.attrib, context.viewport, label=label, document=self.name, budget=MAX_SEGMENTS - self.segment_count
            )
        except SVGError as exc:
            raise self.located(exc, label) from None
        for note in geometry.notes:
            self.note(note)
        subpaths = [sub for sub in geometry.subpaths if sub.segments]
        if not subpaths:
            return
        try:
            painting, notes = paint_shape(
                tag, style, subpaths, context.viewport, context.matrix, context.opacity, self.paint_server, self.root_width_scale
            )
        except SVGError as exc:
            raise self.located(exc, label) from None
        for note in notes:
            self.note(note)
        if painting is None:
            return
        for subpath_idx, subpath in enumerate(painting.subpaths):
            # arcs count their quarter turns, as the path data parser counts them against the budget
            self.segment_count += sum(quarter_pieces(seg.delta) if isinstance(seg, EllipticalArc) else 1 for seg in subpath.segments)
            if self.segment_count > MAX_SEGMENTS:
                raise SVGError(f"{self.name} has more than {MAX_SEGMENTS} segments; refused")
            self.raws.append(
                RawStroke(
                    subpath.segments, context.matrix, subpath.closed, painting.color, min(painting.alpha, 1.0),
                    painting.source_width, painting.linecap, painting.linejoin, label, subpath_idx, context.group,
                )
            )

    def root_width_scale(self) -> float:
        """Viewport px per root user unit (``sqrt|det|`` of the root's viewBox scale; 1 without one)."""
        scale = np.eye(2)
        if self.view_box is not None and self.width_px and self.height_px:
            scale = viewbox_transform(self.view_box, self.width_px, self.height_px, self.root.get("preserveAspectRatio"))[:2, :2]
        return math.sqrt(abs(float(np.linalg.det(scale))))

    def document_frame(self) -> DocumentFrame:
        """The root's frame as read (call after :meth:`read`)."""
        return DocumentFrame(self.view_box, self.width_px, self.height_px, self.root.get("width") or "", self.root.get("height") or "")


# ------------------------------------------------------------------------------------------ small helpers
def _href(element: Element) -> str:
    """The element's ``href`` (SVG 2) or ``xlink:href`` as written, "" when it has neither."""
    return element.get("href") or element.get(XLINK_HREF) or ""


def _local_reference(element: Element) -> str | None:
    """The id that the element's ``href="#id"`` names; None without a same-document reference."""
    href = _href(element)
    return href[1:] if href.startswith("#") else None


def _object_name(element: Element) -> str | None:
    """The name an element gives its object: its ``id``, else its ``inkscape:label`` (None without either)."""
    for attribute in ("id", INKSCAPE_LABEL):
        value = (element.get(attribute) or "").strip()
        if value:
            return value
    return None


def _label(element: Element, tag: str) -> str:
    ident = element.get("id")
    return f"{tag}#{ident}" if ident else tag


def _compose(outer: np.ndarray, inner: np.ndarray, name: str, tag: str) -> np.ndarray:
    """``outer @ inner`` (``(3, 3)``), refused (:class:`SVGError`) once nested transforms overflow the float range."""
    with np.errstate(all="ignore"):
        matrix = outer @ inner
    if not np.all(np.isfinite(matrix)):
        raise SVGError(f"{name}: the transforms down to <{tag}> overflow the float range")
    return matrix


def _opacity(style: dict[str, str]) -> float:
    return parse_opacity(style["opacity"], 1.0)
