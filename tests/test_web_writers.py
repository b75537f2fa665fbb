"""Web outputs without a browser: the HTML preview (self-contained, escaped, frames data) and Lottie."""

from __future__ import annotations

import html
import io
import json
import re
import zipfile
from html.parser import HTMLParser

import numpy as np
import pytest
from typer.testing import CliRunner

from browser_utils import SAMPLE_FPS, SAMPLE_FRAMES, SAMPLE_PROMPT, ink_iou, sample_animation
from sketchmotion import Animation
from sketchmotion.svg.sketch import CanvasMapping, Sketch
from sketchmotion.svg.writer import stroke_path_data
from sketchmotion.writers import ExportOptions, render_frames, write_outputs, writer_for
from sketchmotion.writers import html as html_writer
from sketchmotion.writers import lottie as lottie_writer
from sketchmotion.writers.animated_svg import source_frame_points
from sketchmotion_cli.app import app

SELF_CONTAINED_VIOLATIONS = (r"http://", r"https://", r'src="//', r"<link\b", r"@import", r"\burl\(")


@pytest.fixture
def anim() -> Animation:
    return sample_animation()


def _frames_data(page: str) -> dict:
    match = re.search(r'<script type="application/json" id="sm-data">(.*?)</script>', page, re.S)
    assert match, "no frames data block"
    return json.loads(match.group(1))


