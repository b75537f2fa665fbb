"""Which strokes of a sketch form one object, and a Delaunay mesh per object.

An object is a set of strokes that moves as one thing (its own global motion, its own mesh, its
own prompt). :func:`assign_objects` sets every stroke's ``Stroke.object_id`` by one of
:data:`OBJECT_MODES` or from an objects JSON file; :attr:`Sketch.objects
<sketchmotion.svg.sketch.Sketch.objects>` then lists them.

* ``"none"`` (the default everywhere but ``inspect``): ONE object, ``"sketch"`` — today's behaviour;
* ``"groups"``: the objects the SVG's structure gives (``Stroke.group``, see
  :mod:`sketchmotion.svg.reader`): the outermost named ``<g>``, else each top-level element;
* ``"auto"``: strokes that touch or nearly touch are one object (see :data:`AUTO_GAP_WIDTHS`);
* a path to a JSON file::

      {"objects": [{"id": "kite", "strokes": [0, 1, 2]},
                   {"id": "ball", "ids": ["ball"]}],
       "prompts": {"kite": "moving left", "ball": "moving right"}}

  ``strokes`` are stroke indices (as ``inspect`` numbers them); ``ids`` are group or element ids
  as the reader records them (a stroke matches when its ``group`` or its element's ``id`` is one
  of them); an object may give both. Strokes no object names form one more object,
  :data:`REST_ID` (a reserved id: an object of the file may not take it, or the strokes it does
  not name would silently join it). ``prompts`` (optional, :func:`read_object_prompts`) gives a text prompt per
  object id.

:func:`object_triangles` / :func:`sketch_triangles` triangulate each object on its own points,
so no triangle spans two objects; the ARAP loss and ``inspect`` use this mesh.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..bounded_io import parse_json, read_text
from ..errors import InputError
from ..geometry.bezier import bernstein, segment_control_points
from ..geometry.mesh import delaunay_triangles
from ..limits import MAX_OBJECTS_FILE_BYTES
from .sketch import Sketch
from .. import names as _names

OBJECT_MODES = _names.OBJECT_MODES
"""The named ways of grouping strokes into objects (besides an objects JSON file)."""
AUTO_GAP_WIDTHS = 1.5
"""``auto``: two strokes are one object when their centre lines come within this many times the
larger of the two strokes' widths (canvas px) of each other; 1.5 joins strokes whose painted
edges touch or leave a gap of up to half a stroke width."""
AUTO_OBJECT_PREFIX = "object-"
"""``auto`` names its objects ``object-1``, ``object-2``, … in order of their first stroke."""
REST_ID = "rest"
"""The object of the strokes an objects JSON file does not name."""
MAX_AUTO_SAMPLES = 1_000_000
"""``auto`` samples the strokes at most this many times in all (spacing widened beyond it)."""
_MAX_SAMPLES_PER_SEGMENT = 256
_MIN_SAMPLE_SPACING_PX = 0.1
_JSON_KEYS = ("objects", "prompts")
_OBJECT_KEYS = ("id", "strokes", "ids")


def assign_objects(sketch: Sketch, mode_or_path: str | os.PathLike) -> Sketch:
    """A copy of ``sketch`` whose strokes' ``object_id`` follow ``mode_or_path``.

    Args:
        sketch: the sketch (points in canvas px; ``Stroke.group`` as the reader set it).
        mode_or_path: one of :data:`OBJECT_MODES` or the path of an objects JSON file (see the
            module docstring).

    Returns:
        The sketch with the same points, topology and styles; ``sketch.objects`` lists the objects.

    Raises:
        InputError: an unknown mode, or an objects file that is missing, not JSON, or names
            strokes or ids the sketch does not have, or a stroke twice (one line naming it).
    """
    if isinstance(mode_or_path, str) and mode_or_path in OBJECT_MODES:
        if mode_or_path == "none":
            return sketch.with_objects([""] * sketch.num_strokes)
        if mode_or_path == "groups":
            return sketch.with_objects([stroke.group for stroke in sketch.strokes])
        return sketch.with_objects(auto_object_ids(sketch))
    path = Path(mode_or_path)
    if not isinstance(mode_or_path, os.PathLike) and path.suffix.lower() != ".json" and not path.is_file():
        raise InputError(
            f"objects must be one of {', '.join(OBJECT_MODES)} or the path of an objects .json file, got {str(mode_or_path)!r}"
        )
    return sketch.with_objects(_assignment_from_file(sketch, path))


def read_object_prompts(path: str | os.PathLike) -> dict[str, str]:
    """The optional ``"prompts"`` of an objects JSON file: ``{object id: prompt}`` ({} without it).

    Raises:
        InputError: the file is missing or not JSON, ``prompts`` is not an object of non-empty
            strings, or it names an object the file does not define (nor :data:`REST_ID`).
    """
    path = Path(path)
    data = _read_objects_json(path)
    prompts = data.get("prompts", {})
    if not isinstance(prompts, dict):
        raise InputError(f"objects file {path.name}: \"prompts\" must be an object of {{object id: prompt}}")
    defined = {entry["id"] for entry in data["objects"]} | {REST_ID}
    result: dict[str, str] = {}
    for object_id, prompt in prompts.items():
        if object_id not in defined:
            raise InputError(f"objects file {path.name}: a prompt names object {object_id!r}, which the file does not define")
        if not isinstance(prompt, str) or not prompt.strip():
            raise InputError(f"objects file {path.name}: the prompt of {object_id!r} must be a non-empty string")
        result[object_id] = prompt.strip()
    return result


# ------------------------------------------------------------------------------------------ auto
def auto_object_ids(sketch: Sketch) -> list[str]:
    """``auto``: ``K`` object ids, one per stroke, joining strokes that touch or nearly touch.

    Each stroke is sampled along its cubics (spacing a quarter of its own gap, at least
    0.1 px); two strokes are joined when samples of theirs lie within :data:`AUTO_GAP_WIDTHS` times
    the larger of their widths (canvas px); objects are the connected components of that relation
    (so A–B and B–C make A, B, C one object), named ``object-1``, ``object-2``, … in order of their
    first stroke. A k-d tree finds the close sample pairs; nothing loops over points in Python.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    num_strokes = sketch.num_strokes
    samples, sample_stroke = _stroke_samples(sketch)
    gap = AUTO_GAP_WIDTHS * sketch.stroke_widths.double().numpy()  # (K,) px
    tree = cKDTree(samples)
    pairs = tree.query_pairs(float(gap.max()), output_type="ndarray")  # (M, 2) sample indices, all in C
    first, second = sample_stroke[pairs[:, 0]], sample_stroke[pairs[:, 1]]
    distance = np.linalg.norm(samples[pairs[:, 0]] - samples[pairs[:, 1]], axis=1)
    linked = (first != second) & (distance <= np.maximum(gap[first], gap[second]))
    first, second = first[linked], second[linked]
    links = coo_matrix((np.ones(first.shape[0], dtype=np.int8), (first, second)), shape=(num_strokes, num_strokes))
    _, labels = connected_components(links, directed=False)
    # Name components by their first stroke, whatever order scipy numbered them in.
    order: dict[int, int] = {}
    for label in labels.tolist():
        order.setdefault(label, len(order) + 1)
    return [f"{AUTO_OBJECT_PREFIX}{order[label]}" for label in labels.tolist()]


