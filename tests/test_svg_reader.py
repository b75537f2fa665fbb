"""SVG reading: every feature on tiny inline fixtures with exact geometry, round trips, bad input."""

from __future__ import annotations

import gzip
import json
import math

import numpy as np
import pytest
import torch
from conftest import EXAMPLES, corpus_files, example_files

from sketchmotion import load_sketch
from sketchmotion.errors import ConfigError, SVGError
from sketchmotion.geometry.bezier import cubic_points, segment_control_points
from sketchmotion.svg.reader import ARC_TOLERANCE_PX, FILL_OUTLINE_WIDTH_PX, sketch_from_svg
from sketchmotion.svg.render import render_svg
from sketchmotion.svg.summary import segment_lengths
from sketchmotion.svg.writer import sketch_to_svg

KAPPA = 4.0 / 3.0 * math.tan(math.pi / 8.0)  # handle length of a quarter circle of radius 1


def svg(body: str, attrs: str = 'viewBox="0 0 256 256"') -> str:
    return f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" {attrs}>{body}</svg>'


def load(body: str, attrs: str = 'viewBox="0 0 256 256"', **kwargs):
    return sketch_from_svg(svg(body, attrs), **kwargs)


def source_points(sketch) -> np.ndarray:
    """Control points back in the file's user units, float64."""
    return sketch.mapping.to_source(sketch.points.double()).numpy()


def stroke_ctrl(sketch, stroke_idx: int = 0) -> np.ndarray:
    """``(n, 4, 2)`` control points of one stroke in source units."""
    pts = source_points(sketch)
    return pts[sketch.stroke_segments(stroke_idx).numpy()]


def anchors(sketch, stroke_idx: int = 0) -> np.ndarray:
    ctrl = stroke_ctrl(sketch, stroke_idx)
    return np.concatenate([ctrl[:, 0], ctrl[-1:, 3]])


