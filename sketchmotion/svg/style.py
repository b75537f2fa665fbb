"""Styles of SVG elements: presentation attributes, ``style="…"``, ``<style>`` CSS, inheritance.

Only what decides how a stroke is drawn is resolved: paint, widths, opacities, caps, joins,
visibility and display. CSS support covers what editors and generators write: type, class and
id selectors, compounds of them (``path.a#b``), ``*``, descendant and child combinators, selector
lists, ``!important``. Rules with other selectors (attributes, pseudo-classes) are ignored and
reported. Matching is linear in the document and the selectors (each element's state comes from
its parent's, see :meth:`StyleSheet.matching`): no backtracking, whatever the nesting.
"""

from __future__ import annotations

import colorsys
import math
import re
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence
from xml.etree.ElementTree import Element

from ..errors import SVGError

INHERITED = (
    "stroke",
    "stroke-width",
    "stroke-opacity",
    "stroke-linecap",
    "stroke-linejoin",
    "stroke-dasharray",
    "fill",
    "fill-opacity",
    "visibility",
    "color",
    "marker-start",
    "marker-mid",
    "marker-end",
)
NOT_INHERITED = ("opacity", "display", "vector-effect")
PROPERTIES = INHERITED + NOT_INHERITED

INITIAL = {
    "stroke": "none",
    "stroke-width": "1",
    "stroke-opacity": "1",
    "stroke-linecap": "butt",
    "stroke-linejoin": "miter",
    "stroke-dasharray": "none",
    "fill": "black",
    "fill-opacity": "1",
    "visibility": "visible",
    "color": "black",
    "marker-start": "none",
    "marker-mid": "none",
    "marker-end": "none",
    "opacity": "1",
    "display": "inline",
    "vector-effect": "none",
}

# CSS absolute lengths in px (96 per inch), as browsers and resvg (dpi=96) use them.
UNITS_PX = {"": 1.0, "px": 1.0, "in": 96.0, "cm": 96.0 / 2.54, "mm": 96.0 / 25.4, "q": 96.0 / 101.6, "pt": 96.0 / 72.0, "pc": 16.0}
FONT_SIZE_PX = 16.0
"""``em`` is taken relative to the CSS default font size (font-size is not tracked)."""

_LENGTH_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Z%]*)\s*$")
_NON_FINITE_RE = re.compile(r"^\s*[-+]?(nan|inf|infinity)\s*[a-z%]*\s*$", re.IGNORECASE)


def parse_length(text: str | None, reference: float = 100.0, default: float | None = None) -> float:
    """A length with optional unit -> user units (CSS px). ``%`` is relative to ``reference``.

    Units: none, px, mm, cm, in, pt, pc, Q, em (16 px), ex (8 px), %. Raises ``ValueError`` for an
    unreadable value (unless ``default`` is given) and :class:`SVGError` for NaN/inf, also when
    only the unit makes it infinite (``1e308pc``).
    """
    if text is None or not str(text).strip():
        if default is None:
            raise ValueError("missing length")
        return default
    text = str(text)
    if _NON_FINITE_RE.match(text):
        raise SVGError(f"non-finite length {text.strip()!r}")
    match = _LENGTH_RE.match(text)
    if match is None:
        if default is None:
            raise ValueError(f"unreadable length {text!r}")
        return default
    value, unit = float(match.group(1)), match.group(2).lower()
    if unit == "%":
        pixels = value * reference / 100.0
    elif unit == "em":
        pixels = value * FONT_SIZE_PX
    elif unit == "ex":
        pixels = value * FONT_SIZE_PX / 2.0
    elif unit in UNITS_PX:
        pixels = value * UNITS_PX[unit]
    elif default is None:
        raise ValueError(f"unknown unit {unit!r} in {text!r}")
    else:
        return default
    # checked after the unit: 1e308pc is a float, but not in px
    if not math.isfinite(pixels):
        raise SVGError(f"length {text.strip()[:40]!r} is too large to represent")
    return pixels