def _stroke_samples(sketch: Sketch) -> tuple[np.ndarray, np.ndarray]:
    """Points along every stroke: ``(N, 2)`` float64 canvas px and ``(N,)`` int64 stroke index.

    A segment gets ``ceil(control polygon length / spacing)`` evenly spaced parameters plus its
    end (the polygon bounds the arc length), at most :data:`_MAX_SAMPLES_PER_SEGMENT`, with the
    spacing widened uniformly if the total would pass :data:`MAX_AUTO_SAMPLES`.
    """
    ctrl = segment_control_points(sketch.points.double(), sketch.segments)  # (S, 4, 2)
    polygon = torch.linalg.vector_norm(ctrl[:, 1:] - ctrl[:, :-1], dim=-1).sum(-1)  # (S,)
    spacing = (AUTO_GAP_WIDTHS * sketch.segment_widths.double() / 4).clamp_min(_MIN_SAMPLE_SPACING_PX)
    pieces = torch.ceil(polygon / spacing).clamp(1, _MAX_SAMPLES_PER_SEGMENT).long()
    total = int((pieces + 1).sum())
    if total > MAX_AUTO_SAMPLES:
        pieces = torch.ceil(pieces * (MAX_AUTO_SAMPLES / total)).clamp_min(1).long()
    per_segment = pieces + 1  # t = 0, 1/n, ..., 1
    segment_idx = torch.repeat_interleave(torch.arange(ctrl.shape[0]), per_segment)
    starts = torch.cumsum(per_segment, 0) - per_segment
    step = torch.arange(int(per_segment.sum())) - starts[segment_idx]
    t = step.double() / pieces[segment_idx].double()  # (N,)
    points = torch.einsum("nj,njc->nc", bernstein(t), ctrl[segment_idx])
    return points.numpy(), sketch.segment_stroke[segment_idx].numpy()


