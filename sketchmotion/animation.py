"""The animation model: a sketch plus per-frame control points, saved losslessly as one ``.npz``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .bounded_io import parse_json, read_npz
from .errors import AnimationFileError, SketchMotionError
from .io import atomic_path
from .limits import (
    MAX_ANIMATION_CANVAS, MAX_ANIMATION_HEADER_CHARS, MAX_ANIMATION_POINT_FRAMES, MAX_ANIMATION_POINTS, MAX_FRAMES, MAX_NPZ_BYTES,
    MIN_FPS,
)
from .svg.painting import LINECAPS, LINEJOINS
from .svg.sketch import CanvasMapping, Sketch, Stroke, StrokeStyle

FORMAT = "sketchmotion.animation"
FORMAT_VERSION = 1


class Animation:
    """A sketch animated over ``F`` frames.

    Attributes:
        sketch: the input :class:`~sketchmotion.svg.sketch.Sketch` (rest pose, topology, styles).
        points: ``(F, P, 2)`` float32, canvas px, the control points of every frame.
        fps: frames per second of playback.
        metadata: JSON-serialisable dict (prompt, config, metrics, ...).
    """

    def __init__(self, sketch: Sketch, points: torch.Tensor | np.ndarray, fps: float = 8.0, metadata: dict[str, Any] | None = None) -> None:
        points = torch.as_tensor(points).detach().to("cpu", torch.float32)
        if points.ndim == 2:
            points = points[None]
        if points.ndim != 3 or points.shape[1:] != sketch.points.shape:
            raise ValueError(f"points must be (F, {sketch.num_points}, 2), got {tuple(points.shape)}")
        if points.shape[0] < 1:
            raise ValueError("an animation needs at least one frame")
        if not torch.isfinite(points).all():
            raise ValueError("animation points contain NaN or infinite values")
        if not (fps > 0 and np.isfinite(fps)):
            raise ValueError(f"fps must be positive, got {fps}")
        self.sketch = sketch
        self.points = points.contiguous()
        self.fps = float(fps)
        self.metadata = dict(metadata or {})

    @property
    def num_frames(self) -> int:
        """``F``."""
        return int(self.points.shape[0])

    @property
    def duration(self) -> float:
        """Seconds for one pass through the frames."""
        return self.num_frames / self.fps

    @property
    def loop(self) -> bool:
        """Whether the motion loops (a ``--loop`` run: ``metadata["loop"]``): frame ``F`` would be frame 0."""
        return self.metadata.get("loop") is True

    def resampled(self, fps: float, interpolate: str = "cubic") -> "Animation":
        """The same clip at ``fps``: this animation's frames are keyframes, the control points are
        resampled in time between them (:func:`~sketchmotion.geometry.timing.resample_keyframes`,
        ``interpolate`` ``"cubic"`` or ``"linear"``, periodic when :attr:`loop`).

        Keeps the duration (``F · fps / self.fps`` frames, rounded) and frame 0 (the keyframe itself);
        returns ``self`` when ``fps`` is this animation's rate. The metadata gains ``"keyframes"``:
        ``{"frames", "fps", "interpolate"}`` of the source.
        """
        from .geometry.timing import resample_keyframes, resample_times

        if fps == self.fps:
            return self
        times = resample_times(self.num_frames, self.fps, fps)
        points = resample_keyframes(self.points.double(), times, interpolate, periodic=self.loop).float()
        metadata = {**self.metadata, "keyframes": {"frames": self.num_frames, "fps": self.fps, "interpolate": interpolate}}
        return Animation(self.sketch, points, fps, metadata)

    def frame_sketch(self, frame_idx: int) -> Sketch:
        """The sketch posed as frame ``frame_idx``."""
        return self.sketch.with_points(self.points[frame_idx])

    @classmethod
    def static(cls, sketch: Sketch, num_frames: int, fps: float = 8.0) -> "Animation":
        """Every frame equal to the rest pose."""
        return cls(sketch, sketch.points[None].repeat(num_frames, 1, 1), fps)

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz``: ``points`` (F, P, 2) float32 plus a JSON header (sketch, fps, metadata)."""
        path = Path(path)
        header = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fps": self.fps,
            "sketch": self.sketch.to_dict(),
            "metadata": self.metadata,
        }
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, points=self.points.numpy(), header=np.array(json.dumps(header)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Animation":
        """Read a file written by :meth:`save`; raises :class:`AnimationFileError` otherwise.

        The file is untrusted: its members' declared shapes are checked against
        :data:`~sketchmotion.limits.MAX_FRAMES`, :data:`~sketchmotion.limits.MAX_ANIMATION_POINTS`,
        :data:`~sketchmotion.limits.MAX_ANIMATION_POINT_FRAMES` and
        :data:`~sketchmotion.limits.MAX_ANIMATION_HEADER_CHARS` before anything is inflated
        (:func:`~sketchmotion.bounded_io.read_npz`; nothing is unpickled), and the JSON header is
        parsed field by field (:func:`sketch_from_record`): a malformed file is one line, never a crash.
        """
        path = Path(path)
        if not path.exists():
            raise AnimationFileError(f"animation file not found: {path}")
        arrays = read_npz(path, "animation file", lambda *member: _check_member(*member, where=str(path)), MAX_NPZ_BYTES,
                          AnimationFileError, "a sketchmotion animation file")
        if "points" not in arrays or "header" not in arrays:
            raise AnimationFileError(f"{path} is not a sketchmotion animation file (it lacks points or header)")
        header = parse_json(str(arrays["header"][()]), f"the header of {path}", AnimationFileError)
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise AnimationFileError(f"{path} is not a sketchmotion animation file")
        version = header.get("version", 0)
        if isinstance(version, bool) or not isinstance(version, int):
            raise AnimationFileError(f"{path}: the header's version must be an integer, got {_shown(version)}")
        if version > FORMAT_VERSION:
            raise AnimationFileError(f"{path} was written by a newer sketchmotion (format {version})")
        fps = header.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and fps >= MIN_FPS):
            raise AnimationFileError(f"{path}: fps must be a finite number >= {MIN_FPS}, got {_shown(fps)}")
        metadata = header.get("metadata") or {}
        if not isinstance(metadata, dict):
            raise AnimationFileError(f"{path}: the header's metadata must be an object")
        sketch = sketch_from_record(header.get("sketch"), f"{path}")
        points = arrays["points"]
        if points.shape[1] != sketch.num_points:
            raise AnimationFileError(f"{path}: points has {points.shape[1]} points a frame, its sketch {sketch.num_points}")
        try:
            return cls(sketch, torch.from_numpy(points.astype(np.float32)), float(fps), metadata)
        except ValueError as exc:
            raise AnimationFileError(f"{path}: {exc}") from None

    def __repr__(self) -> str:
        return f"Animation(frames={self.num_frames}, fps={self.fps:g}, sketch={self.sketch!r})"