def is_absolute_length(text: str | None) -> bool:
    """True for a width/height that means the same anywhere (no %, em or ex)."""
    if text is None:
        return False
    match = _LENGTH_RE.match(text)
    return bool(match) and match.group(2).lower() in UNITS_PX and float(match.group(1)) > 0


def parse_number_list(text: str | None) -> list[float]:
    """Whitespace/comma separated numbers (viewBox, stroke-dasharray)."""
    if not text:
        return []
    values = [float(v) for v in re.split(r"[\s,]+", text.strip()) if v]
    return values


# ---------------------------------------------------------------------------------- colours
_HEX_RE = re.compile(r"^#([0-9a-fA-F]{3,4}|[0-9a-fA-F]{6}|[0-9a-fA-F]{8})$")
_FUNC_RE = re.compile(r"^(rgba?|hsla?)\(\s*([^)]*)\)$", re.IGNORECASE)


@dataclass(frozen=True)
class Paint:
    """A resolved paint: ``#rrggbb`` colour and its own alpha in [0, 1]."""

    color: str
    alpha: float = 1.0


def _finite(text: str) -> float:
    """``float(text)``, with ``ValueError`` for NaN and infinities too (``min``/``max`` would keep a NaN)."""
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"non-finite colour component {text!r}")
    return value


def _channel(text: str) -> float:
    text = text.strip()
    if text.endswith("%"):
        return min(max(_finite(text[:-1]) * 2.55, 0.0), 255.0)
    return min(max(_finite(text), 0.0), 255.0)


def _alpha(text: str) -> float:
    text = text.strip()
    value = _finite(text[:-1]) / 100.0 if text.endswith("%") else _finite(text)
    return min(max(value, 0.0), 1.0)


def _hsl_channels(parts: Sequence[str]) -> list[float]:
    """``hsl()`` hue (degrees, any sign, optional ``deg``), saturation and lightness (``%``, clamped
    as CSS does) -> three channels in [0, 255]."""
    hue_text = parts[0].strip().lower()
    hue = _finite(hue_text[:-3] if hue_text.endswith("deg") else hue_text) % 360.0
    saturation, lightness = (min(max(_finite(p.strip().rstrip("%")) / 100.0, 0.0), 1.0) for p in parts[1:3])
    return [255.0 * channel for channel in colorsys.hls_to_rgb(hue / 360.0, lightness, saturation)]


def clamp01(value: float) -> float:
    """``value`` clamped to [0, 1]; NaN and infinities give 1."""
    return min(max(value, 0.0), 1.0) if math.isfinite(value) else 1.0


def parse_opacity(text: str, default: float = 1.0) -> float:
    """An opacity (``0.5`` or ``50%``) clamped to [0, 1]; ``default`` when unreadable."""
    text = text.strip()
    try:
        value = float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
    except ValueError:
        return default
    return clamp01(value)


def parse_color(text: str) -> Paint:
    """A CSS colour -> :class:`Paint`. Named colours, ``#rgb[a]``, ``#rrggbb[aa]``, ``rgb[a]()``, ``hsl[a]()``.

    Raises ``ValueError`` for anything else.
    """
    text = text.strip()
    lower = text.lower()
    if lower == "transparent":
        return Paint("#000000", 0.0)
    match = _HEX_RE.match(text)
    if match:
        digits = match.group(1)
        if len(digits) in (3, 4):
            digits = "".join(d * 2 for d in digits)
        alpha = int(digits[6:8], 16) / 255.0 if len(digits) == 8 else 1.0
        return Paint("#" + digits[:6].lower(), alpha)
    match = _FUNC_RE.match(text)
    if match:
        kind = match.group(1).lower()
        body = match.group(2)
        if "/" in body:
            main, alpha_text = body.split("/", 1)
            parts = [p for p in re.split(r"[\s,]+", main.strip()) if p] + [alpha_text]
        else:
            parts = [p for p in re.split(r"[\s,]+", body.strip()) if p]
        if len(parts) not in (3, 4):
            raise ValueError(f"unreadable colour {text!r}")
        alpha = _alpha(parts[3]) if len(parts) == 4 else 1.0
        rgb = [_channel(p) for p in parts[:3]] if kind.startswith("rgb") else _hsl_channels(parts[:3])
        return Paint("#" + "".join(f"{int(round(c)):02x}" for c in rgb), alpha)
    from PIL import ImageColor

    if lower.isalpha() and lower in ImageColor.colormap:
        rgb = ImageColor.getrgb(lower)[:3]
        return Paint("#" + "".join(f"{c:02x}" for c in rgb), 1.0)
    raise ValueError(f"unknown colour {text!r}")