# ------------------------------------------------------------------------------------------ JSON files
def _read_objects_json(path: Path) -> dict[str, Any]:
    """The checked top level of an objects file: ``objects`` a list of ``{"id", "strokes"?, "ids"?}``."""
    if not path.exists():
        raise InputError(f"objects file {str(path)!r} does not exist")
    # a regular file of at most MAX_OBJECTS_FILE_BYTES: a FIFO or /dev/zero is refused, not waited on or read forever
    data = parse_json(read_text(path, "objects file", MAX_OBJECTS_FILE_BYTES), f"objects file {path.name}")
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise InputError(f"objects file {path.name} must be a JSON object with a list \"objects\"")
    unknown = sorted(set(data) - set(_JSON_KEYS))
    if unknown:
        raise InputError(f"objects file {path.name}: unknown key {unknown[0]!r} (known: {', '.join(_JSON_KEYS)})")
    seen: set[str] = set()
    for position, entry in enumerate(data["objects"], start=1):
        where = f"objects file {path.name}, object {position}"
        if not isinstance(entry, dict):
            raise InputError(f"{where} must be a JSON object {{\"id\", \"strokes\" or \"ids\"}}")
        extra = sorted(set(entry) - set(_OBJECT_KEYS))
        if extra:
            raise InputError(f"{where}: unknown key {extra[0]!r} (known: {', '.join(_OBJECT_KEYS)})")
        object_id = entry.get("id")
        if not isinstance(object_id, str) or not object_id.strip():
            raise InputError(f"{where} needs a non-empty string \"id\"")
        if object_id in seen:
            raise InputError(f"objects file {path.name} defines object {object_id!r} twice")
        if object_id == REST_ID:  # it would silently take every stroke the file does not name
            raise InputError(
                f"objects file {path.name}: the id {REST_ID!r} is reserved for the strokes no object names; "
                "give the object another id (a prompt for \"rest\" guides those strokes)"
            )
        seen.add(object_id)
        if "strokes" not in entry and "ids" not in entry:
            raise InputError(f"objects file {path.name}: object {object_id!r} needs \"strokes\" (indices) or \"ids\" (group ids)")
        for key in ("strokes", "ids"):
            if key in entry and not isinstance(entry[key], list):
                raise InputError(f"objects file {path.name}: \"{key}\" of object {object_id!r} must be a list")
    return data


def _assignment_from_file(sketch: Sketch, path: Path) -> list[str]:
    """``K`` object ids from an objects file (strokes it does not name: :data:`REST_ID`)."""
    data = _read_objects_json(path)
    owner: list[str | None] = [None] * sketch.num_strokes
    known_ids = _stroke_ids(sketch)
    last = sketch.num_strokes - 1
    for entry in data["objects"]:
        object_id = entry["id"]
        where = f"objects file {path.name}: object {object_id!r}"
        members: list[int] = []
        indices = entry.get("strokes", [])
        for stroke_idx in indices:
            if isinstance(stroke_idx, bool) or not isinstance(stroke_idx, int):
                raise InputError(f"{where}: stroke {stroke_idx!r} is not a stroke index")
            if not 0 <= stroke_idx <= last:
                raise InputError(f"{where}: stroke {stroke_idx} does not exist (the sketch has strokes 0 to {last})")
        if len(set(indices)) != len(indices):
            repeated = next(i for i in indices if indices.count(i) > 1)
            raise InputError(f"{where} lists stroke {repeated} twice")
        members.extend(indices)
        ids = entry.get("ids", [])
        for ident in ids:
            if not isinstance(ident, str):
                raise InputError(f"{where}: id {ident!r} is not a string")
        if len(set(ids)) != len(ids):
            repeated = next(i for i in ids if ids.count(i) > 1)
            raise InputError(f"{where} lists id {repeated!r} twice")
        for ident in ids:
            if ident not in known_ids:
                available = ", ".join(sorted(known_ids)[:8]) + (", …" if len(known_ids) > 8 else "")
                raise InputError(f"{where}: no group or element has id {ident!r} (ids: {available or 'none'})")
            members.extend(known_ids[ident])
        if not members:
            raise InputError(f"{where} names no strokes")
        for stroke_idx in dict.fromkeys(members):
            if owner[stroke_idx] is not None and owner[stroke_idx] != object_id:
                raise InputError(f"objects file {path.name}: stroke {stroke_idx} is in both {owner[stroke_idx]!r} and {object_id!r}")
            owner[stroke_idx] = object_id
    return [object_id if object_id is not None else REST_ID for object_id in owner]


