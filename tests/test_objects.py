"""Objects in a sketch: the reader's groups, ``auto`` clusters, objects files, and a mesh per object."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from sketchmotion.errors import ConfigError, InputError
from sketchmotion.geometry.mesh import delaunay_triangles
from sketchmotion.losses.arap import ARAPLoss, arap_energy
from sketchmotion.losses.config import LossConfig
from sketchmotion.svg.objects import (
    AUTO_GAP_WIDTHS,
    OBJECT_MODES,
    REST_ID,
    assign_objects,
    object_triangles,
    read_object_prompts,
    sketch_triangles,
)
from sketchmotion.svg.reader import load_sketch, sketch_from_svg
from sketchmotion.svg.sketch import WHOLE_SKETCH_ID, Sketch, SketchObject, Stroke

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "kite_and_ball.svg"
CORPUS = ROOT.parent / "shared" / "sketches"
SVG_HEAD = (
    '<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
    'viewBox="0 0 256 256" fill="none" stroke="black" stroke-width="3">'
)
NESTED = SVG_HEAD + (
    "<title>t</title>"
    '<defs><g id="petal"><path d="M 0 0 L 10 10 L 0 10"/></g></defs>'  # child 2
    '<g id="kite"><g id="frame"><path id="spine" d="M 10 10 L 50 50"/></g><path d="M 20 20 L 40 10"/></g>'  # 3
    '<g><g inkscape:label="ball"><circle cx="200" cy="200" r="20"/></g><path d="M 150 150 L 160 150"/></g>'  # 4
    '<path d="M 100 100 L 120 100"/>'  # 5: element-5
    '<path id="tail" d="M 100 120 L 120 120"/>'  # 6: its own id
    '<use href="#petal" x="150" y="30"/>'  # 7: a <use>: element-7, whatever the petal's id
    '<g id="flowers"><use href="#petal" x="100" y="200"/></g>'  # 8
    "</svg>"
)


def line(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Control points ``(4, 2)`` of a straight cubic from (x0, y0) to (x1, y1)."""
    return np.linspace([x0, y0], [x1, y1], 4)


# ------------------------------------------------------------------------------------------ the reader
def test_the_reader_records_the_outermost_named_group_or_the_top_level_element():
    sketch = sketch_from_svg(NESTED)
    groups = [stroke.group for stroke in sketch.strokes]
    assert groups == ["kite", "kite", "ball", "element-4", "element-5", "tail", "element-7", "flowers"]
    # loading keeps today's behaviour: one object of every stroke
    assert all(stroke.object_id == "" for stroke in sketch.strokes)
    assert sketch.objects == [SketchObject(WHOLE_SKETCH_ID, tuple(range(sketch.num_strokes)))]
    grouped = assign_objects(sketch, "groups")
    assert [obj.id for obj in grouped.objects] == ["kite", "ball", "element-4", "element-5", "tail", "element-7", "flowers"]
    assert grouped.objects[0] == SketchObject("kite", (0, 1)) and grouped.num_objects == 7
    assert grouped.strokes[0].group == "kite"  # the reader's record survives any assignment
    assert assign_objects(grouped, "none").num_objects == 1


def test_load_sketch_objects_option_and_the_example(tmp_path):
    assert load_sketch(EXAMPLE).num_objects == 1
    sketch = load_sketch(EXAMPLE, objects="groups")
    assert [(obj.id, obj.strokes) for obj in sketch.objects] == [("kite", (0, 1, 2, 3, 4)), ("ball", (5, 6, 7, 8, 9))]
    kite, ball = (sketch.points[sketch.point_object == idx] for idx in range(2))
    assert kite[:, 0].max() < 128 < ball[:, 0].min()  # the kite left of centre, the ball right
    with pytest.raises(InputError, match="grups"):
        load_sketch(EXAMPLE, objects="grups")


