"""Property-based fuzz test of the SVG reader (Hypothesis): hostile documents load finite or are refused.

The generators mix valid structure (every shape, nested groups and transforms, ``<use>``, nested
``<svg>``, ``<style>`` CSS) with hostile values: numbers at the float limits (``1e308``, ``5e-324``,
``1e-300``), NaN and infinities in every spelling, units that overflow (``1e308pc``), degenerate arcs,
odd colours (``rgba(0,0,0,nan)``), deep nesting, long selectors, odd encoding declarations and
large counts. The property, for every document:

* :func:`~sketchmotion.svg.reader.sketch_from_svg` returns a sketch whose every number (points,
  widths, opacities, the canvas mapping) is finite and whose colours are ``#rrggbb``, or raises a
  :class:`~sketchmotion.errors.SketchMotionError` with a one-line message; nothing else escapes;
* it does so within :data:`TIME_BOUND_S`, and without a numpy ``RuntimeWarning`` (overflow
  warnings would reach the user's console);
* what ``inspect --json`` prints of the sketch (:func:`~sketchmotion.svg.summary.sketch_summary`)
  is strict JSON (no ``NaN``/``Infinity``).

Two Hypothesis profiles: ``sketchmotion-fuzz`` runs in the default suite (derandomized, so CI
is deterministic; a few seconds), ``sketchmotion-fuzz-long`` under ``make test-slow``
(``SKETCHMOTION_FUZZ_EXAMPLES`` examples per test, default 3000). A failure Hypothesis finds is
kept as a file in ``tests/data/hostile/`` (see ``tests/test_hostile_svg.py``).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
import warnings

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from sketchmotion.errors import SketchMotionError
from sketchmotion.svg.reader import sketch_from_svg
from sketchmotion.svg.sketch import Sketch
from sketchmotion.svg.summary import sketch_summary

TIME_BOUND_S = 5.0
"""Longest a single document may take to load or be refused (the mutation campaign's limit)."""

settings.register_profile(
    "sketchmotion-fuzz",
    max_examples=100,
    derandomize=True,  # the same examples on every run: CI is deterministic
    deadline=None,  # the time bound is asserted per example (TIME_BOUND_S), robust to a loaded machine
    database=None,  # no .hypothesis folder in the tree
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "sketchmotion-fuzz-long",
    max_examples=int(os.environ.get("SKETCHMOTION_FUZZ_EXAMPLES", "3000")),
    deadline=None,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SHORT = settings.get_profile("sketchmotion-fuzz")
LONG = settings.get_profile("sketchmotion-fuzz-long")

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'
COLOR_RE = re.compile(r"#[0-9a-f]{6}")

# ------------------------------------------------------------------------------------------ values
# Every strategy is built once here: building strategies inside draws is what makes generation slow.
EXTREMES = [
    0.0, -0.0, 1.0, -1.0, 0.5, 100.0, 5e-324, 1e-320, 1e-300, 1e-200, 1e-30, 1e9, 1e12, 1e30, 1e200, 1e300,
    1e308, 1.7976931348623157e308, -1e308, -1e-300,
]
NON_FINITE_TEXT = ["nan", "NaN", "inf", "-inf", "Infinity", "-Infinity", "1e400", "-1e999", "1e-400"]
ORDINARY_TEXT = st.one_of(st.integers(-300, 300).map(str), st.floats(-500, 500, allow_nan=False).map(lambda v: f"{v:.6g}"))
HOSTILE_TEXT = st.one_of(
    st.sampled_from(EXTREMES).map(repr),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(NON_FINITE_TEXT + ["", "1.5.5", "+-1", "1e", ".", "0x10", "1_000"]),
)


@st.composite
def _number_text(draw) -> str:
    # mostly ordinary: one hostile number refuses a whole path, and what loads must be checked too
    return draw(HOSTILE_TEXT if draw(st.integers(0, 11)) == 0 else ORDINARY_TEXT)


NUMBER_TEXT = _number_text()
"""A number as SVG text: ordinary, at the float limits, or not a finite number at all."""
UNITS = ["", "", "px", "pc", "pt", "in", "cm", "mm", "Q", "em", "ex", "%", "zz"]
LENGTH_TEXT = st.builds(lambda number, unit: number + unit, NUMBER_TEXT, st.sampled_from(UNITS))
COLOR_TEXT = st.one_of(
    st.sampled_from(["black", "red", "none", "currentColor", "transparent", "#abc", "#abcd", "#a1b2c3", "#a1b2c3d4", "#zzz",
                     "url(#grad)", "url(#missing) red", "inherit", "white", "hsl(10deg 50% 50% / 0.5)"]),
    st.builds(
        lambda kind, parts: f"{kind}({', '.join(parts)})",
        st.sampled_from(["rgb", "rgba", "hsl", "hsla"]),
        st.lists(st.one_of(NUMBER_TEXT, NUMBER_TEXT.map(lambda t: t + "%")), min_size=2, max_size=5),
    ),
)
TRANSFORM_TEXT = st.lists(
    st.one_of(
        st.builds(lambda a, b: f"translate({a} {b})", NUMBER_TEXT, NUMBER_TEXT),
        st.builds(lambda a: f"scale({a})", NUMBER_TEXT),
        st.builds(lambda a, b: f"scale({a},{b})", NUMBER_TEXT, NUMBER_TEXT),
        st.builds(lambda a: f"rotate({a})", NUMBER_TEXT),
        st.builds(lambda a: f"skewX({a})", NUMBER_TEXT),
        st.lists(NUMBER_TEXT, min_size=6, max_size=6).map(lambda values: "matrix(" + " ".join(values) + ")"),
    ),
    min_size=1,
    max_size=3,
).map(" ".join)

ARITY = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7, "Z": 0}
COMMAND = st.sampled_from("MmLlHhVvCcSsQqTtAaZz")
ARC_FLAG = st.sampled_from(["0", "1", "1", "0", "2"])  # sometimes invalid
SEPARATOR = st.sampled_from([" ", ",", " , ", "\n"])


@st.composite
def _path_data(draw) -> str:
    parts = [draw(st.sampled_from("Mm")), draw(NUMBER_TEXT), draw(NUMBER_TEXT)]
    for _ in range(draw(st.integers(0, 12))):
        letter = draw(COMMAND)
        parts.append(letter)
        for arg_idx in range(ARITY[letter.upper()]):
            parts.append(draw(ARC_FLAG if letter in "Aa" and arg_idx in (3, 4) else NUMBER_TEXT))
    text = draw(SEPARATOR).join(parts)
    if draw(st.integers(0, 9)) == 0:  # a repeated command: a large (not huge) count; huge ones: test_hostile_svg.py
        text += " L 1 2 3 4" * draw(st.integers(100, 3000))
    return text


PATH_DATA = _path_data()
"""``d`` text: a valid command skeleton (sometimes broken) with hostile numbers and separators."""

STYLE_ATTRIBUTES = st.lists(
    st.one_of(
        st.tuples(st.just("stroke"), COLOR_TEXT),
        st.tuples(st.just("fill"), COLOR_TEXT),
        st.tuples(st.just("stroke-width"), LENGTH_TEXT),
        st.tuples(st.just("stroke-opacity"), NUMBER_TEXT),
        st.tuples(st.just("fill-opacity"), NUMBER_TEXT),
        st.tuples(st.just("opacity"), NUMBER_TEXT),
        st.tuples(st.just("transform"), TRANSFORM_TEXT),
        st.tuples(st.just("style"), st.builds(lambda color, width: f"stroke:{color};stroke-width:{width}", COLOR_TEXT, LENGTH_TEXT)),
        st.just(("vector-effect", "non-scaling-stroke")),
        st.just(("class", "a")),
        st.just(("display", "none")),
    ),
    max_size=4,
).map(dict)
"""Presentation attributes with hostile values, by name (one value per attribute: well-formed XML)."""


def attributes_text(attributes: dict[str, str]) -> str:
    return " ".join(f'{name}="{value}"' for name, value in attributes.items())


SHAPE_TAG = st.sampled_from(["path", "path", "path", "line", "polyline", "polygon", "rect", "circle", "ellipse"])
BOX_NAMES = {"rect": ("x", "y", "width", "height", "rx", "ry"), "circle": ("cx", "cy", "r"), "ellipse": ("cx", "cy", "rx", "ry")}


@st.composite
def _shape(draw) -> str:
    tag = draw(SHAPE_TAG)
    attrs = {"stroke": "black"} if draw(st.booleans()) else {}
    if tag == "path":
        attrs["d"] = draw(PATH_DATA)
    elif tag == "line":
        attrs.update({name: draw(LENGTH_TEXT) for name in ("x1", "y1", "x2", "y2")})
    elif tag in ("polyline", "polygon"):
        attrs["points"] = " ".join(draw(st.lists(NUMBER_TEXT, max_size=12)))
    else:
        attrs.update({name: draw(LENGTH_TEXT) for name in BOX_NAMES[tag] if draw(st.integers(0, 5))})
    attrs.update(draw(STYLE_ATTRIBUTES))
    if draw(st.booleans()):
        attrs["id"] = f"s{draw(st.integers(0, 3))}"
    return f"<{tag} {attributes_text(attrs)}/>"


def _containers(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    group = st.builds(lambda attrs, kids: f"<g {attributes_text(attrs)}>{''.join(kids)}</g>", STYLE_ATTRIBUTES, st.lists(children, max_size=3))
    nested = st.builds(
        lambda box, width, kids: f'<svg viewBox="{box}" width="{width}">{"".join(kids)}</svg>',
        st.lists(NUMBER_TEXT, min_size=4, max_size=4).map(" ".join), LENGTH_TEXT, st.lists(children, max_size=2),
    )
    use = st.builds(lambda ident, x: f'<use href="#s{ident}" x="{x}"/>', st.integers(0, 3), LENGTH_TEXT)
    defs = st.builds(lambda kids: f"<defs>{''.join(kids)}</defs>", st.lists(children, max_size=2))
    return st.one_of(group, group, nested, use, defs)


ELEMENT = st.recursive(_shape(), _containers, max_leaves=6)
"""A shape, or a container of elements (recursively): ``<g>``, nested ``<svg>``, ``<use>``, ``<defs>``."""

SELECTOR_PART = st.sampled_from(["g", "g", "*", "path", ".a", "g.a", "svg", "nomatch", "#s0", ">"])
DECLARATION = st.sampled_from(["stroke:red", "stroke-width:1e308pc", "opacity:nan", "stroke:rgba(0,0,0,nan)", "fill:none"])
STYLESHEET = st.lists(
    st.builds(lambda parts, declaration: f"{' '.join(parts)} path {{{declaration}}}", st.lists(SELECTOR_PART, max_size=40), DECLARATION),
    max_size=3,
).map(lambda rules: f"<style>{' '.join(rules)}</style>" if rules else "")
"""A ``<style>`` with long descendant/child selectors (what made the old matcher exponential)."""

# Mostly no declaration and shallow content: an odd encoding or too deep a nesting refuses the whole document.
ENCODING = st.sampled_from([None] * 26 + ["utf-8", "UTF-16", "latin-1", "ascii", "cp1252", "utf-7", "utf-32", "x-unknown",
                                          "rot13", "base64", "cp037", "utf-8-sig", ""])
DEPTH = st.sampled_from([0] * 8 + [3, 40, 199, 205])  # MAX_DEPTH is 200
ASPECT = st.sampled_from(["none", "xMinYMin slice", "xMidYMid meet", "defer xMaxYMax"])


@st.composite
def _document(draw) -> bytes:
    root = []
    if draw(st.booleans()):
        root.append(f'viewBox="{" ".join(draw(st.lists(NUMBER_TEXT, min_size=4, max_size=4)))}"')
    if draw(st.booleans()):
        root.append(f'width="{draw(LENGTH_TEXT)}" height="{draw(LENGTH_TEXT)}"')
    if draw(st.booleans()):
        root.append(f'preserveAspectRatio="{draw(ASPECT)}"')
    depth = draw(DEPTH)
    elements = draw(st.lists(ELEMENT, min_size=1, max_size=4))
    if draw(st.booleans()):  # one plain stroke: the document then loads unless refused, and the rest must stay finite
        elements.insert(draw(st.integers(0, len(elements))), '<path d="M 10 10 L 50 50" stroke="black"/>')
    body = "<g>" * depth + "".join(elements) + "</g>" * depth
    text = f"<svg {NS} {' '.join(root)}>{draw(STYLESHEET)}{body}</svg>"
    encoding = draw(ENCODING)
    if encoding is None:
        return text.encode("utf-8")
    text = f'<?xml version="1.0" encoding="{encoding}"?>' + text
    try:  # the bytes in the declared codec when there is one, else (a lie) in UTF-8
        return text.encode(encoding) if draw(st.booleans()) else text.encode("utf-8")
    except (LookupError, UnicodeError, ValueError, TypeError):
        return text.encode("utf-8")


DOCUMENT = _document()
"""A whole SVG document as bytes: root frame, stylesheet, deep or shallow content, an encoding."""


# ------------------------------------------------------------------------------------------ the property
_MESSAGE_DETAIL_RE = re.compile(r"[-+.e0-9]+|<[^>]*>|'[^']*'")  # numbers, tags, quoted values: one event per kind


def reject_constant(name: str):
    raise ValueError(f"non-strict JSON constant {name}")


def load_checked(data: bytes, source: str = "fuzz.svg") -> tuple[Sketch | None, str | None]:
    """Load ``data`` as the property demands: ``(sketch, None)``, or ``(None, message)`` for a
    :class:`SketchMotionError` with a one-line message; within :data:`TIME_BOUND_S`, without a
    numpy ``RuntimeWarning``. Anything else fails the test."""
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # numpy's overflow warnings would reach the user's console
            sketch, message = sketch_from_svg(data, source=source), None
    except SketchMotionError as exc:
        sketch, message = None, str(exc)
        assert message and "\n" not in message, f"not a one-line message: {message!r}"
    elapsed = time.perf_counter() - start
    assert elapsed < TIME_BOUND_S, f"took {elapsed:.1f} s"
    return sketch, message


def assert_finite_sketch(sketch: Sketch) -> None:
    """Every number of ``sketch`` is finite, opacities in [0, 1], colours ``#rrggbb``, and its
    ``inspect --json`` summary is strict JSON."""
    assert bool(sketch.points.isfinite().all())
    mapping = sketch.mapping
    assert all(math.isfinite(v) for v in (mapping.scale, mapping.offset_x, mapping.offset_y, *mapping.view_box))
    for stroke in sketch.strokes:
        style = stroke.style
        assert math.isfinite(style.width) and math.isfinite(style.source_width) and style.width >= 0
        assert 0.0 <= style.opacity <= 1.0
        assert COLOR_RE.fullmatch(style.color), style.color
    text = json.dumps(sketch_summary(sketch))  # what inspect --json prints (the CLI itself: test_hostile_svg.py)
    json.loads(text, parse_constant=reject_constant)


def check_document(data: bytes) -> None:
    """The property for one document (see the module docstring); returns normally when it holds."""
    sketch, message = load_checked(data)
    if message is not None:  # what was refused, by kind: see --hypothesis-show-statistics
        event("refused: " + _MESSAGE_DETAIL_RE.sub("…", message.split(": ", 1)[-1])[:50])
    else:
        event("loaded")
        assert_finite_sketch(sketch)


@SHORT
@given(DOCUMENT)
def test_documents_load_finite_or_are_refused(data):
    check_document(data)


@SHORT
@given(PATH_DATA, STYLE_ATTRIBUTES)
def test_path_data_loads_finite_or_is_refused(d, attributes):
    attributes = {"stroke": "black", **attributes, "d": d}
    check_document(f'<svg {NS} viewBox="0 0 100 100"><path {attributes_text(attributes)}/></svg>'.encode())


@pytest.mark.slow
@LONG
@given(DOCUMENT)
def test_documents_long_run(data):
    check_document(data)


@pytest.mark.slow
@LONG
@given(PATH_DATA, STYLE_ATTRIBUTES)
def test_path_data_long_run(d, attributes):
    attributes = {"stroke": "black", **attributes, "d": d}
    check_document(f'<svg {NS} viewBox="0 0 100 100"><path {attributes_text(attributes)}/></svg>'.encode())