def parse_paint(text: str, current_color: str, resolve_url: Callable[[str], Paint | None]) -> tuple[Paint | None, str | None]:
    """``stroke``/``fill`` value -> ``(paint or None for "none", note)``.

    ``note`` explains an approximation (a gradient drawn as one colour, an unknown colour drawn
    black). ``resolve_url(id)`` gives a representative colour of a paint server, or ``None``.
    """
    text = text.strip()
    lower = text.lower()
    if lower == "none" or not text:
        return None, None
    if lower == "currentcolor":
        return parse_paint(current_color, "black", resolve_url)
    if lower.startswith("url("):
        close = text.find(")")
        ref = text[4:close].strip().strip("'\"")
        fallback = text[close + 1 :].strip()
        if fallback:
            paint, note = parse_paint(fallback, current_color, resolve_url)
            return paint, f"paint server {ref} replaced by its fallback colour"
        paint = resolve_url(ref.lstrip("#")) if ref.startswith("#") else None
        if paint is not None:
            return paint, f"gradient or pattern {ref} drawn in one colour ({paint.color})"
        return Paint("#000000"), f"paint {ref} could not be resolved; drawn black"
    try:
        return parse_color(text), None
    except ValueError:
        return Paint("#000000"), f"unknown colour {text!r} drawn black"


# ---------------------------------------------------------------------------------- CSS
def strip_comments(css: str) -> str:
    return re.sub(r"/\*.*?\*/", " ", css, flags=re.DOTALL)


def parse_declarations(text: str) -> list[tuple[str, str, bool]]:
    """``"a: b; c: d !important"`` -> ``[(property, value, important), ...]`` (properties lower-case)."""
    out = []
    for part in strip_comments(text).split(";"):
        if ":" not in part:
            continue
        name, value = part.split(":", 1)
        name = name.strip().lower()
        value = value.strip()
        important = False
        if value.lower().endswith("!important"):
            value = value[: -len("!important")].strip()
            important = True
        if name and value:
            out.append((name, value, important))
    return out


MAX_SELECTOR_COMPOUNDS = 32
"""A selector of more compounds than this (``a b c …``) is ignored and reported: real ones are short."""
MAX_CSS_RULES = 10_000
"""More selectors than this in a document's ``<style>`` CSS are refused."""

_COMPOUND_RE = re.compile(r"^(\*|[A-Za-z_][\w-]*)?((?:[.#][A-Za-z_\-][\w-]*)*)$")


@dataclass(frozen=True)
class _Compound:
    tag: str | None
    ids: tuple[str, ...]
    classes: tuple[str, ...]

    def matches(self, element: Element, local_name: str) -> bool:
        if self.tag is not None and self.tag != local_name:
            return False
        if self.ids and any(element.get("id") != ident for ident in self.ids):
            return False
        if self.classes:
            have = set((element.get("class") or "").split())
            if not set(self.classes) <= have:
                return False
        return True


@dataclass(frozen=True)
class Rule:
    """One selector of a CSS rule with its declarations; sorted by (specificity, order)."""

    parts: tuple[tuple[_Compound, str], ...]  # right to left: (compound, combinator to the next one on the left)
    specificity: tuple[int, int, int]
    order: int
    declarations: tuple[tuple[str, str, bool], ...]