def third(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.stack([a, a + (b - a) / 3, b - (b - a) / 3, b])


STROKE = 'fill="none" stroke="black"'


# ------------------------------------------------------------------------------------------ paths
ABSOLUTE = "M 10 20 L 30 20 H 50 V 40 C 60 40 70 50 70 60 S 80 80 90 80 Q 100 70 110 80 T 130 80 A 10 10 0 0 1 150 80 Z"
RELATIVE = "m 10 20 l 20 0 h 20 v 20 c 10 0 20 10 20 20 s 10 20 20 20 q 10 -10 20 0 t 20 0 a 10 10 0 0 1 20 0 z"


def test_every_path_command_absolute_and_relative():
    absolute = load(f'<path d="{ABSOLUTE}" {STROKE}/>')
    relative = load(f'<path d="{RELATIVE}" {STROKE}/>')
    np.testing.assert_allclose(source_points(absolute), source_points(relative), atol=1e-4)
    assert absolute.num_strokes == 1 and absolute.strokes[0].closed
    ctrl = stroke_ctrl(absolute)
    # L, H, V, C, S, Q, T, a half-turn arc in two quarter pieces, then the closing line of Z
    assert ctrl.shape[0] == 10
    np.testing.assert_allclose(ctrl[0], third((10, 20), (30, 20)), atol=1e-4)
    np.testing.assert_allclose(ctrl[1], third((30, 20), (50, 20)), atol=1e-4)
    np.testing.assert_allclose(ctrl[2], third((50, 20), (50, 40)), atol=1e-4)
    np.testing.assert_allclose(ctrl[3], [(50, 40), (60, 40), (70, 50), (70, 60)], atol=1e-4)
    np.testing.assert_allclose(ctrl[4], [(70, 60), (70, 70), (80, 80), (90, 80)], atol=1e-4)  # S reflects (70, 50)
    q = [(90, 80), (90 + 20 / 3, 80 - 20 / 3), (110 - 20 / 3, 80 - 20 / 3), (110, 80)]
    np.testing.assert_allclose(ctrl[5], q, atol=1e-4)  # Q raised to a cubic exactly
    t = [(110, 80), (110 + 20 / 3, 80 + 20 / 3), (130 - 20 / 3, 80 + 20 / 3), (130, 80)]
    np.testing.assert_allclose(ctrl[6], t, atol=1e-4)  # T reflects (100, 70) to (120, 90)
    # the arc (centre (140, 80), radius 10, clockwise on screen) passes over the top at (140, 70)
    k = 10 * KAPPA
    np.testing.assert_allclose(ctrl[7], [(130, 80), (130, 80 - k), (140 - k, 70), (140, 70)], atol=1e-4)
    np.testing.assert_allclose(ctrl[8], [(140, 70), (140 + k, 70), (150, 80 - k), (150, 80)], atol=1e-4)
    np.testing.assert_allclose(ctrl[9], third((150, 80), (10, 20)), atol=1e-4)


def test_joints_are_one_point_and_closed_strokes_end_on_their_first_point():
    sketch = load(f'<path d="{ABSOLUTE}" {STROKE}/><path d="M 0 0 C 10 0 20 10 30 10 S 50 30 60 30" {STROKE}/>')
    closed_rows = sketch.stroke_segments(0)
    assert torch.equal(closed_rows[1:, 0], closed_rows[:-1, 3])
    assert closed_rows[-1, 3] == closed_rows[0, 0]
    open_rows = sketch.stroke_segments(1)
    assert torch.equal(open_rows[1:, 0], open_rows[:-1, 3]) and open_rows[-1, 3] != open_rows[0, 0]
    # P = 3 S (closed) + 3 S + 1 (open): no duplicated joints anywhere
    assert sketch.num_points == 3 * 10 + (3 * 2 + 1)
    assert len(set(sketch.segments.reshape(-1).tolist())) == sketch.num_points


def test_subpaths_become_strokes_and_keep_their_closedness():
    sketch = load(f'<path d="M 0 0 L 10 0 M 20 0 L 30 0 L 30 10 Z m 5 5 l 1 1 Z L 40 50" {STROKE}/>')
    assert [s.closed for s in sketch.strokes] == [False, True, True, False]
    assert [s.segment_count for s in sketch.strokes] == [1, 3, 2, 1]
    assert [s.subpath for s in sketch.strokes] == [0, 1, 2, 3]
    # relative m after Z is relative to the closed subpath's start; drawing after Z starts there too
    np.testing.assert_allclose(anchors(sketch, 2)[0], (25, 5), atol=1e-4)
    np.testing.assert_allclose(anchors(sketch, 3), [(25, 5), (40, 50)], atol=1e-4)


def test_closing_on_the_start_point_adds_no_zero_length_segment():
    sketch = load(f'<path d="M 0 0 L 10 0 L 10 10 L 0 0 Z" {STROKE}/>')
    assert sketch.strokes[0].closed and sketch.num_segments == 3 and sketch.num_points == 9
    assert sketch.segments[-1, 3] == sketch.segments[0, 0]


def test_compact_arc_flags_and_implicit_commands():
    compact = load(f'<path d="M0 0a10 10 0 0120 0" {STROKE}/>')
    spaced = load(f'<path d="M 0 0 A 10 10 0 0 1 20 0" {STROKE}/>')
    np.testing.assert_allclose(source_points(compact), source_points(spaced), atol=1e-4)
    implicit = load(f'<path d="M 0 0 10 0 20 5 l 5 5 5 5" {STROKE}/>')  # pairs after M are line-tos
    np.testing.assert_allclose(anchors(implicit), [(0, 0), (10, 0), (20, 5), (25, 10), (30, 15)], atol=1e-4)


def test_out_of_range_arc_radius_is_scaled_up_and_zero_radius_is_a_line():
    sketch = load(f'<path d="M 0 0 A 1 1 0 0 1 20 0" {STROKE}/>')  # radius too small: becomes 10
    ends = anchors(sketch)
    np.testing.assert_allclose(ends[[0, -1]], [(0, 0), (20, 0)], atol=1e-4)
    centre = np.array([10.0, 0.0])
    assert np.allclose(np.linalg.norm(ends - centre, axis=1), 10.0, atol=1e-4)
    line = load(f'<path d="M 0 0 A 0 5 0 0 1 20 0" {STROKE}/>')
    np.testing.assert_allclose(stroke_ctrl(line)[0], third((0, 0), (20, 0)), atol=1e-4)


def test_malformed_path_data_is_drawn_up_to_the_error():
    sketch = load(f'<path d="M 0 0 L 10 0 L 10 10 X 5 5" {STROKE}/>')
    assert sketch.num_segments == 2
    assert any("bad path data" in w for w in sketch.warnings)


# ------------------------------------------------------------------------------------------ shapes
def test_line_polyline_polygon():
    sketch = load(
        f'<line x1="0" y1="0" x2="30" y2="40" {STROKE}/>'
        f'<polyline points="0,50 10,50 10,60" {STROKE}/>'
        f'<polygon points="20 50, 30 50, 30 60" {STROKE}/>'
        f'<polygon points="40,50 50,50 50,60 40,50" {STROKE}/>'
    )
    assert [s.closed for s in sketch.strokes] == [False, False, True, True]
    assert [s.segment_count for s in sketch.strokes] == [1, 2, 3, 3]
    np.testing.assert_allclose(stroke_ctrl(sketch, 0)[0], third((0, 0), (30, 40)), atol=1e-4)
    np.testing.assert_allclose(anchors(sketch, 1), [(0, 50), (10, 50), (10, 60)], atol=1e-4)
    np.testing.assert_allclose(anchors(sketch, 2), [(20, 50), (30, 50), (30, 60), (20, 50)], atol=1e-4)
    assert [s.element for s in sketch.strokes] == ["line", "polyline", "polygon", "polygon"]


def test_rect_plain_and_rounded():
    plain = load(f'<rect x="10" y="20" width="30" height="40" {STROKE}/>')
    assert plain.strokes[0].closed and plain.num_segments == 4 and plain.num_points == 12
    np.testing.assert_allclose(anchors(plain), [(10, 20), (40, 20), (40, 60), (10, 60), (10, 20)], atol=1e-4)
    rounded = load(f'<rect x="10" y="20" width="30" height="40" rx="5" {STROKE}/>')  # ry follows rx
    expected = [(15, 20), (35, 20), (40, 25), (40, 55), (35, 60), (15, 60), (10, 55), (10, 25), (15, 20)]
    np.testing.assert_allclose(anchors(rounded), expected, atol=1e-4)
    corner = stroke_ctrl(rounded)[1]
    k = 5 * KAPPA
    np.testing.assert_allclose(corner, [(35, 20), (35 + k, 20), (40, 25 - k), (40, 25)], atol=1e-4)
    # radii larger than half the sides are clamped: a 20 x 10 rect with rx=50 is an ellipse, 4 arcs
    pill = load(f'<rect x="0" y="0" width="20" height="10" rx="50" {STROKE}/><line x2="250" y1="50" y2="50" {STROKE}/>')
    np.testing.assert_allclose(anchors(pill), [(10, 0), (20, 5), (10, 10), (0, 5), (10, 0)], atol=1e-4)


def test_circle_and_ellipse_are_four_quarter_arcs_when_small():
    # a long line makes the circle small on the canvas, so four quarter pieces are accurate enough
    sketch = load(f'<line x1="0" y1="0" x2="250" y2="0" {STROKE}/><circle cx="50" cy="50" r="10" {STROKE}/>'
                  f'<ellipse cx="100" cy="50" rx="20" ry="10" {STROKE}/>')
    circle = stroke_ctrl(sketch, 1)
    assert circle.shape[0] == 4 and sketch.strokes[1].closed
    k = 10 * KAPPA
    np.testing.assert_allclose(circle[0], [(60, 50), (60, 50 + k), (50 + k, 60), (50, 60)], atol=1e-4)
    np.testing.assert_allclose(anchors(sketch, 1), [(60, 50), (50, 60), (40, 50), (50, 40), (60, 50)], atol=1e-4)
    ellipse = stroke_ctrl(sketch, 2)
    np.testing.assert_allclose(ellipse[0], [(120, 50), (120, 50 + 10 * KAPPA), (100 + 20 * KAPPA, 60), (100, 60)], atol=1e-4)


def test_large_circle_gets_more_pieces_never_over_90_degrees():
    sketch = load(f'<circle cx="128" cy="128" r="120" {STROKE}/>')
    ends = anchors(sketch)
    angles = np.unwrap(np.arctan2(ends[:, 1] - 128, ends[:, 0] - 128))
    assert sketch.num_segments % 4 == 0 and sketch.num_segments > 4
    assert np.all(np.abs(np.diff(angles)) <= math.pi / 2 + 1e-9)


# ------------------------------------------------------------------------------------------ transforms
@pytest.mark.parametrize(
    "transform, expected",
    [
        ("translate(10 20) scale(2)", [(12, 20), (14, 20)]),
        ("translate(10)", [(11, 0), (12, 0)]),
        ("scale(2, 3)", [(2, 0), (4, 0)]),
        ("rotate(90)", [(0, 1), (0, 2)]),
        ("rotate(90 1 0)", [(1, 0), (1, 1)]),
        ("skewY(45)", [(1, 1), (2, 2)]),
        ("matrix(1 2 3 4 5 6)", [(6, 8), (7, 10)]),
    ],
)
def test_transforms_are_flattened(transform, expected):
    sketch = load(f'<g transform="{transform}"><path d="M 1 0 L 2 0" {STROKE}/></g>')
    np.testing.assert_allclose(anchors(sketch), expected, atol=1e-4)


def test_nested_groups_compose_and_skew_x():
    sketch = load(
        f'<g transform="translate(100 0)"><g transform="skewX(45)"><g transform="scale(2)">'
        f'<path d="M 0 1 L 1 1" {STROKE}/></g></g></g>'
    )
    np.testing.assert_allclose(anchors(sketch), [(102, 2), (104, 2)], atol=1e-4)


def test_stroke_width_scales_with_the_transform():
    sketch = load(
        f'<g transform="scale(2)"><path d="M 0 0 L 10 0" {STROKE} stroke-width="3"/></g>'
        f'<g transform="scale(4 1)"><path d="M 0 10 L 10 10" {STROKE} stroke-width="3"/></g>'
        f'<path d="M 0 20 L 10 20" {STROKE} stroke-width="3" vector-effect="non-scaling-stroke" transform="scale(5)"/>'
    )
    source_widths = [s.style.source_width for s in sketch.strokes]
    np.testing.assert_allclose(source_widths, [6.0, 6.0, 3.0], atol=1e-9)  # sqrt(|det|) for non-uniform scales
    np.testing.assert_allclose([s.style.width for s in sketch.strokes], np.array(source_widths) * sketch.mapping.scale)


# ------------------------------------------------------------------------------------------ document frame
def test_fit_viewbox_keeps_the_document_frame():
    body = '<path d="M 100 100 C 110 90 120 110 130 100" stroke="black" stroke-width="3" fill="none"/>'
    content = load(body)
    framed = load(body, fit="viewbox")
    # the 256-unit page onto a 256-px canvas: coordinates and widths unchanged
    assert framed.mapping.scale == 1.0 and framed.mapping.offset_x == 0.0 and framed.mapping.offset_y == 0.0
    assert framed.points[0].tolist() == [100.0, 100.0] and framed.strokes[0].style.width == 3.0
    assert content.strokes[0].style.width > 20  # tight bounds blow the small drawing up
    half = load(body, fit="viewbox", canvas_size=128)
    assert half.mapping.scale == 0.5 and half.strokes[0].style.width == 1.5
    # a non-square viewBox is centred like a browser's xMidYMid meet
    wide = load(body, attrs='viewBox="0 0 512 256"', fit="viewbox")
    assert wide.mapping.scale == 0.5 and wide.mapping.offset_y == 64.0
    assert np.allclose(source_points(wide), source_points(content), atol=1e-4)
    # drawing outside the frame is kept but named
    outside = load('<path d="M -50 10 L 60 10" stroke="black"/>', fit="viewbox")
    assert any("outside its viewBox" in w for w in outside.warnings)
    assert not any("outside" in w for w in framed.warnings)
    with pytest.raises(ConfigError, match="fit"):
        load(body, fit="page")


@pytest.mark.parametrize("path", corpus_files()[:3], ids=lambda p: p.stem)
def test_corpus_keeps_its_stroke_width_with_fit_viewbox(path):
    sketch = load_sketch(path, fit="viewbox")
    widths = {round(stroke.style.source_width * sketch.mapping.scale, 6) for stroke in sketch.strokes}
    assert {round(stroke.style.width, 6) for stroke in sketch.strokes} == widths
    assert sketch.mapping.scale == pytest.approx(256 / max(sketch.mapping.view_box[2:]))


def test_view_box_with_offset_and_non_square_aspect():
    sketch = load(f'<path d="M -50 -20 L 150 80" {STROKE}/>', attrs='viewBox="-50 -20 200 100" width="10cm" height="5cm"')
    mapping = sketch.mapping
    assert mapping.view_box == (-50.0, -20.0, 200.0, 100.0)
    assert (mapping.width, mapping.height) == ("10cm", "5cm")
    np.testing.assert_allclose(anchors(sketch), [(-50, -20), (150, 80)], atol=1e-4)
    # the longer side fits the canvas minus the margin, the drawing is centred
    assert mapping.scale == pytest.approx(256 * 0.9 / 200)
    canvas = sketch.points.numpy()
    np.testing.assert_allclose(canvas[[0, -1]], [(12.8, 128 - 50 * 1.152), (243.2, 128 + 50 * 1.152)], atol=1e-3)


@pytest.mark.parametrize(
    "width, pixels",
    [("100", 100.0), ("100px", 100.0), ("25.4mm", 96.0), ("2.54cm", 96.0), ("1in", 96.0), ("72pt", 96.0), ("6pc", 96.0), ("6em", 96.0)],
)
def test_width_and_height_units_without_view_box(width, pixels):
    sketch = load(f'<path d="M 10 10 L 20 20" {STROKE}/>', attrs=f'width="{width}" height="{width}"')
    assert sketch.mapping.view_box == pytest.approx((0.0, 0.0, pixels, pixels))
    assert sketch.mapping.width == (width if not width.endswith("em") else "96")


def test_percent_size_and_no_size_frame_the_drawing():
    sketch = load(f'<path d="M 10 10 L 30 20" {STROKE} stroke-width="2"/>', attrs='width="100%" height="100%"')
    assert sketch.mapping.width is None
    min_x, min_y, w, h = sketch.mapping.view_box
    assert min_x < 10 and min_y < 10 and min_x + w > 30 and min_y + h > 20


def test_lengths_with_units_in_attributes_and_stroke_width():
    sketch = load(f'<line x1="0" y1="0" x2="1in" y2="0" stroke="black" stroke-width="1mm"/><circle cx="50%" cy="0" r="1" {STROKE}/>',
                  attrs='viewBox="0 0 200 100"')
    np.testing.assert_allclose(anchors(sketch, 0), [(0, 0), (96, 0)], atol=1e-4)
    assert sketch.strokes[0].style.source_width == pytest.approx(96 / 25.4)
    np.testing.assert_allclose(anchors(sketch, 1)[0], (101, 0), atol=1e-4)  # cx = 50% of the viewBox width


def test_nested_svg_viewport():
    sketch = load(f'<svg x="10" y="10" width="100" height="100" viewBox="0 0 10 10"><path d="M 0 0 L 10 0" {STROKE}/></svg>')
    np.testing.assert_allclose(anchors(sketch), [(10, 10), (110, 10)], atol=1e-4)
    assert sketch.strokes[0].style.source_width == pytest.approx(10.0)


# ------------------------------------------------------------------------------------------ use
def test_use_of_a_path_with_x_y_and_transform():
    body = (
        '<defs><path id="p" d="M 0 0 L 10 0"/></defs>'
        '<use href="#p" x="5" y="7" transform="translate(100 0)" stroke="red" fill="none" stroke-width="2"/>'
        '<use xlink:href="#p" y="50" stroke="blue" fill="none"/>'
    )
    sketch = load(body)
    assert sketch.num_strokes == 2
    np.testing.assert_allclose(anchors(sketch, 0), [(105, 7), (115, 7)], atol=1e-4)
    np.testing.assert_allclose(anchors(sketch, 1), [(0, 50), (10, 50)], atol=1e-4)
    assert [s.style.color for s in sketch.strokes] == ["#ff0000", "#0000ff"]  # styles inherited from the <use>
    assert sketch.strokes[0].element == "path#p"
    assert not sketch.warnings  # <defs> content drawn through <use> is not reported as skipped


def test_use_of_a_symbol_and_unresolved_uses_warn():
    body = (
        '<symbol id="s" viewBox="0 0 10 10"><path d="M 0 0 L 10 10" stroke="black"/></symbol>'
        '<use href="#s" x="20" y="20" width="50" height="50"/>'
        '<use href="#missing"/><use href="other.svg#a"/>'
        '<g id="loop"><use href="#loop"/></g>'
    )
    sketch = load(body)
    np.testing.assert_allclose(anchors(sketch), [(20, 20), (70, 70)], atol=1e-4)
    text = " ".join(sketch.warnings)
    assert "does not exist" in text and "external" in text and "contains the <use> itself" in text


# ------------------------------------------------------------------------------------------ styles
def test_styles_from_attributes_style_and_css_with_inheritance():
    body = (
        "<style>path { stroke-width: 5 } .a { stroke: #123456 } #b { stroke: rgb(255, 0, 0) } g.c > path { stroke-linecap: round }"
        " .imp { stroke: green !important }</style>"
        '<g stroke="blue" stroke-width="2" stroke-linejoin="bevel" fill="none" class="c">'
        '<path d="M 0 0 L 10 0"/>'  # inherits blue; css width 5 beats the inherited 2
        '<path class="a" d="M 0 10 L 10 10"/>'
        '<path class="a" id="b" d="M 0 20 L 10 20"/>'  # id beats class
        '<path class="a" d="M 0 30 L 10 30" style="stroke:#abc; stroke-width:7"/>'  # style attribute beats css
        '<path class="imp" d="M 0 40 L 10 40" style="stroke:black"/>'  # !important beats style attribute
        '<path d="M 0 50 L 10 50" stroke="yellow"/>'  # presentation attribute loses to nothing here
        "</g>"
    )
    sketch = load(body)
    assert [s.style.color for s in sketch.strokes] == ["#0000ff", "#123456", "#ff0000", "#aabbcc", "#008000", "#ffff00"]
    assert [s.style.source_width for s in sketch.strokes] == [5, 5, 5, 7, 5, 5]
    assert all(s.style.linejoin == "bevel" and s.style.linecap == "round" for s in sketch.strokes)


def test_colour_forms_opacity_and_current_color():
    body = (
        '<g opacity="0.5" color="#00ff00">'
        '<path d="M 0 0 L 10 0" stroke="cornflowerblue" stroke-opacity="0.5" fill="none"/>'
        '<path d="M 0 10 L 10 10" stroke="currentColor" fill="none"/>'
        '<path d="M 0 20 L 10 20" stroke="rgba(10, 20, 30, 0.25)" fill="none"/>'
        '<path d="M 0 30 L 10 30" stroke="#f008" fill="none"/>'
        "</g>"
        '<path d="M 0 40 L 10 40" stroke="url(#grad)" fill="none"/>'
        '<linearGradient id="grad"><stop offset="0" stop-color="#336699"/></linearGradient>'
    )
    sketch = load(body)
    styles = [s.style for s in sketch.strokes]
    assert [s.color for s in styles] == ["#6495ed", "#00ff00", "#0a141e", "#ff0000", "#336699"]
    np.testing.assert_allclose([s.opacity for s in styles], [0.25, 0.5, 0.125, 0.5 * 0x88 / 255, 1.0], atol=1e-6)
    assert any("gradient" in w for w in sketch.warnings)


def test_css_class_fill_becomes_an_outline_with_a_warning():
    body = '<defs><style>.c{fill:#010101;}</style></defs><path class="c" d="M 0 0 L 10 0 L 10 10 Z"/>'
    sketch = load(body)
    style = sketch.strokes[0].style
    assert style.color == "#010101" and style.width == pytest.approx(FILL_OUTLINE_WIDTH_PX)
    assert style.source_width == pytest.approx(FILL_OUTLINE_WIDTH_PX / sketch.mapping.scale)
    assert any("outline" in w for w in sketch.warnings)
    both = load('<path d="M 0 0 L 10 0 L 10 10 Z" stroke="black" fill="red"/>')
    assert both.strokes[0].style.color == "#000000" and any("fill ignored" in w for w in both.warnings)


def test_hidden_and_not_drawn_elements_are_skipped_with_warnings():
    body = (
        f'<path d="M 0 0 L 10 0" {STROKE}/>'
        f'<path d="M 0 10 L 10 10" {STROKE} display="none"/>'
        f'<g style="visibility:hidden"><path d="M 0 20 L 10 20" {STROKE}/><path d="M 0 30 L 10 30" {STROKE} visibility="visible"/></g>'
        f'<defs><path id="unused" d="M 0 40 L 10 40" {STROKE}/></defs>'
        f'<text x="0" y="50">hello</text><image href="x.png" width="10" height="10"/>'
        f'<clipPath id="c"><rect width="5" height="5"/></clipPath><mask id="m"><rect width="5" height="5"/></mask>'
        f'<symbol id="s"><path d="M 0 60 L 10 60" {STROKE}/></symbol>'
    )
    sketch = load(body)
    assert sketch.num_strokes == 2
    np.testing.assert_allclose(anchors(sketch, 1), [(0, 30), (10, 30)], atol=1e-4)
    text = " | ".join(sketch.warnings)
    for fragment in ("display:none", "visibility:hidden", "<defs>", "<text>", "<image>", "<clipPath>", "<mask>", "<symbol>"):
        assert fragment in text, fragment


def test_linecap_linejoin_and_defaults():
    sketch = load(
        '<path d="M 0 0 L 10 0" stroke="black"/>'
        '<path d="M 0 10 L 10 10" stroke="black" stroke-linecap="square" stroke-linejoin="round"/>'
    )
    assert (sketch.strokes[0].style.linecap, sketch.strokes[0].style.linejoin) == ("butt", "miter")
    assert (sketch.strokes[1].style.linecap, sketch.strokes[1].style.linejoin) == ("square", "round")


# ------------------------------------------------------------------------------------------ arcs
ARC_CASES = [
    ("M 10 128 A 118 118 0 1 1 246 128", "translate(0 0)"),  # a canvas-wide half circle
    ("M 20 40 A 120 60 30 1 0 230 200", "translate(0 0)"),  # rotated ellipse, large arc
    ("M 20 100 A 80 40 -20 0 1 200 120", "skewX(25) scale(1 1.5)"),  # under a skew and stretch
]


@pytest.mark.parametrize("data, transform", ARC_CASES)
def test_arc_pieces_stay_within_the_error_bound(data, transform):
    from scipy.spatial import cKDTree
    from svgpathtools import parse_path, parse_transform

    sketch = load(f'<path d="{data}" {STROKE} transform="{transform}"/>')
    # independent reference: svgpathtools' exact elliptical arc, sampled densely, mapped to the canvas
    arc = parse_path(data)[0]
    true = np.asarray(arc.point(np.linspace(0, 1, 200001)))
    matrix = parse_transform(transform)
    true_xy = np.stack([true.real, true.imag], 1) @ matrix[:2, :2].T + matrix[:2, 2]
    true_canvas = sketch.mapping.to_canvas(torch.from_numpy(true_xy)).numpy()
    ctrl = segment_control_points(sketch.points.double(), sketch.segments)
    ours = cubic_points(ctrl, torch.linspace(0, 1, 10001, dtype=torch.float64)).reshape(-1, 2).numpy()
    spacing = max(np.linalg.norm(np.diff(true_canvas, axis=0), axis=1).max(), np.linalg.norm(np.diff(ours, axis=0), axis=1).max())
    assert spacing < 0.02
    # both directed distances between the point sets (a Hausdorff distance, overestimated by spacing / 2)
    error = max(cKDTree(true_canvas).query(ours)[0].max(), cKDTree(ours).query(true_canvas)[0].max())
    assert 1e-6 < error < 0.05 and error < ARC_TOLERANCE_PX + spacing / 2
    # every piece spans at most a quarter turn of the ellipse's parameter: 4 or more pieces for > 180°
    assert sketch.num_segments >= math.ceil(abs(arc.delta) / 90 - 1e-9)


def test_arc_error_would_exceed_the_bound_with_one_piece_per_quarter():
    """The bound is met because of the extra pieces: a 230 px wide circle needs more than four."""
    sketch = load(f'<circle cx="0" cy="0" r="100" {STROKE}/>')
    radius_px = 100 * sketch.mapping.scale
    assert radius_px * 2.7e-4 > ARC_TOLERANCE_PX and sketch.num_segments == 8


# ------------------------------------------------------------------------------------------ subdivision
def test_max_segment_length_splits_long_cubics_without_changing_the_shape():
    body = f'<path d="M 10 10 C 200 10 10 200 240 240" {STROKE}/><path d="M 10 200 L 20 200" {STROKE}/>'
    coarse = load(body)
    fine = load(body, max_segment_length=20.0)
    lengths = segment_lengths(fine)
    assert float(lengths.max()) <= 20.0 + 1e-6
    assert fine.num_segments > coarse.num_segments and fine.num_strokes == coarse.num_strokes
    assert fine.strokes[1].segment_count == 1  # already short: untouched
    rows = fine.stroke_segments(0)
    assert torch.equal(rows[1:, 0], rows[:-1, 3])  # joints still shared
    t = torch.linspace(0, 1, 50, dtype=torch.float64)
    original = segment_control_points(coarse.points.double(), coarse.stroke_segments(0))
    dense = cubic_points(original, torch.linspace(0, 1, 20001, dtype=torch.float64))
    ours = cubic_points(segment_control_points(fine.points.double(), rows), t).reshape(-1, 2)
    from scipy.spatial import cKDTree

    assert cKDTree(dense.reshape(-1, 2).numpy()).query(ours.numpy())[0].max() < 0.05


def test_option_validation():
    with pytest.raises(ConfigError):
        load(f'<path d="M 0 0 L 1 1" {STROKE}/>', canvas_size=0)
    with pytest.raises(ConfigError):
        load(f'<path d="M 0 0 L 1 1" {STROKE}/>', max_segment_length=-1.0)
    with pytest.raises(ConfigError, match="max_segment_length"):
        load(f'<path d="M 0 0 L 255 255" {STROKE}/>', max_segment_length=0.001)


# ------------------------------------------------------------------------------------------ round trips
FEATURES = svg(
    '<style>.thick{stroke-width:4} #blue{stroke:#00f}</style>'
    '<defs><path id="wave" d="M0 0 q 10 -10 20 0 t 20 0"/></defs>'
    '<g transform="translate(10 10) rotate(15 50 50)" stroke="black" fill="none" stroke-width="2" stroke-linecap="round">'
    f'<path d="{ABSOLUTE}"/><path class="thick" d="M 170 0 A 20 10 30 0 1 210 20 a 15 15 0 1 0 20 20"/>'
    '<rect x="120" y="100" width="40" height="30" rx="8"/><circle id="blue" cx="30" cy="90" r="18"/>'
    '<polyline points="70,120 80,110 90,125 100,108"/><polygon points="120,150 150,150 135,175"/></g>'
    '<use href="#wave" x="140" y="200" stroke="purple" fill="none" stroke-width="1.5" transform="scale(1.1)"/>',
    attrs='viewBox="-20 -10 280 240" width="140mm" height="120mm"',
)


def _round_trip(sketch):
    return sketch_from_svg(sketch_to_svg(sketch, coordinates="source"))


def _assert_same_sketch(a, b):
    """Same topology, styles and points (to 1e-4 in the file's own units; each load fits its own canvas)."""
    assert torch.equal(a.segments, b.segments)
    assert [s.closed for s in a.strokes] == [s.closed for s in b.strokes]
    np.testing.assert_allclose(source_points(a), source_points(b), atol=1e-4, rtol=0)
    torch.testing.assert_close(a.points, b.points, atol=1e-4 * max(1.0, 2 * a.mapping.scale), rtol=0)
    np.testing.assert_allclose(a.stroke_widths.numpy(), b.stroke_widths.numpy(), atol=1e-4)
    assert a.mapping.view_box == pytest.approx(b.mapping.view_box)


def test_round_trip_reproduces_points_and_renders_like_the_input():
    sketch = sketch_from_svg(FEATURES)
    back = _round_trip(sketch)
    _assert_same_sketch(sketch, back)
    original = render_svg(FEATURES, 256).astype(np.float32) / 255
    written = render_svg(sketch_to_svg(sketch, coordinates="source"), 256).astype(np.float32) / 255
    assert original.shape == written.shape
    difference = np.abs(original - written).mean(axis=-1)
    assert difference.mean() < 0.005 and np.percentile(difference, 99.5) < 0.25


def test_round_trip_in_canvas_coordinates():
    sketch = sketch_from_svg(FEATURES, canvas_size=128)
    back = sketch_from_svg(sketch_to_svg(sketch, coordinates="canvas"), canvas_size=128)
    assert torch.equal(back.segments, sketch.segments)
    torch.testing.assert_close(back.points, sketch.points, atol=1e-3, rtol=0)


@pytest.mark.parametrize("path", example_files() + corpus_files(), ids=lambda p: p.name)
def test_round_trip_of_examples_and_corpus(path):
    sketch = load_sketch(path)
    _assert_same_sketch(sketch, _round_trip(sketch))


# ------------------------------------------------------------------------------------------ files
def test_gzipped_svgz_loads(tmp_path):
    file = tmp_path / "a.svgz"
    file.write_bytes(gzip.compress(svg(f'<path d="M 0 0 L 10 10" {STROKE}/>').encode()))
    assert load_sketch(file).num_strokes == 1


def test_flat_entity_declarations_of_editors_are_allowed():
    text = ('<?xml version="1.0"?><!DOCTYPE svg [ <!ENTITY ns_svg "http://www.w3.org/2000/svg"> ]>'
            f'<svg xmlns="&ns_svg;" viewBox="0 0 10 10"><path d="M 0 0 L 10 10" {STROKE}/></svg>')
    assert sketch_from_svg(text).num_strokes == 1


def test_svg_without_namespace_and_switch_and_unknown_elements():
    text = (
        f'<svg viewBox="0 0 10 10"><switch><foreignObject/><path d="M 0 0 L 10 10" {STROKE}/>'
        f'<path d="M 0 5 L 1 1" {STROKE}/></switch><blink/></svg>'
    )
    sketch = sketch_from_svg(text)
    assert sketch.num_strokes == 1 and any("unknown element <blink>" in w for w in sketch.warnings)


FIGMA = (
    '<svg width="256" height="256" viewBox="0 0 256 256" fill="none" xmlns="http://www.w3.org/2000/svg">'
    '<g clip-path="url(#clip0_1_2)"><rect width="256" height="256" fill="white"/>'
    '<path d="M40 200C80 120 160 120 210 60" stroke="black" stroke-width="3" stroke-linecap="round"/>'
    '<path d="M60 60H180V100H60V60Z" stroke="#1E1E1E" stroke-width="2"/></g>'
    '<defs><clipPath id="clip0_1_2"><rect width="256" height="256" fill="white"/></clipPath></defs></svg>'
)
INKSCAPE = (
    '<?xml version="1.0" encoding="UTF-8" standalone="no"?>'
    '<svg width="210mm" height="297mm" viewBox="0 0 210 297" xmlns="http://www.w3.org/2000/svg"'
    ' xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" xmlns:sodipodi="http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd">'
    '<sodipodi:namedview id="nv" pagecolor="#ffffff" inkscape:document-units="mm"/><defs id="defs2"/>'
    '<g inkscape:label="Layer 1" inkscape:groupmode="layer" id="layer1" transform="translate(-12.5,-30)">'
    '<path style="fill:none;stroke:#000000;stroke-width:0.8;stroke-linecap:round;stroke-linejoin:round;stroke-opacity:1"'
    ' d="m 50.2,80.1 c 10.5,-20 30.1,-25 45.7,-5.3 15.6,19.7 25,40 10,55 z" id="path1" sodipodi:nodetypes="cccc"/>'
    '<ellipse style="fill:none;stroke:#ff0000;stroke-width:0.5" id="e1" cx="120" cy="150" rx="20" ry="10"/></g></svg>'
)
ILLUSTRATOR = (
    '<?xml version="1.0" encoding="utf-8"?>'
    '<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd" ['
    '<!ENTITY ns_extend "http://ns.adobe.com/Extensibility/1.0/"><!ENTITY ns_ai "http://ns.adobe.com/AdobeIllustrator/10.0/">]>'
    '<svg version="1.1" xmlns:x="&ns_extend;" xmlns:i="&ns_ai;" xmlns="http://www.w3.org/2000/svg"'
    ' xmlns:xlink="http://www.w3.org/1999/xlink" x="0px" y="0px" width="400px" height="300px" viewBox="0 0 400 300">'
    '<style type="text/css">.st0{fill:none;stroke:#000000;stroke-width:3;stroke-miterlimit:10;}</style>'
    '<switch><foreignObject requiredExtensions="&ns_ai;" x="0" y="0" width="1" height="1"><i:pgfRef xlink:href="#pgf"/>'
    '</foreignObject><g i:extraneous="self"><path class="st0" d="M50,250c50-100,150-150,300-100"/>'
    '<polyline class="st0" points="60,60 120,90 180,60 "/></g></switch></svg>'
)


@pytest.mark.parametrize(
    "text, strokes, colors, warning",
    [
        (FIGMA, [False, True], ["#000000", "#1e1e1e"], "white-filled <rect>"),  # the white background is not a stroke
        (INKSCAPE, [True, True], ["#000000", "#ff0000"], None),
        (ILLUSTRATOR, [False, False], ["#000000", "#000000"], None),
    ],
    ids=["figma", "inkscape", "illustrator"],
)
def test_editor_exports(text, strokes, colors, warning):
    sketch = sketch_from_svg(text)
    assert [s.closed for s in sketch.strokes] == strokes
    assert [s.style.color for s in sketch.strokes] == colors
    if warning is None:
        assert not sketch.warnings
    else:
        assert any(warning in w for w in sketch.warnings)
    assert torch.equal(sketch.segments, _round_trip(sketch).segments)


BOMB = (
    '<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">'
    '<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>'
    '<svg xmlns="http://www.w3.org/2000/svg"><text>&lol3;</text><path d="M 0 0 L 1 1" stroke="black"/></svg>'
)
USE_BOMB = svg(
    '<path id="u0" d="M 0 0 L 1 1" stroke="black"/>'
    + "".join(f'<g id="u{k + 1}">' + f'<use href="#u{k}"/>' * 10 + "</g>" for k in range(7))
)
DEEP = svg("<g>" * 300 + f'<path d="M 0 0 L 1 1" {STROKE}/>' + "</g>" * 300)


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "file not found"),
        (b"", "empty"),
        (b"  \n\t ", "empty"),
        (bytes(range(256)) * 8, "binary"),
        (b"\x89PNG\r\n\x1a\n" + bytes(100), "PNG image"),
        (b"hello, this is plain text", "not XML"),
        (b"<svg xmlns='http://www.w3.org/2000/svg'><path d='M 0 0 L 1 1'", "not well-formed XML"),
        (b"<html><body/></html>", "not SVG"),
        (b"<svg xmlns='http://example.com/not-svg'/>", "not SVG"),
        (BOMB.encode(), "entity-expansion bomb"),
        (b'<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
         b'<svg xmlns="http://www.w3.org/2000/svg">&x;</svg>', "external"),
        (svg("<text>only text</text>").encode(), "no drawable strokes"),
        (svg('<path d="M 0 0 L 1 1"/>').encode(), "no drawable strokes"),  # fill of a line-only path is empty
        (svg(f'<path d="M 0 0 L NaN 1" {STROKE}/>').encode(), "NaN"),
        (svg(f'<path d="M 0 0 L 1e999 1" {STROKE}/>').encode(), "infinite"),
        (svg(f'<circle cx="nan" cy="0" r="1" {STROKE}/>').encode(), "NaN"),
        (svg(f'<g transform="scale(inf)"><path d="M 0 0 L 1 1" {STROKE}/></g>').encode(), "NaN or infinite"),
        (svg(f'<path d="M 0 0 L 1e15 1" {STROKE}/>').encode(), "absurdly large"),
        (svg(f'<polyline points="{" ".join(["0,0 1,1"] * 100_001)}" {STROKE}/>').encode(), "more than 200000 segments"),
        (USE_BOMB.encode(), "<use> bomb"),
        (DEEP.encode(), "deep"),
    ],
    ids=lambda value: value if isinstance(value, str) else None,
)
def test_bad_input_raises_svg_error(tmp_path, content, message):
    file = tmp_path / "bad.svg"
    if content is not None:
        file.write_bytes(content)
    with pytest.raises(SVGError, match=message) as caught:
        load_sketch(file)
    assert "\n" not in str(caught.value)