def _check_member(name: str, shape: tuple[int, ...], dtype: np.dtype, where: str) -> bool:
    """The budget of an animation file's members (see :meth:`Animation.load`): True for the two it reads."""
    if name == "points":
        if dtype.kind != "f" or len(shape) != 3 or shape[2] != 2:
            raise AnimationFileError(f"{where}: points must be (frames, points, 2) floats, the file declares {shape} {dtype}")
        frames, num_points = shape[0], shape[1]
        if not 1 <= frames <= MAX_FRAMES:
            raise AnimationFileError(f"{where}: the animation declares {frames} frames (the limit is 1 to {MAX_FRAMES})")
        if not 1 <= num_points <= MAX_ANIMATION_POINTS:
            raise AnimationFileError(f"{where}: the animation declares {num_points} points a frame (the limit is {MAX_ANIMATION_POINTS})")
        if frames * num_points > MAX_ANIMATION_POINT_FRAMES:
            raise AnimationFileError(
                f"the animation declares {frames} x {num_points} control points (the limit is {MAX_ANIMATION_POINT_FRAMES} in all)"
            )
        return True
    if name == "header":
        if dtype.kind != "U" or shape != ():
            raise AnimationFileError(f"{where}: the header must be one text, the file declares {shape} {dtype}")
        if dtype.itemsize // 4 > MAX_ANIMATION_HEADER_CHARS:
            raise AnimationFileError(
                f"the header declares {dtype.itemsize // 4} characters (the limit is {MAX_ANIMATION_HEADER_CHARS})"
            )
        return True
    return False  # another member (a later format's): its header was checked, it is not read


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:39] + "…"