def _parse_selector(text: str) -> tuple[tuple[tuple[_Compound, str], ...], tuple[int, int, int]] | None:
    tokens = re.findall(r">|[^\s>]+", text.strip())
    if not tokens or tokens[0] == ">" or tokens[-1] == ">" or any(a == b == ">" for a, b in zip(tokens, tokens[1:])):
        return None  # no compound, or a combinator without a compound on each side ("> g", "g >", "a > > b")
    compounds: list[tuple[_Compound, str]] = []
    combinator = " "
    specificity = [0, 0, 0]
    for token in tokens:
        if token == ">":
            combinator = ">"
            continue
        match = _COMPOUND_RE.match(token)
        if match is None or not token:
            return None
        tag = match.group(1)
        rest = match.group(2)
        ids = tuple(re.findall(r"#([\w-]+)", rest))
        classes = tuple(re.findall(r"\.([\w-]+)", rest))
        specificity[0] += len(ids)
        specificity[1] += len(classes)
        specificity[2] += 1 if tag and tag != "*" else 0
        compounds.append((_Compound(None if tag in (None, "*") else tag, ids, classes), combinator))
        combinator = " "
    # Store right to left; each entry's combinator says how it relates to the compound on its left.
    parts = []
    for idx in range(len(compounds) - 1, -1, -1):
        compound = compounds[idx][0]
        relation = compounds[idx][1] if idx > 0 else ""
        parts.append((compound, relation))
    return tuple(parts), tuple(specificity)  # type: ignore[return-value]


class StyleSheet:
    """Rules gathered from every ``<style>`` element of a document."""

    def __init__(self) -> None:
        self.rules: list[Rule] = []
        self.unsupported: list[str] = []
        self._states: dict[int, _MatchState] = {}  # by id() of the element: see matching()
        self._starts: list[int] | None = None  # where each rule's compounds start in a state

    def add(self, css: str) -> None:
        """Parse CSS text and append its rules (``@``-blocks such as ``@media`` are skipped)."""
        css = strip_comments(css)
        self._states.clear()
        self._starts = None
        for selectors, body in _rule_blocks(css, self.unsupported):
            declarations = tuple(parse_declarations(body))
            for selector in selectors.split(","):
                parsed = _parse_selector(selector)
                if parsed is None:
                    if selector.strip():
                        self.unsupported.append(selector.strip())
                    continue
                parts, specificity = parsed
                if len(parts) > MAX_SELECTOR_COMPOUNDS:
                    self.unsupported.append(selector.strip())
                    continue
                if len(self.rules) >= MAX_CSS_RULES:
                    raise SVGError(f"the <style> CSS has more than {MAX_CSS_RULES} selectors; refused")
                self.rules.append(Rule(parts, specificity, len(self.rules), declarations))
        self.rules.sort(key=lambda rule: (rule.specificity, rule.order))

    @property
    def compound_count(self) -> int:
        """Compounds over all rules: the work of matching the sheet at one element is proportional to it."""
        return sum(len(rule.parts) for rule in self.rules)

    def matching(self, element: Element, ancestors: Sequence[Element], local_name: Callable[[Element], str]) -> list[tuple[str, str, bool]]:
        """Declarations of the rules matching ``element`` (parents in ``ancestors``, root first), cascade order.

        Linear in the document: each element's match state (:class:`_MatchState`) is computed once
        from its parent's, so a selector of ``N`` compounds costs ``O(N)`` per element whatever
        the nesting (a backtracking matcher is exponential in ``N`` on deep documents).
        """
        if not self.rules:
            return []
        if self._starts is None:
            self._starts = [0]
            for rule in self.rules:
                self._starts.append(self._starts[-1] + len(rule.parts))
        states = self._states
        parent_state: _MatchState | None = None
        for node in (*ancestors, element):
            state = states.get(id(node))
            if state is None or state.element is not node:
                state = _MatchState.of(node, local_name(node), parent_state, self.rules, self._starts)
                states[id(node)] = state
            parent_state = state
        matched = parent_state.matched  # type: ignore[union-attr]
        out: list[tuple[str, str, bool]] = []
        for rule, start in zip(self.rules, self._starts):
            if matched[start]:
                out.extend(rule.declarations)
        return out


