"""``sketchmotion inspect`` and ``sketchmotion normalize`` through Typer's runner."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image
from sketchmotion_cli.app import app
from typer.testing import CliRunner

from sketchmotion import load_sketch
from sketchmotion.svg.render import render_svg

SKETCH = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100" viewBox="0 0 200 100">'
    '<g transform="translate(10 5)" stroke="black" fill="none" stroke-width="3" stroke-linecap="round">'
    '<path d="M 0 0 C 40 0 60 40 100 40 S 150 80 180 80"/><circle cx="40" cy="60" r="20"/>'
    '<path d="M 120 10 l 40 0 l -20 30 z"/></g><text x="0" y="10">label</text></svg>'
)
BOMB = (
    '<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>'
    '<svg xmlns="http://www.w3.org/2000/svg"><text>&b;</text></svg>'
)
BAD_INPUTS = {
    "missing": None,
    "empty": b"",
    "binary": bytes(range(256)) * 4,
    "not-xml": b"just some words",
    "not-svg": b"<?xml version='1.0'?><html><body/></html>",
    "bomb": BOMB.encode(),
    "no-strokes": b'<svg xmlns="http://www.w3.org/2000/svg"><text>only words</text></svg>',
}


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture
def sketch_file(tmp_path):
    path = tmp_path / "sketch.svg"
    path.write_text(SKETCH)
    return path


def test_inspect_prints_tables(runner, sketch_file):
    result = runner.invoke(app, ["inspect", str(sketch_file)])
    assert result.exit_code == 0, result.output
    for fragment in ("strokes", "segments", "control points", "triangles", "mapping", "<text>"):
        assert fragment in result.output


def test_inspect_json_has_the_documented_keys(runner, sketch_file):
    result = runner.invoke(app, ["inspect", str(sketch_file), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    for key in ("strokes", "segments", "control_points", "triangles", "canvas_size", "warnings", "mapping", "stroke_details"):
        assert key in data
    sketch = load_sketch(sketch_file)
    assert (data["strokes"], data["segments"], data["control_points"]) == (3, sketch.num_segments, sketch.num_points)
    assert data["canvas_size"] == 256 and data["triangles"] > 0
    assert data["anchors"] + data["handles"] == data["control_points"]
    assert [d["closed"] for d in data["stroke_details"]] == [False, True, True]
    assert any("<text>" in w for w in data["warnings"])
    assert data["mapping"]["view_box"] == [0, 0, 200, 100]


def test_inspect_options_change_the_counts(runner, sketch_file):
    base = json.loads(runner.invoke(app, ["inspect", str(sketch_file), "--json"]).stdout)
    finer = json.loads(runner.invoke(app, ["inspect", str(sketch_file), "--json", "--canvas", "512", "--max-segment-length", "10"]).stdout)
    assert finer["canvas_size"] == 512 and finer["segments"] > base["segments"] and finer["strokes"] == base["strokes"]


def test_fit_viewbox_through_inspect_and_normalize(runner, sketch_file, tmp_path):
    framed = json.loads(runner.invoke(app, ["inspect", str(sketch_file), "--json", "--fit", "viewbox"]).stdout)
    fitted = json.loads(runner.invoke(app, ["inspect", str(sketch_file), "--json"]).stdout)
    assert framed["mapping"]["scale"] == pytest.approx(256 / max(framed["mapping"]["view_box"][2:]))
    assert framed["mapping"]["offset"] == [0.0, 64.0]  # the 200 x 100 page centred on the square canvas
    assert fitted["mapping"]["offset"] != framed["mapping"]["offset"]
    out = tmp_path / "n.svg"
    result = runner.invoke(app, ["normalize", str(sketch_file), "-o", str(out), "--canvas", "256", "--fit", "viewbox"])
    assert result.exit_code == 0, result.output
    assert load_sketch(out).num_points == load_sketch(sketch_file).num_points
    bad = runner.invoke(app, ["inspect", str(sketch_file), "--fit", "page"])
    assert bad.exit_code == 2 and "page" in bad.output


def test_inspect_writes_png_and_svg_pictures(runner, sketch_file, tmp_path):
    png, picture_svg = tmp_path / "mesh.png", tmp_path / "out" / "mesh.svg"
    assert runner.invoke(app, ["inspect", str(sketch_file), "-o", str(png), "--size", "300"]).exit_code == 0
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (300, 300, 3)
    red = (image[..., 0] > 150) & (image[..., 1] < 90) & (image[..., 2] < 90)  # anchor squares
    blue = (image[..., 2] > 150) & (image[..., 0] < 120)  # mesh edges and handle circles
    assert red.sum() > 50 and blue.sum() > 50
    result = runner.invoke(app, ["inspect", str(sketch_file), "--json", "-o", str(picture_svg)])
    assert result.exit_code == 0 and json.loads(result.stdout)["strokes"] == 3
    root = ET.fromstring(picture_svg.read_text())
    assert root.get("viewBox").replace(",", " ").split() == ["0", "0", "256", "256"]
    groups = {g.get("id"): g for g in root.iter("{http://www.w3.org/2000/svg}g")}
    sketch = load_sketch(sketch_file)
    anchors = set(sketch.segments[:, [0, 3]].reshape(-1).tolist())
    assert len(groups["anchors"]) == len(anchors)
    assert len(groups["handles"]) == len(set(sketch.segments[:, [1, 2]].reshape(-1).tolist()))
    assert not list(tmp_path.rglob(".*part*"))


def test_inspect_rejects_a_folder_and_a_bad_picture_name(runner, sketch_file, tmp_path):
    result = runner.invoke(app, ["inspect", str(tmp_path)])
    assert result.exit_code == 2 and "folder" in result.output
    result = runner.invoke(app, ["inspect", str(sketch_file), "-o", str(tmp_path / "mesh.gif")])
    assert result.exit_code == 2 and ".png or .svg" in result.output


def test_normalize_keeps_source_coordinates_and_renders_like_the_input(runner, sketch_file, tmp_path):
    out = tmp_path / "norm.svg"
    result = runner.invoke(app, ["normalize", str(sketch_file), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "3 strokes" in result.output and "<text>" in result.output  # the skipped text is reported
    root = ET.fromstring(out.read_text())
    assert root.get("viewBox").replace(",", " ").split() == ["0.0", "0.0", "200.0", "100.0"]
    paths = list(root.iter("{http://www.w3.org/2000/svg}path"))
    assert len(paths) == 3 and not any(p.get("transform") for p in root.iter())
    number = r"-?\d+(?:\.\d+)?"
    assert all(re.fullmatch(rf"M {number} {number}( C( {number}){{6}})+( Z)?", p.get("d")) for p in paths)
    assert paths[1].get("d").rstrip().endswith("Z") and not paths[0].get("d").rstrip().endswith("Z")
    assert all(p.get("stroke") == "#000000" and p.get("stroke-width") == "3" for p in paths)
    # renders like the input once the text (not drawn by the tool) is left out
    reference = render_svg(SKETCH.replace("<text x=\"0\" y=\"10\">label</text>", ""), 200).astype(float)
    written = render_svg(out.read_text(), 200).astype(float)
    assert np.abs(reference - written).mean() < 0.5


def test_normalize_to_a_canvas(runner, sketch_file, tmp_path):
    out = tmp_path / "canvas.svg"
    result = runner.invoke(app, ["normalize", str(sketch_file), "-o", str(out), "--canvas", "128", "--max-segment-length", "8"])
    assert result.exit_code == 0, result.output
    root = ET.fromstring(out.read_text())
    assert root.get("width") == "128" and root.get("viewBox").replace(",", " ").split()[2] == "128.0"
    again = load_sketch(out, canvas_size=128)
    assert again.num_strokes == 3 and again.num_segments == load_sketch(sketch_file, 128, 8.0).num_segments


def test_normalize_needs_an_svg_output(runner, sketch_file, tmp_path):
    result = runner.invoke(app, ["normalize", str(sketch_file), "-o", str(tmp_path / "x.png")])
    assert result.exit_code == 2 and ".svg" in result.output


@pytest.mark.parametrize("command", ["inspect", "normalize"])
@pytest.mark.parametrize("kind", list(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line(runner, tmp_path, command, kind):
    path = tmp_path / f"{kind}.svg"
    content = BAD_INPUTS[kind]
    if content is not None:
        path.write_bytes(content)
    args = [command, str(path)] + (["-o", str(tmp_path / "out.svg")] if command == "normalize" else [])
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert not (tmp_path / "out.svg").exists()