def _number(value: Any, where: str, *, positive: bool = False, non_negative: bool = False) -> float:
    if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (positive and value <= 0)
            or (non_negative and value < 0)):
        bound = " > 0" if positive else " >= 0" if non_negative else ""
        raise AnimationFileError(f"{where} must be a finite number{bound}, got {_shown(value)}")
    return float(value)


def _integer(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise AnimationFileError(f"{where} must be an integer in [{low}, {high}], got {_shown(value)}")
    return value


def _text(value: Any, where: str, optional: bool = False) -> str | None:
    if (value is None and optional) or (isinstance(value, str) and len(value) <= _MAX_NAME_CHARS):
        return value
    raise AnimationFileError(f"{where} must be a text of at most {_MAX_NAME_CHARS} characters, got {_shown(value)}")


def _array(value: Any, where: str, kinds: str, columns: int) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (ValueError, TypeError, OverflowError):
        array = np.asarray(None)
    if array.dtype.kind not in kinds or array.ndim != 2 or array.shape[1] != columns or array.shape[0] == 0:
        raise AnimationFileError(f"{where} must be a non-empty list of {columns}-number rows")
    return array


def _record(value: Any, where: str, keys: tuple[str, ...], required: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise AnimationFileError(f"{where} must be an object")
    unknown = sorted(set(value) - set(keys))
    missing = [key for key in required if key not in value]
    if unknown or missing:
        raise AnimationFileError(f"{where}: " + (f"unknown key {unknown[0]!r}" if unknown else f"missing {missing[0]!r}"))
    return value


_MAX_NAME_CHARS = 4096
"""Longest text field of a sketch record (an element label, a colour, a viewBox attribute)."""
_COLOR = re.compile(r"#[0-9a-fA-F]{6}")
_SKETCH_KEYS = ("points", "segments", "strokes", "canvas_size", "mapping", "warnings", "source")
_STROKE_KEYS = ("segment_start", "segment_count", "closed", "style", "element", "subpath", "object_id", "group")
_STYLE_KEYS = ("color", "width", "source_width", "opacity", "linecap", "linejoin")
_MAPPING_KEYS = ("scale", "offset_x", "offset_y", "view_box", "width", "height")


def sketch_from_record(record: Any, where: str) -> Sketch:
    """The :class:`Sketch` of an animation header's ``sketch`` record (:meth:`Sketch.to_dict`), every
    field type- and range-checked: points finite, segments indexing them, strokes covering the
    segments in order, colours ``#rrggbb`` and caps / joins SVG keywords (they are written into
    SVG and HTML outputs), the canvas mapping's scale finite and > 0. :class:`AnimationFileError` otherwise."""
    record = _record(record, f"{where}: sketch", _SKETCH_KEYS, _SKETCH_KEYS[:5])
    canvas_size = _integer(record["canvas_size"], f"{where}: canvas_size", 1, MAX_ANIMATION_CANVAS)
    points = _array(record["points"], f"{where}: the sketch's points", "iuf", 2).astype(np.float32)
    if not np.isfinite(points).all():
        raise AnimationFileError(f"{where}: the sketch's points must be finite")
    if points.shape[0] > MAX_ANIMATION_POINTS:
        raise AnimationFileError(f"{where}: the sketch has {points.shape[0]} points (the limit is {MAX_ANIMATION_POINTS})")
    segments = _array(record["segments"], f"{where}: the sketch's segments", "iu", 4)
    if segments.min() < 0 or segments.max() >= points.shape[0]:
        raise AnimationFileError(f"{where}: the sketch's segments index points it does not have")
    strokes_data = record["strokes"]
    if not isinstance(strokes_data, list) or not strokes_data:
        raise AnimationFileError(f"{where}: the sketch's strokes must be a non-empty list")
    strokes, next_segment = [], 0
    for stroke_idx, item in enumerate(strokes_data):
        at = f"{where}: stroke {stroke_idx}"
        item = _record(item, at, _STROKE_KEYS, _STROKE_KEYS[:4])
        start = _integer(item["segment_start"], f"{at}: segment_start", next_segment, next_segment)
        count = _integer(item["segment_count"], f"{at}: segment_count", 1, segments.shape[0] - start)
        next_segment = start + count
        if not isinstance(item["closed"], bool):
            raise AnimationFileError(f"{at}: closed must be true or false")
        style = _record(item["style"], f"{at}: style", _STYLE_KEYS, _STYLE_KEYS)
        color = _text(style["color"], f"{at}: color")
        if not _COLOR.fullmatch(color or ""):
            raise AnimationFileError(f"{at}: color must be #rrggbb, got {_shown(color)}")
        if style["linecap"] not in LINECAPS or style["linejoin"] not in LINEJOINS:
            raise AnimationFileError(f"{at}: linecap / linejoin must be SVG keywords, got {_shown(style['linecap'])}, {_shown(style['linejoin'])}")
        opacity = _number(style["opacity"], f"{at}: opacity")
        if not 0 <= opacity <= 1:
            raise AnimationFileError(f"{at}: opacity must be in [0, 1], got {opacity}")
        strokes.append(Stroke(
            start, count, item["closed"],
            StrokeStyle(color, _number(style["width"], f"{at}: width", non_negative=True),
                        _number(style["source_width"], f"{at}: source_width", non_negative=True), opacity,
                        style["linecap"], style["linejoin"]),
            _text(item.get("element", "path"), f"{at}: element"),
            _integer(item.get("subpath", 0), f"{at}: subpath", 0, MAX_ANIMATION_POINTS),
            _text(item.get("object_id", ""), f"{at}: object_id"), _text(item.get("group", ""), f"{at}: group"),
        ))
    if next_segment != segments.shape[0]:
        raise AnimationFileError(f"{where}: the strokes cover {next_segment} of the sketch's {segments.shape[0]} segments")
    mapping_data = _record(record["mapping"], f"{where}: mapping", _MAPPING_KEYS, _MAPPING_KEYS[:4])
    view_box = mapping_data["view_box"]
    if not isinstance(view_box, list) or len(view_box) != 4:
        raise AnimationFileError(f"{where}: mapping.view_box must be 4 numbers")
    box = tuple(_number(value, f"{where}: mapping.view_box") for value in view_box)
    if not (box[2] > 0 and box[3] > 0):
        raise AnimationFileError(f"{where}: mapping.view_box must have a width and height > 0, got {box}")
    mapping = CanvasMapping(
        _number(mapping_data["scale"], f"{where}: mapping.scale", positive=True),
        _number(mapping_data["offset_x"], f"{where}: mapping.offset_x"),
        _number(mapping_data["offset_y"], f"{where}: mapping.offset_y"),
        box,  # type: ignore[arg-type]
        _text(mapping_data.get("width"), f"{where}: mapping.width", optional=True),
        _text(mapping_data.get("height"), f"{where}: mapping.height", optional=True),
    )
    warnings = record.get("warnings", [])
    if not isinstance(warnings, list) or not all(isinstance(line, str) for line in warnings):
        raise AnimationFileError(f"{where}: the sketch's warnings must be a list of texts")
    source = record.get("source")
    if source is not None and not isinstance(source, str):
        raise AnimationFileError(f"{where}: the sketch's source must be a text or null")
    try:
        return Sketch(torch.from_numpy(points), torch.from_numpy(segments.astype(np.int64)), strokes, canvas_size,
                      mapping, warnings, source)
    except SketchMotionError as exc:  # the sketch's own checks (finite widths, ...)
        raise AnimationFileError(f"{where}: {exc}") from None