class _MatchState:
    """Which selector suffixes match at one element, derived from its parent's state only.

    The compounds of all rules are numbered one after another (rule ``r``'s ``parts``, right to
    left, from ``starts[r]``). ``matched[starts[r] + idx]`` is 1 when ``parts[idx:]`` matches with
    ``parts[idx]`` at this element, ``below[...]`` when it matches at some proper ancestor (what a
    descendant combinator needs); ``matched[starts[r]]`` says whether rule ``r`` applies. Bytes,
    not lists: a state is kept for every element of the document.
    """

    __slots__ = ("element", "matched", "below")

    def __init__(self, element: Element, matched: bytearray, below: bytes) -> None:
        self.element = element  # kept so that an id() reused by another element is not mistaken for it
        self.matched = matched
        self.below = below

    @classmethod
    def of(cls, element: Element, local_name: str, parent: "_MatchState | None", rules: Sequence[Rule], starts: Sequence[int]) -> "_MatchState":
        total = starts[-1]
        matched = bytearray(total)
        if parent is None:
            below = parent_matched = bytes(total)
        else:
            parent_matched = parent.matched
            # below = parent's below OR parent's matched, in one C-level operation
            below = (int.from_bytes(parent.below, "little") | int.from_bytes(parent_matched, "little")).to_bytes(total, "little")
        for rule, start in zip(rules, starts):
            last = len(rule.parts) - 1
            for idx in range(last, -1, -1):
                compound, relation = rule.parts[idx]
                if idx == last:
                    ok = True
                elif relation == ">":
                    ok = parent_matched[start + idx + 1]
                else:
                    ok = below[start + idx + 1]
                if ok and compound.matches(element, local_name):
                    matched[start + idx] = 1
        return cls(element, matched, below)


def _rule_blocks(css: str, unsupported: list[str]) -> Iterable[tuple[str, str]]:
    """Top-level ``selector { body }`` pairs; ``@`` rules (with or without a block) are skipped."""
    pos = 0
    start = 0
    length = len(css)
    while pos < length:
        char = css[pos]
        if char == "@":
            # an at-rule: up to ';' or through its balanced block
            end_semicolon = css.find(";", pos)
            brace = css.find("{", pos)
            if brace == -1 or (end_semicolon != -1 and end_semicolon < brace):
                unsupported.append(css[pos : end_semicolon if end_semicolon != -1 else length].strip())
                pos = end_semicolon + 1 if end_semicolon != -1 else length
            else:
                unsupported.append(css[pos:brace].strip())
                level = 0
                scan = brace
                while scan < length:
                    if css[scan] == "{":
                        level += 1
                    elif css[scan] == "}":
                        level -= 1
                        if level == 0:
                            break
                    scan += 1
                pos = scan + 1
            start = pos
            continue
        if char == "{":
            close = css.find("}", pos)
            if close == -1:
                return
            yield css[start:pos].strip(), css[pos + 1 : close]
            pos = close + 1
            start = pos
            continue
        pos += 1


def cascade(
    element: Element,
    parent: dict[str, str],
    sheet_declarations: list[tuple[str, str, bool]],
) -> dict[str, str]:
    """Computed values of :data:`PROPERTIES` for ``element`` given its parent's computed values.

    Order (lowest first): inherited values, presentation attributes, CSS rules, ``style``
    attribute, then ``!important`` CSS and ``!important`` inline declarations.
    """
    specified: dict[str, str] = {}
    for name in PROPERTIES:
        value = element.get(name)
        if value is not None and value.strip():
            specified[name] = value.strip()
    inline = parse_declarations(element.get("style") or "")
    for name, value, important in sheet_declarations:
        if not important and name in INITIAL:
            specified[name] = value
    for name, value, important in inline:
        if not important and name in INITIAL:
            specified[name] = value
    for name, value, important in sheet_declarations + inline:
        if important and name in INITIAL:
            specified[name] = value
    computed: dict[str, str] = {}
    for name in PROPERTIES:
        value = specified.get(name)
        if value is None or value == "unset":
            value = parent.get(name, INITIAL[name]) if name in INHERITED else INITIAL[name]
        elif value == "inherit":
            value = parent.get(name, INITIAL[name])
        elif value == "initial":
            value = INITIAL[name]
        computed[name] = value
    return computed


def root_style() -> dict[str, str]:
    """Initial computed values (the parent of the root element)."""
    return dict(INITIAL)
