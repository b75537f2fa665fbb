"""Hostile and odd input, one test per class of issue 19, and the regression files of the fuzz test.

Every file in ``tests/data/hostile/`` says what must happen to it in a comment:
``<!-- expect: loads -->`` (then every value of the sketch is finite) or
``<!-- expect: refused: WORDS -->`` (a one-line :class:`~sketchmotion.errors.SVGError` containing
WORDS). A failure the fuzz test (``tests/test_fuzz_svg.py``) finds is added there as a new file.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from xml.etree.ElementTree import Element

import numpy as np
import pytest
from conftest import EXAMPLES, ROOT
from hypothesis import given
from hypothesis import strategies as st
from sketchmotion_cli.app import app
from test_fuzz_svg import SHORT, assert_finite_sketch, load_checked, reject_constant
from typer.testing import CliRunner

from sketchmotion.errors import OutputPathError, SVGError
from sketchmotion.io import atomic_dir, atomic_path, atomic_write_text
from sketchmotion.svg.curves import EllipticalArc, arc_from_endpoints, line_to_cubic
from sketchmotion.svg.pathdata import parse_path_data
from sketchmotion.svg.reader import sketch_from_svg
from sketchmotion.svg.style import StyleSheet, parse_color

HOSTILE = Path(__file__).parent / "data" / "hostile"
HOSTILE_FILES = sorted(HOSTILE.glob("*.svg"))
EXPECT_RE = re.compile(rb"<!-- expect: (loads|refused)(?:: (.*?))? -->")
NS = 'xmlns="http://www.w3.org/2000/svg"'


def svg(body: str, attrs: str = 'viewBox="0 0 100 100"') -> bytes:
    return f"<svg {NS} {attrs}>{body}</svg>".encode()


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def one_line_error(result, code: int = 2) -> str:
    """The CLI failed with ``code`` and one red line on stderr (no traceback); returns the line."""
    assert result.exit_code == code, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    assert "Traceback" not in result.output
    return lines[0]


# ------------------------------------------------------------------------------------------ regression files
def test_every_hostile_file_says_what_to_expect():
    assert len(HOSTILE_FILES) >= 10
    for path in HOSTILE_FILES:
        assert EXPECT_RE.search(path.read_bytes()), f"{path.name} has no '<!-- expect: ... -->' comment"


@pytest.mark.parametrize("path", HOSTILE_FILES, ids=[path.stem for path in HOSTILE_FILES])
def test_hostile_file(path):
    data = path.read_bytes()
    outcome, words = EXPECT_RE.search(data).groups()
    sketch, message = load_checked(data, source=path.name)
    if outcome == b"loads":
        assert sketch is not None, message
        assert_finite_sketch(sketch)
    else:
        assert message is not None, f"{path.name} loaded; it must be refused"
        assert words.decode() in message and path.name in message


@pytest.mark.parametrize("name", ["rgba-nan", "encoding-utf7", "stroke-width-unit-overflow"])
def test_inspect_json_is_strict_or_a_one_line_error(runner, name):
    """``inspect --json`` prints strict JSON (no NaN/Infinity) or fails with exit 2 and one line."""
    result = runner.invoke(app, ["inspect", str(HOSTILE / f"{name}.svg"), "--json"])
    if result.exit_code == 0:
        facts = json.loads(result.stdout, parse_constant=reject_constant)
        assert facts["strokes"] >= 1
    else:
        one_line_error(result)


# ------------------------------------------------------------------------------------------ CSS matching
def test_css_matching_is_linear_in_the_nesting():
    """The issue's case (K=8 over 40 groups took > 20 s) and a far larger one, each well under a second."""
    for compounds, depth in ((8, 40), (30, 190)):
        selector = "nomatch " + " ".join(["g"] * compounds) + " path"
        body = f"<style>{selector}{{stroke:red}}</style>" + "<g>" * depth + '<path d="M0 0 L9 9" stroke="black"/>' + "</g>" * depth
        start = time.perf_counter()
        sketch = sketch_from_svg(svg(body))
        assert time.perf_counter() - start < 1.0
        assert sketch.strokes[0].style.color == "#000000"


def _backtracking_matches(parts, idx, element, ancestors, local_name) -> bool:
    """The former matcher (exponential, but plainly right): the reference for the linear one."""
    compound, relation = parts[idx]
    if not compound.matches(element, local_name(element)):
        return False
    if idx + 1 == len(parts):
        return True
    if relation == ">":
        return bool(ancestors) and _backtracking_matches(parts, idx + 1, ancestors[-1], ancestors[:-1], local_name)
    return any(_backtracking_matches(parts, idx + 1, ancestors[up], ancestors[:up], local_name) for up in range(len(ancestors) - 1, -1, -1))