# ------------------------------------------------------------------------------------------ Sketch API
def test_point_and_segment_objects_and_with_objects():
    sketch = Sketch.from_strokes([line(0, 0, 30, 0), line(100, 0, 130, 0), line(0, 50, 30, 50)], object_ids=["b", "a", "b"])
    assert [obj.id for obj in sketch.objects] == ["b", "a"] and sketch.num_objects == 2
    assert sketch.stroke_object.tolist() == [0, 1, 0]
    assert sketch.segment_object.tolist() == [0, 1, 0]
    assert sketch.point_object.tolist() == [0] * 4 + [1] * 4 + [0] * 4
    renamed = sketch.with_objects(["x", "x", ""])
    assert [obj.id for obj in renamed.objects] == ["x", WHOLE_SKETCH_ID]
    assert torch.equal(renamed.points, sketch.points) and renamed.strokes[0].style == sketch.strokes[0].style
    assert Sketch.from_dict(renamed.to_dict()).objects == renamed.objects
    assert renamed.with_points(renamed.points + 1).objects == renamed.objects
    assert renamed.rescaled(512).objects == renamed.objects
    with pytest.raises(ConfigError, match="3"):
        sketch.with_objects(["a"])
    with pytest.raises(ConfigError):
        sketch.with_objects("abc")


def test_a_point_shared_by_two_objects_belongs_to_the_first_stroke():
    points = torch.tensor([[0.0, 0.0], [10, 0], [20, 0], [30, 0], [40, 10], [50, 20], [60, 30]])
    segments = torch.tensor([[0, 1, 2, 3], [3, 4, 5, 6]])  # the strokes share point 3

    def two_strokes(first: str, second: str) -> Sketch:
        return Sketch(points, segments, [Stroke(0, 1, False, object_id=first), Stroke(1, 1, False, object_id=second)])

    assert two_strokes("a", "b").point_object.tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert two_strokes("a", "b").segment_object.tolist() == [0, 1]
    assert two_strokes("b", "a").point_object[3].item() == 0  # the object of stroke 0, whatever its name


# ------------------------------------------------------------------------------------------ auto
def test_auto_joins_touching_strokes_transitively_and_separates_far_ones():
    width = 3.0
    gap = AUTO_GAP_WIDTHS * width
    strokes = [
        line(10, 10, 60, 10),  # A
        line(200, 200, 240, 200),  # far away: its own object
        line(60 + 0.9 * gap, 10, 100, 10),  # B: nearly touches A's end
        line(100, 10 + 0.5 * gap, 100, 80),  # C: nearly touches B, not A
        line(10, 10 + 1.5 * gap, 60, 10 + 1.5 * gap),  # parallel to A but beyond the gap
    ]
    sketch = Sketch.from_strokes(strokes, widths=width)
    ids = [sketch.strokes[i].object_id for i in range(5)]
    assert ids == [""] * 5
    auto = assign_objects(sketch, "auto")
    assert [obj.id for obj in auto.objects] == ["object-1", "object-2", "object-3"]
    assert [obj.strokes for obj in auto.objects] == [(0, 2, 3), (1,), (4,)]
    # the larger of the two widths decides: a thick neighbour reaches farther
    thick = assign_objects(Sketch.from_strokes(strokes, widths=[3, 3, 3, 3, 3 * 1.6]), "auto")
    assert [obj.strokes for obj in thick.objects] == [(0, 2, 3, 4), (1,)]


def test_auto_on_the_example_finds_the_kite_and_the_ball():
    auto = assign_objects(load_sketch(EXAMPLE), "auto")
    groups = assign_objects(load_sketch(EXAMPLE), "groups")
    assert [obj.strokes for obj in auto.objects] == [obj.strokes for obj in groups.objects]


