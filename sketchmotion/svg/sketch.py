"""The sketch model: strokes as chains of cubic Bézier segments sharing their joint control points.

See :mod:`sketchmotion.conventions` for the coordinate and shape conventions.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Sequence

import numpy as np
import torch

from ..errors import ConfigError, SVGError


@dataclass(frozen=True)
class StrokeStyle:
    """How one stroke is drawn.

    ``width`` is the full stroke width in **canvas px**; ``source_width`` the same in source units.
    ``color`` is ``#rrggbb``; ``opacity`` in [0, 1] (stroke-opacity times inherited opacity).
    """

    color: str = "#000000"
    width: float = 3.0
    source_width: float = 3.0
    opacity: float = 1.0
    linecap: str = "round"
    linejoin: str = "round"


@dataclass(frozen=True)
class Stroke:
    """One stroke: ``segment_count`` consecutive rows of ``Sketch.segments`` from ``segment_start``.

    ``closed`` strokes end on the point they start with. ``element`` names the SVG element the
    stroke came from (tag and id when it had one), ``subpath`` its index within that element.

    ``object_id`` names the object the stroke belongs to (see :attr:`Sketch.objects`); ``""`` (the
    default, and what :func:`~sketchmotion.svg.objects.assign_objects` mode ``"none"`` sets) puts it
    in the one object :data:`WHOLE_SKETCH_ID`. ``group`` is the object the SVG's structure gives
    the stroke, as the reader found it: the outermost ``<g>`` (or element directly under the root
    ``<svg>``) with an ``id`` or ``inkscape:label``, else its top-level element (its id, or
    ``"element-N"``, N counted from 1 among the root's children); ``""`` for strokes built in code.
    ``group`` never changes; ``object_id`` is the assignment in effect (mode ``"groups"`` copies
    ``group`` into it).
    """

    segment_start: int
    segment_count: int
    closed: bool
    style: StrokeStyle = field(default_factory=StrokeStyle)
    element: str = "path"
    subpath: int = 0
    object_id: str = ""
    group: str = ""


WHOLE_SKETCH_ID = "sketch"
"""The id of the one object of a sketch whose strokes have no ``object_id`` (today's behaviour)."""


@dataclass(frozen=True)
class SketchObject:
    """One object of a sketch: its ``id`` and the indices of its strokes (ascending, into ``Sketch.strokes``)."""

    id: str
    strokes: tuple[int, ...]


@dataclass(frozen=True)
class CanvasMapping:
    """Affine map between the SVG's source units and the square canvas: ``canvas = source * scale + offset``.

    ``view_box`` is the source viewBox ``(min_x, min_y, width, height)`` and ``width``/``height``
    the root element's attributes as written (``None`` when absent), kept so that outputs can be
    written back in the file's own coordinates.
    """

    scale: float = 1.0
    offset_x: float = 0.0
    offset_y: float = 0.0
    view_box: tuple[float, float, float, float] = (0.0, 0.0, 256.0, 256.0)
    width: str | None = None
    height: str | None = None

    def to_canvas(self, xy: torch.Tensor) -> torch.Tensor:
        """``xy: (..., 2)`` source units -> ``(..., 2)`` canvas px."""
        offset = xy.new_tensor([self.offset_x, self.offset_y])
        return xy * self.scale + offset

    def to_source(self, xy: torch.Tensor) -> torch.Tensor:
        """``xy: (..., 2)`` canvas px -> ``(..., 2)`` source units."""
        offset = xy.new_tensor([self.offset_x, self.offset_y])
        return (xy - offset) / self.scale


class Sketch:
    """A vector sketch normalised to cubic Béziers in a square canvas.

    Attributes:
        points: ``(P, 2)`` float32, canvas px (y down). Joints between consecutive segments of a
            stroke are ONE point, so strokes stay connected when points move.
        segments: ``(S, 4)`` long, control-point indices into ``points``.
        segment_stroke: ``(S,)`` long, stroke index of every segment.
        strokes: ``K`` :class:`Stroke` records (style, closed flag, segment range).
        canvas_size: side of the square canvas in px.
        mapping: :class:`CanvasMapping` between source units and canvas px.
        warnings: human-readable notes gathered while loading (skipped elements, fills, ...).
        source: path of the file it was loaded from, if any.

    Objects: every stroke belongs to one object (``Stroke.object_id``); :attr:`objects` lists them
    (``O`` of them, first-appearance order) and :attr:`stroke_object`, :attr:`point_object`,
    :attr:`segment_object` give the object index of every stroke, point and segment.
    """

    def __init__(
        self,
        points: torch.Tensor,
        segments: torch.Tensor,
        strokes: Sequence[Stroke],
        canvas_size: int = 256,
        mapping: CanvasMapping | None = None,
        warnings: Sequence[str] = (),
        source: str | None = None,
    ) -> None:
        self.points = torch.as_tensor(points, dtype=torch.float32).reshape(-1, 2).contiguous()
        self.segments = torch.as_tensor(segments, dtype=torch.long).reshape(-1, 4).contiguous()
        self.strokes = list(strokes)
        self.canvas_size = int(canvas_size)
        self.mapping = mapping or CanvasMapping(view_box=(0.0, 0.0, float(canvas_size), float(canvas_size)))
        self.warnings = list(warnings)
        self.source = source
        stroke_of = torch.empty(self.segments.shape[0], dtype=torch.long)
        for stroke_idx, stroke in enumerate(self.strokes):
            stroke_of[stroke.segment_start : stroke.segment_start + stroke.segment_count] = stroke_idx
        self.segment_stroke = stroke_of
        self._validate()

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_strokes(
        cls,
        strokes: Sequence[Any],
        canvas_size: int = 256,
        widths: float | Sequence[float] = 3.0,
        closed: bool | Sequence[bool] = False,
        colors: str | Sequence[str] = "#000000",
        object_ids: str | Sequence[str] = "",
    ) -> "Sketch":
        """Build a sketch from control points given per stroke, in canvas px.

        ``strokes``: each an array ``(3n + 1, 2)`` of the stroke's control points (``n`` cubic
        segments chained end to start). A closed stroke's last point must equal its first; that
        point is then stored once. ``object_ids``: one for all strokes or one per stroke (``""``:
        the whole-sketch object, see :attr:`objects`).
        """
        num = len(strokes)
        object_ids = [object_ids] * num if isinstance(object_ids, str) else [str(o) for o in object_ids]
        if len(object_ids) != num:
            raise ConfigError(f"object_ids names {len(object_ids)} strokes; there are {num}")
        widths = [float(widths)] * num if isinstance(widths, (int, float)) else [float(w) for w in widths]
        closed = [bool(closed)] * num if isinstance(closed, bool) else [bool(c) for c in closed]
        colors = [colors] * num if isinstance(colors, str) else list(colors)
        all_points: list[np.ndarray] = []
        rows: list[list[int]] = []
        records: list[Stroke] = []
        base = 0
        for stroke_idx, ctrl in enumerate(strokes):
            ctrl = np.asarray(ctrl, dtype=np.float64).reshape(-1, 2)
            if ctrl.shape[0] < 4 or (ctrl.shape[0] - 1) % 3:
                raise SVGError(f"stroke {stroke_idx}: needs 3n+1 control points, got {ctrl.shape[0]}")
            nseg = (ctrl.shape[0] - 1) // 3
            is_closed = closed[stroke_idx]
            stored = ctrl[:-1] if is_closed else ctrl
            start = len(rows)
            for seg in range(nseg):
                idx = [base + 3 * seg + j for j in range(4)]
                if is_closed and seg == nseg - 1:
                    idx[3] = base
                rows.append(idx)
            all_points.append(stored)
            base += stored.shape[0]
            style = StrokeStyle(color=colors[stroke_idx], width=widths[stroke_idx], source_width=widths[stroke_idx])
            records.append(Stroke(start, nseg, is_closed, style, "path", 0, object_ids[stroke_idx]))
        points = torch.from_numpy(np.concatenate(all_points) if all_points else np.zeros((0, 2)))
        segs = torch.tensor(rows, dtype=torch.long).reshape(-1, 4)
        return cls(points, segs, records, canvas_size=canvas_size)

    def _validate(self) -> None:
        if self.segments.numel() == 0:
            raise SVGError("the sketch has no drawable strokes")
        if not torch.isfinite(self.points).all():
            raise SVGError("the sketch has NaN or infinite coordinates")
        if not all(math.isfinite(s.style.width) and math.isfinite(s.style.opacity) for s in self.strokes):
            raise SVGError("the sketch has NaN or infinite stroke widths or opacities")
        if int(self.segments.min()) < 0 or int(self.segments.max()) >= self.points.shape[0]:
            raise SVGError("segment indices out of range")
        covered = sum(s.segment_count for s in self.strokes)
        if covered != self.segments.shape[0]:
            raise SVGError("strokes do not cover the segments exactly")

    # ------------------------------------------------------------------ sizes and derived arrays
    @property
    def num_strokes(self) -> int:
        """``K``, the number of strokes."""
        return len(self.strokes)

    @property
    def num_points(self) -> int:
        """``P``, the number of (shared) control points."""
        return int(self.points.shape[0])

    @property
    def num_segments(self) -> int:
        """``S``, the number of cubic segments."""
        return int(self.segments.shape[0])

    @property
    def segment_widths(self) -> torch.Tensor:
        """``(S,)`` float32, full stroke width of every segment in canvas px."""
        widths = torch.tensor([s.style.width for s in self.strokes], dtype=torch.float32)
        return widths[self.segment_stroke]

    @property
    def stroke_widths(self) -> torch.Tensor:
        """``(K,)`` float32, full stroke width in canvas px."""
        return torch.tensor([s.style.width for s in self.strokes], dtype=torch.float32)

    @property
    def segment_colors(self) -> torch.Tensor:
        """``(S, 3)`` float32 RGB in [0, 1] of every segment's stroke."""
        rgb = torch.tensor([_hex_to_rgb(s.style.color) for s in self.strokes], dtype=torch.float32)
        return rgb[self.segment_stroke]

    @property
    def segment_opacity(self) -> torch.Tensor:
        """``(S,)`` float32 stroke opacity in [0, 1]."""
        return torch.tensor([s.style.opacity for s in self.strokes], dtype=torch.float32)[self.segment_stroke]

    def stroke_segments(self, stroke_idx: int) -> torch.Tensor:
        """``(n, 4)`` long, the segment rows of one stroke."""
        stroke = self.strokes[stroke_idx]
        return self.segments[stroke.segment_start : stroke.segment_start + stroke.segment_count]

    def stroke_point_indices(self, stroke_idx: int) -> list[int]:
        """The control-point indices of one stroke in drawing order (a closed stroke's first point once)."""
        rows = self.stroke_segments(stroke_idx).tolist()
        idx = [rows[0][0]]
        for row in rows:
            idx.extend(row[1:])
        if self.strokes[stroke_idx].closed:
            idx = idx[:-1]
        return idx

    @property
    def point_stroke(self) -> torch.Tensor:
        """``(P,)`` long, the stroke that owns each control point."""
        owner = torch.zeros(self.num_points, dtype=torch.long)
        owner[self.segments.reshape(-1)] = self.segment_stroke.repeat_interleave(4)
        return owner

    # ------------------------------------------------------------------ objects
    @property
    def objects(self) -> list[SketchObject]:
        """The ``O`` objects of the sketch in order of first appearance (by stroke index).

        Strokes with the same ``object_id`` form one object; strokes whose ``object_id`` is ``""``
        belong to the object :data:`WHOLE_SKETCH_ID` (``"sketch"``), so a sketch without any object
        ids is ONE object holding every stroke.
        """
        members: dict[str, list[int]] = {}
        for stroke_idx, stroke in enumerate(self.strokes):
            members.setdefault(stroke.object_id or WHOLE_SKETCH_ID, []).append(stroke_idx)
        return [SketchObject(object_id, tuple(strokes)) for object_id, strokes in members.items()]

    @property
    def num_objects(self) -> int:
        """``O``, the number of objects (at least 1)."""
        return len({stroke.object_id or WHOLE_SKETCH_ID for stroke in self.strokes})

    @property
    def stroke_object(self) -> torch.Tensor:
        """``(K,)`` long, the index into :attr:`objects` of every stroke's object.

        This and :attr:`point_object`, :attr:`segment_object` live on the sketch's device (CPU),
        also inside a ``torch.device("meta")`` context.
        """
        index: dict[str, int] = {}
        owner = [index.setdefault(stroke.object_id or WHOLE_SKETCH_ID, len(index)) for stroke in self.strokes]
        return torch.tensor(owner, dtype=torch.long, device=self.segments.device)

    @property
    def point_object(self) -> torch.Tensor:
        """``(P,)`` long, the index into :attr:`objects` of every control point's object.

        A point shared by strokes of two objects belongs to the object of the first of those strokes
        (lowest stroke index); a point no segment uses (none in a loaded sketch) to object 0.
        """
        device = self.segments.device  # the sketch's own (CPU), even under a default-device context
        first = torch.full((self.num_points,), self.num_strokes, dtype=torch.long, device=device)
        first.scatter_reduce_(0, self.segments.reshape(-1), self.segment_stroke.repeat_interleave(4), reduce="amin")
        stroke_object = torch.cat([self.stroke_object, torch.zeros(1, dtype=torch.long, device=device)])  # index K: unused
        return stroke_object[first]

    @property
    def segment_object(self) -> torch.Tensor:
        """``(S,)`` long, the index into :attr:`objects` of every segment's object."""
        return self.stroke_object[self.segment_stroke]

    def with_objects(self, assignment: Sequence[str]) -> "Sketch":
        """A copy whose strokes' ``object_id`` are ``assignment`` (``K`` str, one per stroke; ``""``: the
        whole-sketch object). Points, topology, styles and ``group`` are unchanged.

        Raises:
            ConfigError: ``assignment`` is not ``K`` strings.
        """
        if isinstance(assignment, str):
            raise ConfigError("the object assignment must be a sequence of object ids, one per stroke, not one string")
        assignment = list(assignment)
        if len(assignment) != self.num_strokes:
            raise ConfigError(f"the object assignment names {len(assignment)} strokes; the sketch has {self.num_strokes}")
        bad = [value for value in assignment if not isinstance(value, str)]
        if bad:
            raise ConfigError(f"object ids must be strings, got {bad[0]!r}")
        strokes = [replace(stroke, object_id=object_id) for stroke, object_id in zip(self.strokes, assignment)]
        return Sketch(self.points, self.segments, strokes, self.canvas_size, self.mapping, self.warnings, self.source)

    def centroid(self) -> torch.Tensor:
        """``(2,)`` mean of the control points, canvas px."""
        return self.points.mean(dim=0)

    def same_topology(self, other: "Sketch") -> bool:
        """Whether ``other`` has the same control points and segments (an animation of one can drive the other)."""
        return self.num_points == other.num_points and torch.equal(self.segments, other.segments)

    def with_points(self, points: torch.Tensor) -> "Sketch":
        """A copy with other ``(P, 2)`` canvas-px points and the same topology and styles."""
        points = torch.as_tensor(points, dtype=torch.float32)
        if points.shape != self.points.shape:
            raise ValueError(f"points must be {tuple(self.points.shape)}, got {tuple(points.shape)}")
        return Sketch(points.detach().cpu(), self.segments, self.strokes, self.canvas_size, self.mapping, self.warnings, self.source)

    def rescaled(self, canvas_size: int) -> "Sketch":
        """The same drawing fitted into a canvas of another size (points, widths and mapping scaled)."""
        factor = canvas_size / self.canvas_size
        strokes = [replace(s, style=replace(s.style, width=s.style.width * factor)) for s in self.strokes]
        m = self.mapping
        mapping = replace(m, scale=m.scale * factor, offset_x=m.offset_x * factor, offset_y=m.offset_y * factor)
        return Sketch(self.points * factor, self.segments, strokes, canvas_size, mapping, self.warnings, self.source)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (points as nested lists of float, canvas px)."""
        return {
            "points": self.points.tolist(),
            "segments": self.segments.tolist(),
            "strokes": [asdict(s) for s in self.strokes],
            "canvas_size": self.canvas_size,
            "mapping": asdict(self.mapping),
            "warnings": list(self.warnings),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Sketch":
        """Inverse of :meth:`to_dict`."""
        strokes = [Stroke(**{**s, "style": StrokeStyle(**s["style"])}) for s in data["strokes"]]
        m = dict(data["mapping"])
        m["view_box"] = tuple(m["view_box"])
        return cls(
            torch.tensor(data["points"], dtype=torch.float32),
            torch.tensor(data["segments"], dtype=torch.long),
            strokes,
            data["canvas_size"],
            CanvasMapping(**m),
            data.get("warnings", []),
            data.get("source"),
        )

    def __repr__(self) -> str:
        return (
            f"Sketch(strokes={self.num_strokes}, segments={self.num_segments}, points={self.num_points}, "
            f"canvas_size={self.canvas_size}"
            + (f", objects={self.num_objects})" if self.num_objects > 1 else ")")
        )


def _hex_to_rgb(color: str) -> tuple[float, float, float]:
    color = color.lstrip("#")
    if len(color) != 6:
        return (0.0, 0.0, 0.0)
    return tuple(int(color[i : i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]


def fit_mapping(
    bounds: tuple[float, float, float, float],
    canvas_size: int,
    margin: float = 0.05,
    view_box: tuple[float, float, float, float] | None = None,
    width: str | None = None,
    height: str | None = None,
) -> CanvasMapping:
    """Mapping that fits the box ``(min_x, min_y, max_x, max_y)`` (source units) into the canvas.

    Aspect is kept and the drawing centred, with ``margin`` (a fraction of the canvas) on the
    longer side. A degenerate box (a single point or a horizontal line) still gets a finite scale.
    """
    min_x, min_y, max_x, max_y = bounds
    span = max(max_x - min_x, max_y - min_y)
    if not math.isfinite(span):
        raise SVGError("the drawing has non-finite coordinates")
    if span <= 1e-12:
        span = 1.0
    scale = canvas_size * (1.0 - 2.0 * margin) / span
    cx, cy = (min_x + max_x) / 2.0, (min_y + max_y) / 2.0
    offset_x = canvas_size / 2.0 - cx * scale
    offset_y = canvas_size / 2.0 - cy * scale
    vb = view_box or (min_x, min_y, max_x - min_x, max_y - min_y)
    return CanvasMapping(scale, offset_x, offset_y, tuple(float(v) for v in vb), width, height)  # type: ignore[arg-type]