TAGS = st.sampled_from(["g", "path", "a", "svg"])
CLASSES = st.sampled_from(["", "a", "b", "a b"])
COMPOUNDS = st.sampled_from(["g", "path", "a", "*", ".a", ".b", "g.a", "path.b", "#n1", "g#n0", ">"])


@SHORT
@given(st.lists(st.tuples(TAGS, CLASSES), min_size=1, max_size=7), st.lists(st.lists(COMPOUNDS, min_size=1, max_size=6), min_size=1, max_size=4))
def test_linear_css_matcher_agrees_with_backtracking(chain, selectors):
    """On random ancestor chains and selectors, the linear matcher selects exactly the old rules."""
    elements = []
    for node_idx, (tag, classes) in enumerate(chain):
        element = Element(tag, {"class": classes, "id": f"n{node_idx}"})
        elements.append(element)
    sheet = StyleSheet()
    sheet.add(" ".join(f"{' '.join(parts)} {{stroke-width:{rule_idx}}}" for rule_idx, parts in enumerate(selectors)))
    local_name = lambda element: element.tag  # noqa: E731
    for depth, element in enumerate(elements):
        ancestors = elements[:depth]
        expected = [decl for rule in sheet.rules if _backtracking_matches(rule.parts, 0, element, ancestors, local_name) for decl in rule.declarations]
        assert sheet.matching(element, ancestors, local_name) == expected


def test_overlong_selectors_are_ignored_and_reported():
    selector = " ".join(["g"] * 40) + " path"
    sketch = sketch_from_svg(svg(f"<style>{selector}{{stroke:red}}</style>" + '<path d="M0 0 L9 9" stroke="black"/>'))
    assert any("is not supported" in warning for warning in sketch.warnings)


# ------------------------------------------------------------------------------------------ XML encodings
@pytest.mark.parametrize("encoding", ["utf-7", "utf-32", "x-no-such-codec", "rot13", "base64", "hex", "idna"])
def test_odd_encoding_declarations_are_one_svg_error(encoding):
    data = f'<?xml version="1.0" encoding="{encoding}"?><svg {NS}><path d="M0 0 L9 9" stroke="black"/></svg>'.encode()
    with pytest.raises(SVGError, match="cannot be read|not well-formed"):
        sketch_from_svg(data)


def test_undecodable_bytes_in_a_declared_encoding_are_an_svg_error():
    data = f'<?xml version="1.0" encoding="ascii"?><svg {NS}><path id="\xe9" d="M0 0 L9 9" stroke="black"/></svg>'.encode("latin-1")
    with pytest.raises(SVGError):
        sketch_from_svg(data)


def test_an_odd_encoding_exits_2_through_the_cli(runner):
    message = one_line_error(runner.invoke(app, ["inspect", str(HOSTILE / "encoding-utf7.svg")]))
    assert "utf-7" in message


# ------------------------------------------------------------------------------------------ arcs
FINITE = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([5e-324, 1e-320, 1e-300, 1e300, 1e308, -1e308]))


@SHORT
@given(FINITE, FINITE, FINITE, FINITE, FINITE, FINITE, FINITE, st.booleans(), st.booleans())
def test_arc_conversion_never_raises_and_stays_finite(x1, y1, x2, y2, rx, ry, rotation, large, sweep):
    """Any finite input: None (equal end points), a chord, or an arc with finite angles whose exact
    end points are kept; no OverflowError, ZeroDivisionError or NaN (inf only for an ellipse or a
    chord that is itself beyond the float range, which the path parser refuses)."""
    with np.errstate(all="raise"):  # no hidden numpy overflow or invalid operation either
        arc = arc_from_endpoints(np.array([x1, y1]), np.array([x2, y2]), rx, ry, rotation, large, sweep)
    if arc is None:
        assert (x1, y1) == (x2, y2)
    elif isinstance(arc, EllipticalArc):
        assert all(math.isfinite(v) for v in (arc.theta1, arc.delta, arc.rotation))
        assert arc.start == (x1, y1) and arc.end == (x2, y2)
        assert not any(math.isnan(v) for v in (*arc.center, *arc.radii))
    else:  # the chord; inf only where the chord itself is beyond the float range (then refused by the parser)
        assert arc.shape == (4, 2) and not np.isnan(arc).any()
        assert tuple(arc[0]) == (x1, y1) and tuple(arc[3]) == (x2, y2)
        assert np.isfinite(arc).all() or not math.isfinite(x2 - x1) or not math.isfinite(y2 - y1)


def test_tiny_radii_are_scaled_up_to_a_half_ellipse():
    """SVG F.6.6: radii too small to reach the end point are scaled up, however small."""
    arc = arc_from_endpoints(np.array([0.0, 0.0]), np.array([100.0, 100.0]), 1e-300, 1e-300, 0.0, True, True)
    assert isinstance(arc, EllipticalArc)
    assert arc.radii == pytest.approx((50 * math.sqrt(2), 50 * math.sqrt(2)))
    assert arc.center == pytest.approx((50.0, 50.0))
    assert abs(arc.delta) == pytest.approx(math.pi)