class _Collector(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: dict[str, str] = {}
        self.tags: list[str] = []
        self.attrs: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        self.attrs.append((tag, attrs))
        if "id" in attrs:
            assert attrs["id"] not in self.ids, f"duplicate id {attrs['id']}"
            self.ids[attrs["id"]] = tag


# ---------------------------------------------------------------- HTML preview
def test_html_is_one_self_contained_file(tmp_path, anim):
    (path,) = write_outputs(anim, [tmp_path / "out.html"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.html"]
    page = path.read_text(encoding="utf-8")
    for pattern in SELF_CONTAINED_VIOLATIONS:
        assert not re.search(pattern, page), pattern
    # every src/href, if any, is inline data
    assert all(value.startswith(("data:", "#")) for value in re.findall(r'(?:src|href)="([^"]*)"', page))
    assert "default-src 'none'" in page  # the browser refuses any fetch
    parser = _Collector()
    parser.feed(page)
    for element_id, tag in {"sm-animation": "svg", "sm-input": "svg", "sm-play": "button", "sm-frame": "input", "sm-fps": "input", "sm-data": "script"}.items():
        assert parser.ids.get(element_id) == tag, element_id
    assert parser.tags.count("svg") == 2
    scripts = [attrs for tag, attrs in parser.attrs if tag == "script"]
    assert all("src" not in attrs for attrs in scripts)


def test_html_escapes_the_prompt_everywhere(tmp_path, anim):
    page = html_writer.preview_html(anim)
    assert "<script>alert(1)</script>" not in page and "<b>bold</b>" not in page
    assert f'<h1 id="sm-prompt">{html.escape(SAMPLE_PROMPT, quote=True)}</h1>' in page
    assert f"<title>{html.escape(SAMPLE_PROMPT, quote=True)}</title>" in page
    # only the two real scripts: the frames data and the player
    assert len(re.findall(r"<script\b", page)) == 2
    hostile = sample_animation(metadata={"prompt": "x</script><script>alert(2)</script>", "note": "</script>"})
    page = html_writer.preview_html(hostile)
    assert len(re.findall(r"<script\b", page)) == 2 and len(re.findall(r"</script>", page)) == 2


def test_html_frames_data_holds_every_frame(anim):
    data = _frames_data(html_writer.preview_html(anim))
    assert len(data["frames"]) == SAMPLE_FRAMES
    assert data["fps"] == SAMPLE_FPS and data["order"] == list(range(SAMPLE_FRAMES))
    assert data["strokes"] == [f"stroke-{k}" for k in range(anim.sketch.num_strokes)]
    points = source_frame_points(anim)
    for frame_idx in (0, SAMPLE_FRAMES - 1):
        expected = [stroke_path_data(anim.sketch, points[frame_idx], k) for k in range(anim.sketch.num_strokes)]
        assert data["frames"][frame_idx] == expected
    assert len({json.dumps(frame) for frame in data["frames"]}) == SAMPLE_FRAMES
    pingpong = _frames_data(html_writer.preview_html(anim, ExportOptions(playback="pingpong")))
    assert pingpong["order"] == [0, 1, 2, 3, 4, 5, 4, 3, 2, 1] and len(pingpong["frames"]) == SAMPLE_FRAMES


def test_html_slider_and_fps_controls(anim):
    page = html_writer.preview_html(anim)
    assert re.search(rf'<input id="sm-frame" type="range" min="0" max="{SAMPLE_FRAMES - 1}" step="1" value="0"', page)
    assert re.search(r'<input id="sm-fps" type="number"[^>]*value="12"', page)
    # the animated SVG keeps its SMIL (it plays without script); the input sketch is static
    animation_svg = re.search(r'<svg id="sm-animation".*?</svg>', page, re.S).group(0)
    input_svg = re.search(r'<svg id="sm-input".*?</svg>', page, re.S).group(0)
    assert animation_svg.count("<animate ") == anim.sketch.num_strokes
    assert "<animate" not in input_svg and input_svg.count("<path ") == anim.sketch.num_strokes
    assert 'viewBox="10.0,20.0,200.0,100.0"' in input_svg
    # 200 x 100 units shown 512 x 256 px (export size 512)
    assert "width:512px;height:256px" in animation_svg


def test_html_shows_metadata_and_metrics_when_present(anim):
    bare = html_writer.preview_html(sample_animation(metadata={}))
    assert 'id="sm-metrics"' not in bare and "<details>" not in bare
    assert "sketchmotion animation" in bare and "<th>frames</th><td>6</td>" in bare
    meta = {
        "prompt": "a horse",
        "preset": "paper",
        "steps": 500,
        "seconds": 1234.5678,
        "metrics": {"sketch_to_video_consistency": 0.912345, "motion": {"jitter": 0.5, "per_frame": {"jitter": [0.1] * 4}}},
        "config": {"fps": 8, "prompt": "a horse"},
    }
    page = html_writer.preview_html(sample_animation(metadata=meta))
    assert "<th>preset</th><td>paper</td>" in page and "<th>steps</th><td>500</td>" in page
    assert "<th>seconds</th><td>1235</td>" in page
    assert "<th>sketch_to_video_consistency</th><td>0.9123</td>" in page
    assert "<th>motion.jitter</th><td>0.5</td>" in page and "<th>motion.per_frame.jitter</th>" in page
    assert "<summary>config</summary>" in page and "&quot;fps&quot;: 8" in page


def test_flatten_metrics():
    rows = html_writer.flatten_metrics({"a": 1, "b": {"c": 2.5, "d": None}, "e": list(range(20)), "f": [1, 2]})
    assert rows == [("a", "1"), ("b.c", "2.5"), ("e", "20 values, 0 … 19"), ("f", "1, 2")]
    assert html_writer.flatten_metrics(None) == []


# ---------------------------------------------------------------- Lottie
def _layer_paths(comp):
    """``{stroke_idx: (path shape, stroke style)}`` from the layer names ``stroke-K``."""
    from lottie.objects import shapes

    out = {}
    for layer in comp.layers:
        (group,) = layer.shapes
        path = next(item for item in group.shapes if isinstance(item, shapes.Path))
        style = next(item for item in group.shapes if isinstance(item, shapes.Stroke))
        out[int(layer.name.split("-")[1])] = (layer, path, style)
    return out


def _expected_controls(anim: Animation) -> np.ndarray:
    min_x, min_y = anim.sketch.mapping.view_box[:2]
    return source_frame_points(anim) - np.array([min_x, min_y])


@pytest.mark.parametrize("name", ["out.lottie.json", "out.lottie"])
def test_lottie_round_trips_through_the_lottie_library(tmp_path, anim, name):
    (path,) = write_outputs(anim, [tmp_path / name])
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    comp = lottie_writer.read_lottie(path)
    assert comp.in_point == 0 and comp.out_point - comp.in_point == SAMPLE_FRAMES
    assert comp.frame_rate == SAMPLE_FPS
    assert (comp.width, comp.height) == (200, 100)
    assert len(comp.layers) == anim.sketch.num_strokes
    # the last stroke (drawn on top in SVG) is the first layer
    assert [layer.name for layer in comp.layers] == ["stroke-2", "stroke-1", "stroke-0"]
    expected = _expected_controls(anim)
    for stroke_idx, (layer, path_shape, _) in _layer_paths(comp).items():
        assert layer.in_point == 0 and layer.out_point == SAMPLE_FRAMES
        keyframes = path_shape.shape.keyframes
        assert [kf.time for kf in keyframes] == list(range(SAMPLE_FRAMES))
        rows = anim.sketch.stroke_segments(stroke_idx).numpy()
        closed = anim.sketch.strokes[stroke_idx].closed
        for frame_idx, keyframe in enumerate(keyframes):
            bezier = keyframe.value
            assert bezier.closed == closed
            vertices = np.array([[v.x, v.y] for v in bezier.vertices])
            in_abs = vertices + np.array([[t.x, t.y] for t in bezier.in_tangents])
            out_abs = vertices + np.array([[t.x, t.y] for t in bezier.out_tangents])
            assert len(vertices) == rows.shape[0] + (0 if closed else 1)
            pts = expected[frame_idx]
            for seg, (p0, c1, c2, p3) in enumerate(rows):
                end = (seg + 1) % len(vertices)
                # segment seg goes from vertex seg (out handle) to vertex seg + 1 (in handle)
                np.testing.assert_allclose(vertices[seg], pts[p0], atol=1e-3)
                np.testing.assert_allclose(out_abs[seg], pts[c1], atol=1e-3)
                np.testing.assert_allclose(in_abs[end], pts[c2], atol=1e-3)
                np.testing.assert_allclose(vertices[end], pts[p3], atol=1e-3)
            if not closed:  # open ends have no handle outside the stroke
                assert np.allclose(in_abs[0], vertices[0]) and np.allclose(out_abs[-1], vertices[-1])
    if name == "out.lottie":
        with zipfile.ZipFile(path) as archive:
            manifest = json.loads(archive.read("manifest.json"))
            assert [entry["id"] for entry in manifest["animations"]] == ["sketchmotion"]
            assert json.loads(archive.read("animations/sketchmotion.json"))["op"] == SAMPLE_FRAMES


def test_lottie_json_has_frame_count_and_styles(tmp_path, anim):
    (path,) = write_outputs(anim, [tmp_path / "out.lottie.json"])
    data = json.loads(path.read_text())
    assert data["op"] - data["ip"] == SAMPLE_FRAMES and data["fr"] == SAMPLE_FPS
    assert len(data["layers"]) == anim.sketch.num_strokes and all(layer["ty"] == 4 for layer in data["layers"])
    assert data["nm"] == SAMPLE_PROMPT
    styles = {int(layer["nm"].split("-")[1]): layer["shapes"][0]["it"] for layer in data["layers"]}
    kinds = {k: [item["ty"] for item in items] for k, items in styles.items()}
    assert all(kind == ["sh", "st", "tr"] for kind in kinds.values())  # a path and its stroke, no fill
    stroke = {k: items[1] for k, items in styles.items()}
    assert stroke[0]["w"]["k"] == 5.0 and stroke[1]["w"]["k"] == 7.0 and stroke[2]["w"]["k"] == 4.0
    assert stroke[1]["c"]["k"][:3] == pytest.approx([0xD0 / 255, 0x20 / 255, 0x20 / 255])
    assert stroke[2]["o"]["k"] == pytest.approx(60.0) and stroke[0]["o"]["k"] == pytest.approx(100.0)
    assert (stroke[0]["lc"], stroke[0]["lj"]) == (2, 2)  # round, round
    assert (stroke[1]["lc"], stroke[1]["lj"]) == (1, 1)  # butt, miter
    keyframes = styles[0][0]["ks"]["k"]
    assert len(keyframes) == SAMPLE_FRAMES and all(kf.get("h") == 1 for kf in keyframes)
    smooth = lottie_writer.lottie_json(anim, ExportOptions(svg_interpolation="linear"))
    smooth_kfs = smooth["layers"][0]["shapes"][0]["it"][0]["ks"]["k"]
    assert not any(kf.get("h") for kf in smooth_kfs) and "o" in smooth_kfs[0]


def test_lottie_frames_render_like_the_exported_frames(anim):
    """Independent check of geometry and styles: lottie's own SVG export of each frame, rendered
    by resvg, matches the export renderer's frame (sampled mid-frame: the library's evaluator
    returns the previous hold keyframe exactly at a keyframe's time)."""
    from lottie.exporters.svg import export_svg

    from sketchmotion.svg.render import render_svg

    comp = lottie_writer.lottie_animation(anim)
    reference = render_frames(anim, 200)
    ious = []
    for frame_idx in range(SAMPLE_FRAMES):
        buffer = io.StringIO()
        export_svg(comp, buffer, frame_idx + 0.5)
        ious.append(ink_iou(render_svg(buffer.getvalue(), size=200), reference[frame_idx]))
    assert min(ious) >= 0.95, ious
    other = io.StringIO()
    export_svg(comp, other, 3.5)
    assert ink_iou(render_svg(other.getvalue(), size=200), reference[0]) < 0.8


def test_lottie_tiny_viewbox_is_scaled_by_the_layer_transform():
    base = Sketch.from_strokes([[[30, 30], [80, 20], [150, 60], [200, 120]]], widths=2.56)
    mapping = CanvasMapping(scale=256.0, offset_x=0.0, offset_y=0.0, view_box=(0.0, 0.0, 1.0, 0.5))
    sketch = Sketch(base.points, base.segments, base.strokes, base.canvas_size, mapping)
    anim = Animation.static(sketch, 3)
    data = lottie_writer.lottie_json(anim)
    assert (data["w"], data["h"]) == (512, 256)
    assert data["layers"][0]["ks"]["s"]["k"] == [51200.0, 51200.0]
    vertices = data["layers"][0]["shapes"][0]["it"][0]["ks"]["k"][0]["s"][0]["v"]
    np.testing.assert_allclose(vertices, [[30 / 256, 30 / 256], [200 / 256, 120 / 256]], atol=1e-6)


def test_lottie_extensions_are_registered():
    assert writer_for("a.lottie.json").name == "lottie" and writer_for("A.LOTTIE").name == "lottie"
    assert writer_for("a.html").name == "html" and writer_for("a.htm").name == "html"


# ---------------------------------------------------------------- public interface
def test_cli_export_writes_html_lottie_and_svg(tmp_path, anim):
    source = anim.save(tmp_path / "run.npz")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["export", str(source), "-o", f"{out}/a.html", "-o", f"{out}/a.lottie.json", "-o", f"{out}/a.svg"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["a.html", "a.lottie.json", "a.svg"]
    page = (out / "a.html").read_text(encoding="utf-8")
    assert not any(re.search(pattern, page) for pattern in SELF_CONTAINED_VIOLATIONS)
    assert len(_frames_data(page)["frames"]) == SAMPLE_FRAMES
    data = json.loads((out / "a.lottie.json").read_text())
    assert data["op"] - data["ip"] == SAMPLE_FRAMES and len(data["layers"]) == anim.sketch.num_strokes
    assert (out / "a.svg").read_text().count("<animate ") == anim.sketch.num_strokes