def _stroke_ids(sketch: Sketch) -> dict[str, list[int]]:
    """``{id: stroke indices}`` for every group id and element id the reader recorded."""
    found: dict[str, list[int]] = {}
    for stroke_idx, stroke in enumerate(sketch.strokes):
        names = {stroke.group} if stroke.group else set()
        if "#" in stroke.element:
            names.add(stroke.element.split("#", 1)[1])
        for name in names:
            found.setdefault(name, []).append(stroke_idx)
    return found


# ------------------------------------------------------------------------------------------ meshes
def object_triangles(sketch: Sketch, drop_long_edges: float | None = None) -> list[torch.Tensor]:
    """The Delaunay mesh of every object, each on that object's control points only.

    Args:
        sketch: the sketch; its objects are :attr:`Sketch.objects` (points by
            :attr:`Sketch.point_object`: a point shared by two objects belongs to the first).
        drop_long_edges: as :func:`~sketchmotion.geometry.mesh.delaunay_triangles`, the median
            taken per object.

    Returns:
        ``O`` tensors ``(T_o, 3)`` long, indices into ``sketch.points`` (not into the object's
        subset). An object with fewer than 3 distinct points, or only collinear ones (a single
        straight line), has no triangles: ``(0, 3)``, so nothing holds its shape in ARAP. With ONE
        object this is exactly ``delaunay_triangles(sketch.points, drop_long_edges)``.
    """
    if sketch.num_objects == 1:
        return [delaunay_triangles(sketch.points, drop_long_edges=drop_long_edges)]
    point_object = sketch.point_object
    meshes = []
    for object_idx in range(sketch.num_objects):
        members = torch.nonzero(point_object == object_idx).reshape(-1)
        local = delaunay_triangles(sketch.points[members], drop_long_edges=drop_long_edges)
        meshes.append(members[local].reshape(-1, 3))
    return meshes


def sketch_triangles(sketch: Sketch, drop_long_edges: float | None = None) -> torch.Tensor:
    """``(T, 3)`` long: the union of :func:`object_triangles`, object by object (no triangle spans two objects)."""
    return torch.cat(object_triangles(sketch, drop_long_edges), dim=0)


def triangle_object(sketch: Sketch, triangles: torch.Tensor) -> torch.Tensor:
    """``(T,)`` long, the object index of every triangle of ``triangles (T, 3)`` (that of its first corner)."""
    triangles = torch.as_tensor(triangles, dtype=torch.long).reshape(-1, 3)
    return sketch.point_object[triangles[:, 0]]


def object_facts(sketch: Sketch, triangles: torch.Tensor | None = None) -> list[dict[str, Any]]:
    """One JSON-ready dict per object: ``{"id", "strokes" (stroke indices), "triangles" (count), "points" (count)}``.

    ``triangles``: ``(T, 3)`` mesh, default :func:`sketch_triangles`; each triangle counts for
    the object of its first corner, so the objects' counts sum to ``T``. ``points`` counts the
    control points :attr:`Sketch.point_object` gives the object.
    """
    if triangles is None:
        triangles = sketch_triangles(sketch)
    num_objects = sketch.num_objects
    per_triangle = torch.bincount(triangle_object(sketch, triangles), minlength=num_objects)
    per_point = torch.bincount(sketch.point_object, minlength=num_objects)
    return [
        {"id": obj.id, "strokes": list(obj.strokes), "triangles": int(per_triangle[idx]), "points": int(per_point[idx])}
        for idx, obj in enumerate(sketch.objects)
    ]