def test_folder_and_oversized_file_raise(tmp_path):
    with pytest.raises(SVGError, match="folder"):
        load_sketch(tmp_path)
    big = tmp_path / "big.svg"
    with big.open("wb") as handle:  # sparse: costs no disk
        handle.truncate(51 * 1024 * 1024)
    with pytest.raises(SVGError, match="too large"):
        load_sketch(big)


# ------------------------------------------------------------------------------------------ corpus and examples
def test_corpus_loads(corpus):
    for path in corpus:
        sketch = load_sketch(path)
        assert sketch.num_strokes > 0 and torch.isfinite(sketch.points).all(), path.name
        ends = sketch.points[sketch.segments[:, [0, 3]].reshape(-1)]  # on the curve, so inside the fitted box
        assert ends.min() >= 0.05 * 256 - 1e-3 and ends.max() <= 0.95 * 256 + 1e-3, path.name
    surfer = next((p for p in corpus if p.name == "surfer-01.svg"), None)
    if surfer is not None:  # styled through a CSS class: filled shapes drawn as outlines
        sketch = load_sketch(surfer)
        assert sketch.num_strokes == 7 and all(s.closed for s in sketch.strokes)
        assert sketch.strokes[0].style.color == "#010101" and any("outline" in w for w in sketch.warnings)


def test_examples_are_clean_stroke_sketches_with_prompts():
    files = example_files()
    assert len(files) >= 6
    prompts = json.loads((EXAMPLES / "prompts.json").read_text())
    for path in files:
        sketch = load_sketch(path)
        assert not sketch.warnings, (path.name, sketch.warnings)
        assert 10 <= sketch.num_strokes <= 25, path.name
        assert sketch.mapping.view_box == (0.0, 0.0, 256.0, 256.0)
        assert all(s.style.color == "#000000" and s.style.source_width == 3.0 for s in sketch.strokes)
        assert prompts.get(path.name), path.name