def test_degenerate_radii_are_the_chord():
    for rx, ry in ((0.0, 5.0), (1e-200, 1e200), (1e300, 1e-300)):
        segment = arc_from_endpoints(np.array([0.0, 0.0]), np.array([10.0, 0.0]), rx, ry, 0.0, True, True)
        np.testing.assert_array_equal(segment, line_to_cubic(np.array([0.0, 0.0]), np.array([10.0, 0.0])))
    # radii far larger than the chord: the small arc is the chord, the large one almost the whole ellipse
    small = arc_from_endpoints(np.array([0.0, 0.0]), np.array([1e-6, 0.0]), 1e3, 1e3, 0.0, False, True)
    large = arc_from_endpoints(np.array([0.0, 0.0]), np.array([1e-6, 0.0]), 1e3, 1e3, 0.0, True, True)
    assert isinstance(small, np.ndarray) and isinstance(large, EllipticalArc)
    assert abs(large.delta) == pytest.approx(2 * math.pi)


# ------------------------------------------------------------------------------------------ non-finite values
@pytest.mark.parametrize(
    "attributes, refused",
    [
        ('stroke="rgba(0,0,0,nan)"', None),
        ('stroke="rgb(nan,0,0)"', None),
        ('stroke="hsla(10,50%,50%,inf)"', None),
        ('stroke="black" stroke-opacity="nan" opacity="-inf"', None),
        ('stroke="black" stroke-width="1e308pc"', "too large to represent"),
        ('stroke="black" stroke-width="1e307in"', "too large to represent"),
        ('stroke="black" stroke-width="1e300" transform="scale(1e100)"', "too large to represent once transformed"),
        ('stroke="black" transform="scale(1e200) scale(1e200)"', "float range"),
        ('stroke="black" transform="matrix(1e308 0 0 1e308 1e308 1e308)"', "float range|absurdly large"),
    ],
)
def test_every_number_is_checked_finite_after_units_and_transforms(attributes, refused):
    data = svg(f'<path d="M 0 0 L 10 10" fill="none" {attributes}/>')
    sketch, message = load_checked(data)
    if refused is None:
        assert sketch is not None, message
        assert_finite_sketch(sketch)
    else:
        assert message is not None and re.search(refused, message), message


def test_colours_out_of_range_are_valid_hex():
    assert parse_color("hsl(10,500%,50%)").color == "#ff2a00"
    assert parse_color("hsl(-350,50%,500%)").color == "#ffffff"
    assert parse_color("rgb(300,-5,1e300)").color == "#ff00ff"
    with pytest.raises(ValueError):
        parse_color("rgba(0,0,0,nan)")


@pytest.mark.parametrize("view_box", ["0 0 1e-300 1e-300", "0 0 1e-11 1e-11", "-1e9 -1e9 5e-324 5e-324"])
def test_a_viewbox_far_smaller_than_the_drawing_stays_finite_on_the_canvas(view_box):
    """Fitted as a browser shows it (``--fit viewbox``): finite canvas values, or a one-line refusal."""
    data = svg('<path d="M 0 0 L 1e8 1e8" stroke="black" stroke-width="1e-3"/>', f'viewBox="{view_box}"')
    try:
        sketch = sketch_from_svg(data, fit="viewbox")
    except SVGError as exc:
        assert "absurd stroke width" in str(exc)
    else:
        assert_finite_sketch(sketch)


# ------------------------------------------------------------------------------------------ limits while parsing
def test_a_huge_path_is_refused_at_the_limit_while_parsing():
    """The issue's 1.7 MB path of 10^5 arcs took 14.5 s before 'too many segments'; now the arcs'
    quarter turns count against the limit as they are read."""
    data = svg('<path fill="none" stroke="black" d="M0 0 ' + " ".join(f"A 5 5 0 1 1 {i % 100} {i % 37}" for i in range(100_000)) + '"/>')
    assert len(data) > 1.7e6
    start = time.perf_counter()
    with pytest.raises(SVGError, match="more than 200000 segments"):
        sketch_from_svg(data)
    assert time.perf_counter() - start < 8.0  # about 1.3 s on 2 shared cores


def test_arcs_count_their_quarter_turns_against_the_budget():
    d = "M 0 0 " + " ".join(f"A 5 5 0 1 1 {10 * ((k + 1) % 2)} 0" for k in range(30))  # 30 half turns: 60 pieces at least
    assert len(parse_path_data(d, max_segments=60)[0].segments) == 30
    with pytest.raises(SVGError, match="more than 59 segments"):
        parse_path_data(d, max_segments=59)