# ------------------------------------------------------------------------------------------ objects files
def _objects_file(tmp_path: Path, data) -> Path:
    path = tmp_path / "objects.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_an_objects_file_by_ids_and_indices_with_prompts(tmp_path):
    sketch = sketch_from_svg(NESTED)
    path = _objects_file(tmp_path, {
        "objects": [{"id": "top", "ids": ["kite", "tail"]}, {"id": "round", "strokes": [2], "ids": ["ball"]},
                    {"id": "spine-only", "ids": ["flowers"], "strokes": [3]}],
        "prompts": {"top": "moving left", "round": " bouncing ", REST_ID: "still"},
    })
    assigned = assign_objects(sketch, path)
    assert [(obj.id, obj.strokes) for obj in assigned.objects] == [
        ("top", (0, 1, 5)), ("round", (2,)), ("spine-only", (3, 7)), (REST_ID, (4, 6)),
    ]
    assert assign_objects(sketch, str(path)).objects == assigned.objects
    assert read_object_prompts(path) == {"top": "moving left", "round": "bouncing", REST_ID: "still"}
    element_id = assign_objects(sketch, _objects_file(tmp_path, {"objects": [{"id": "s", "ids": ["spine"]}]}))
    assert element_id.objects[0] == SketchObject("s", (0,))  # an element's own id works too
    assert read_object_prompts(_objects_file(tmp_path, {"objects": []})) == {}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ([1, 2], "list \"objects\""),
        ({"objects": [{"id": "a", "ids": ["nope"]}]}, "'nope'"),
        ({"objects": [{"id": "a", "strokes": [99]}]}, "stroke 99 does not exist"),
        ({"objects": [{"id": "a", "strokes": [-1]}]}, "stroke -1 does not exist"),
        ({"objects": [{"id": "a", "strokes": [1.5]}]}, "not a stroke index"),
        ({"objects": [{"id": "a", "strokes": [0, 0]}]}, "stroke 0 twice"),
        ({"objects": [{"id": "a", "strokes": [0]}, {"id": "a", "strokes": [1]}]}, "'a' twice"),
        ({"objects": [{"id": "a", "strokes": [0]}, {"id": "b", "ids": ["kite"]}]}, "stroke 0 is in both 'a' and 'b'"),
        ({"objects": [{"id": "a"}]}, "needs \"strokes\""),
        ({"objects": [{"id": "", "strokes": [0]}]}, "non-empty string \"id\""),
        ({"objects": [{"id": "a", "strokes": [0], "colour": "red"}]}, "unknown key 'colour'"),
        ({"objects": [], "extra": 1}, "unknown key 'extra'"),
        ({"objects": [{"id": "a", "strokes": []}]}, "names no strokes"),
    ],
)
def test_bad_objects_files_raise_one_clear_line(tmp_path, content, message):
    path = _objects_file(tmp_path, content)
    with pytest.raises(InputError) as caught:
        assign_objects(sketch_from_svg(NESTED), path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_bad_modes_missing_files_and_bad_prompts(tmp_path):
    sketch = sketch_from_svg(NESTED)
    for bad in ("grups", "Groups", ""):
        with pytest.raises(InputError, match="none, groups, auto"):
            assign_objects(sketch, bad)
    with pytest.raises(InputError, match="does not exist"):
        assign_objects(sketch, tmp_path / "missing.json")
    with pytest.raises(InputError, match="does not exist"):
        assign_objects(sketch, "missing.json")
    unknown = _objects_file(tmp_path, {"objects": [{"id": "a", "strokes": [0]}], "prompts": {"b": "x"}})
    with pytest.raises(InputError, match="'b'"):
        read_object_prompts(unknown)
    empty = _objects_file(tmp_path, {"objects": [{"id": "a", "strokes": [0]}], "prompts": {"a": ""}})
    with pytest.raises(InputError, match="non-empty"):
        read_object_prompts(empty)
    assert OBJECT_MODES == ("none", "groups", "auto")


# ------------------------------------------------------------------------------------------ meshes
def test_one_object_keeps_todays_mesh_exactly():
    for name in ("horse.svg", "butterfly.svg", "kite_and_ball.svg"):
        sketch = load_sketch(ROOT / "examples" / name)
        assert sketch.num_objects == 1
        assert torch.equal(sketch_triangles(sketch), delaunay_triangles(sketch.points))
        assert torch.equal(ARAPLoss(sketch).triangles, delaunay_triangles(sketch.points))
        dropped = ARAPLoss(sketch, LossConfig(arap_drop_long_edges=1.5)).triangles
        assert torch.equal(dropped, delaunay_triangles(sketch.points, drop_long_edges=1.5))


def test_no_triangle_spans_two_objects_and_the_counts_add_up():
    sketch = load_sketch(EXAMPLE, objects="groups")
    meshes = object_triangles(sketch)
    union = sketch_triangles(sketch)
    corner_objects = sketch.point_object[union]  # (T, 3)
    assert (corner_objects == corner_objects[:, :1]).all()
    assert union.shape[0] == sum(mesh.shape[0] for mesh in meshes) and all(mesh.shape[0] > 0 for mesh in meshes)
    assert torch.equal(ARAPLoss(sketch).triangles, union)
    # the one-object mesh joins kite and ball; per-object meshes cannot
    whole = delaunay_triangles(sketch.points)
    assert (sketch.point_object[whole] != sketch.point_object[whole][:, :1]).any()


def test_objects_with_too_few_or_collinear_points_have_no_triangles():
    strokes = [line(0, 0, 30, 0), np.array([[50, 50], [60, 40], [70, 60], [80, 50.0]]), line(100, 100, 140, 140)]
    sketch = Sketch.from_strokes(strokes, object_ids=["flat", "curve", "diagonal"])
    assert [mesh.shape[0] for mesh in object_triangles(sketch)] == [0, 2, 0]


def test_objects_move_apart_freely_under_arap():
    sketch = load_sketch(EXAMPLE, objects="groups")
    apart = sketch.points.clone()
    apart[sketch.point_object == 0] -= torch.tensor([30.0, 0.0])
    apart[sketch.point_object == 1] += torch.tensor([30.0, 0.0])
    frames = torch.stack([sketch.points, apart])
    assert arap_energy(frames, sketch).abs().max() < 1e-6
    assert ARAPLoss(sketch).energy(frames).abs().max() < 1e-6
    one_object = assign_objects(sketch, "none")
    assert arap_energy(frames, one_object)[1] > 100.0  # one mesh holds them together


# ------------------------------------------------------------------------------------------ inspect
def test_inspect_json_lists_the_groups_of_the_example():
    runner = CliRunner()
    result = runner.invoke(app, ["inspect", str(EXAMPLE), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert [obj["id"] for obj in data["objects"]] == ["kite", "ball"]
    assert data["objects"][0]["strokes"] == [0, 1, 2, 3, 4] and data["objects"][1]["strokes"] == [5, 6, 7, 8, 9]
    assert data["triangles"] == sum(obj["triangles"] for obj in data["objects"])
    assert data["control_points"] == sum(obj["points"] for obj in data["objects"])
    assert [detail["object"] for detail in data["stroke_details"]] == ["kite"] * 5 + ["ball"] * 5
    whole = json.loads(runner.invoke(app, ["inspect", str(EXAMPLE), "--json", "--objects", "none"]).stdout)
    assert [obj["id"] for obj in whole["objects"]] == [WHOLE_SKETCH_ID]
    assert whole["triangles"] == delaunay_triangles(load_sketch(EXAMPLE).points).shape[0]
    auto = json.loads(runner.invoke(app, ["inspect", str(EXAMPLE), "--json", "--objects", "auto"]).stdout)
    assert [obj["strokes"] for obj in auto["objects"]] == [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9]]


def test_inspect_tables_pictures_and_bad_objects(tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["inspect", str(EXAMPLE)])
    assert result.exit_code == 0 and "objects" in result.output and "kite" in result.output and "5-9" in result.output
    picture = tmp_path / "mesh.svg"
    assert runner.invoke(app, ["inspect", str(EXAMPLE), "-o", str(picture)]).exit_code == 0
    root = ET.fromstring(picture.read_text())
    ns = "{http://www.w3.org/2000/svg}"
    groups = {g.get("id"): g for g in root.iter(f"{ns}g")}
    assert {"object-0", "object-1"} <= set(groups)
    assert groups["object-0"].get("stroke") != groups["object-1"].get("stroke")
    mesh_colours = {p.get("stroke") for p in root.findall(f"{ns}path") if p.get("stroke-width") == "0.6"}
    assert len(mesh_colours) == 2
    objects_file = _objects_file(tmp_path, {"objects": [{"id": "a", "ids": ["kite"]}]})
    data = json.loads(runner.invoke(app, ["inspect", str(EXAMPLE), "--json", "--objects", str(objects_file)]).stdout)
    assert [obj["id"] for obj in data["objects"]] == ["a", REST_ID]
    for bad in ("grups", str(tmp_path / "none.json")):
        failed = runner.invoke(app, ["inspect", str(EXAMPLE), "--objects", bad])
        assert failed.exit_code == 2 and failed.output.count("\n") == 1 and "error" in failed.output


# ------------------------------------------------------------------------------------------ corpus
@pytest.mark.skipif(not CORPUS.is_dir(), reason="../shared/sketches is not here")
@pytest.mark.parametrize("mode", ["groups", "auto"])
def test_every_corpus_sketch_loads_with_objects(mode):
    files = sorted(CORPUS.rglob("*.svg"))
    assert files
    for path in files:
        sketch = load_sketch(path, objects=mode)
        assert sketch.num_objects >= 1 and sum(len(obj.strokes) for obj in sketch.objects) == sketch.num_strokes
        union = sketch_triangles(sketch)
        corners = sketch.point_object[union]
        assert (corners == corners[:, :1]).all()