# ------------------------------------------------------------------------------------------ options and outputs
@pytest.fixture
def afile(tmp_path):
    """A regular file, used as if it were a folder."""
    path = tmp_path / "afile"
    path.write_text("not a folder")
    return path


def _no_run(*args, **kwargs):
    raise AssertionError("the run started: the option should have been refused first")


@pytest.mark.parametrize(
    "options, words",
    [
        (["--fps", "inf"], "--fps must be a finite number"),
        (["--lambda-arap", "inf"], "--lambda-arap must be a finite number"),
        (["--lr-local", "inf"], "--lr-local must be a finite number"),
        (["--max-segment-length", "inf"], "--max-segment-length must be a finite number"),
        (["-o", "{afile}/out.gif"], "is a file, not a folder"),
        (["-o", "{afile}/deeper/out.gif"], "is a file, not a folder"),
        (["--run-dir", "{afile}/run"], "is a file, not a folder"),
    ],
)
def test_animate_checks_options_and_outputs_before_anything_loads(runner, monkeypatch, afile, options, words):
    import sketchmotion.pipeline

    monkeypatch.setattr(sketchmotion.pipeline, "animate", _no_run)
    options = [option.format(afile=afile) for option in options]
    result = runner.invoke(app, ["animate", str(EXAMPLES / "horse.svg"), "moving right", "--model", "toy", *options])
    assert words in one_line_error(result)


@pytest.mark.parametrize(
    "command",
    [
        ["normalize", "{sketch}", "-o", "{afile}/x.svg"],
        ["inspect", "{sketch}", "-o", "{afile}/x.png"],
        ["export", "{missing}", "-o", "{afile}/x.gif"],
        ["eval", "{missing}", "--json", "{afile}/x.json"],
    ],
)
def test_outputs_under_a_file_exit_2_with_one_line(runner, afile, tmp_path, command):
    values = {"sketch": EXAMPLES / "horse.svg", "afile": afile, "missing": tmp_path / "missing.npz"}
    result = runner.invoke(app, [part.format(**values) for part in command])
    assert "is a file, not a folder" in one_line_error(result)


def test_export_refuses_an_infinite_fps_first(runner, tmp_path):
    assert "--fps must be a finite number" in one_line_error(runner.invoke(app, ["export", str(tmp_path / "missing.npz"), "--fps", "inf", "-o", "a.gif"]))


# ------------------------------------------------------------------------------------------ atomic writes
def test_a_parent_that_is_a_file_is_an_output_path_error(afile):
    for target in (afile / "out.svg", afile / "deeper" / "out.svg"):
        with pytest.raises(OutputPathError, match="is a file, not a folder"):
            atomic_write_text(target, "x")
        with pytest.raises(OutputPathError, match="is a file, not a folder"):
            with atomic_dir(target.with_suffix("")):
                pass
    assert afile.read_text() == "not a folder"


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_stale_temporary_files_of_a_destination_are_removed_on_the_next_write(tmp_path):
    dead = _dead_pid()
    stale = tmp_path / f".out.{dead}-0badc0de.part.svg"  # left by a writer that was killed
    live = tmp_path / f".out.{os.getppid()}-0badc0de.part.svg"  # a writer still running (our parent)
    legacy_old = tmp_path / ".out.abcd1234.part.svg"  # tempfile.mkstemp's name, from before
    legacy_new = tmp_path / ".out.efgh5678.part.svg"
    other = tmp_path / f".other.{dead}-0badc0de.part.svg"  # another destination's
    for path in (stale, live, legacy_old, legacy_new, other):
        path.write_text("partial")
    os.utime(legacy_old, (0, 0))
    atomic_write_text(tmp_path / "out.svg", "done")
    left = sorted(path.name for path in tmp_path.iterdir())
    assert left == sorted([live.name, legacy_new.name, other.name, "out.svg"])
    assert (tmp_path / "out.svg").read_text() == "done"


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "out.gif") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_write_killed_by_sigkill_leaves_no_temporary_file_after_the_next_one(tmp_path):
    """The issue's scenario end to end: SIGKILL while writing, then write again."""
    script = (
        "import sys, time\nfrom sketchmotion.io import atomic_path\n"
        "with atomic_path(sys.argv[1]) as tmp:\n    tmp.write_bytes(b'x' * 4_000_000)\n    print('writing', flush=True)\n    time.sleep(60)\n"
    )
    target = tmp_path / "out.svg"
    process = subprocess.Popen([sys.executable, "-c", script, str(target)], stdout=subprocess.PIPE, cwd=ROOT)
    assert process.stdout.readline().strip() == b"writing"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not target.exists() and len(list(tmp_path.glob(".out.*.part.svg"))) == 1
    atomic_write_text(target, "done")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["out.svg"]
