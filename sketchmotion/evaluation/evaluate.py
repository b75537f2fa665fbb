"""Evaluate one result (run folder, animation file, GIF/MP4) or a manifest of results, as ``sketchmotion eval`` does.

Every result is scored on the same pixels: its frames are rendered by the export renderer
(:func:`~sketchmotion.writers.frames.render_frames`, resvg) over white so that the longer side is
:data:`~.clip_metrics.EVAL_SIZE` (224) px and padded to a 224 × 224 white square; a GIF/MP4 is read
with imageio, composited over white and fitted into the same square with PIL. The reference picture
of sketch-to-video consistency is the input sketch rendered the same way.

Scores (see :mod:`.clip_metrics` for exactly what is computed): ``sketch_to_video_consistency``
(CLIP), ``text_to_video_alignment`` (X-CLIP), both cosine similarities in [−1, 1], and ``motion``
(:func:`~.motion_metrics.motion_metrics`, needs the control points, so sketchmotion animations only).
A metric that cannot be computed is ``None`` and its reason is under ``skipped`` — missing weights
(:class:`~sketchmotion.errors.ModelNotFoundError`), no prompt, or a video without control points.
Never a silent zero.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..animation import Animation
from ..errors import InputError, MissingDependencyError, ModelNotFoundError
from ..guidance.loader import DEFAULT_CLIP, DEFAULT_XCLIP, library_versions
from .clip_metrics import EVAL_SIZE, XCLIP_FRAMES, eval_frames, sample_frame_indices
from .motion_metrics import MOTION_METRIC_KEYS, motion_metrics

CONSISTENCY = "sketch_to_video_consistency"
ALIGNMENT = "text_to_video_alignment"
MOTION = "motion"

TABLE_METRICS: tuple[str, ...] = (CONSISTENCY, ALIGNMENT, *MOTION_METRIC_KEYS)
"""Columns of the paper-style table, in order: the two model scores, then the motion metrics."""

METRIC_LABELS: Mapping[str, str] = {
    CONSISTENCY: "Sketch-to-video consistency ↑",
    ALIGNMENT: "Text-to-video alignment ↑",
    "length_change": "Length change ↓",
    "swept_area": "Swept area (px²) ↓",
    "arap_energy": "ARAP energy (px²) ↓",
    "jitter": "Jitter (px) ↓",
    "motion_magnitude": "Motion (px)",
}
"""Human-readable column names (arrows: which way is better; motion magnitude says how much moves)."""

VIDEO_SUFFIXES = (".gif", ".mp4", ".webm", ".mov", ".mkv", ".avi")
"""Result files read as plain videos (no control points: no motion metrics)."""

RUN_ANIMATION = "animation.npz"
RUN_CONFIG = "config.json"


# ----------------------------------------------------------------------------------------------
# Loading a result


@dataclass
class EvalInput:
    """One result ready to score.

    ``frames``: ``(N, 224, 224, 3)`` uint8 RGB over white; ``sketch_image``: ``(224, 224, 3)``
    uint8 render of the input sketch (None when unknown); ``animation``: the control points when
    the result is a sketchmotion animation (None for a video); ``method``: the preset recorded in
    the animation, if any.
    """

    result: str
    kind: str  # "run" | "animation" | "video"
    frames: np.ndarray
    sketch_image: np.ndarray | None
    prompt: str | None
    animation: Animation | None = None
    sketch: str | None = None
    method: str | None = None


def render_animation_frames(animation: Animation, size: int = EVAL_SIZE) -> np.ndarray:
    """All frames of ``animation`` as ``(F, size, size, 3)`` uint8: resvg over white, longer side ``size``, padded white."""
    from ..writers.frames import render_frames

    probe = render_frames(animation, size, background="white", frame_indices=[0])
    height = probe.shape[1]
    width = size if height <= size else max(1, (size * size) // height)  # a tall viewBox: fit its height
    frames = probe if animation.num_frames == 1 and width == size else render_frames(animation, width, background="white")
    return eval_frames(frames, size)


def render_sketch_image(sketch: Any, size: int = EVAL_SIZE) -> np.ndarray:
    """The rest pose of ``sketch`` rendered exactly like an animation frame: ``(size, size, 3)`` uint8."""
    return render_animation_frames(Animation.static(sketch, 1), size)[0]


def read_video_frames(path: str | os.PathLike) -> np.ndarray:
    """Frames of a GIF or video file as ``(N, H, W, 3)`` uint8 RGB, transparency composited over white."""
    import imageio.v3 as iio

    path = Path(path)
    try:
        if path.suffix.lower() == ".gif":
            frames = np.asarray(iio.imread(path, index=None, mode="RGBA"))
        else:
            frames = np.asarray(iio.imread(path, index=None, plugin="FFMPEG"))
    except Exception as exc:  # imageio raises plugin-specific errors for unreadable files
        raise InputError(f"cannot read video {path}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
    if frames.ndim == 3:  # one frame
        frames = frames[None]
    if frames.ndim != 4 or frames.shape[0] == 0:
        raise InputError(f"{path} has no frames")
    if frames.shape[-1] == 4:
        rgb, alpha = frames[..., :3].astype(np.float32), frames[..., 3:].astype(np.float32) / 255.0
        frames = (rgb * alpha + 255.0 * (1.0 - alpha) + 0.5).astype(np.uint8)
    elif frames.shape[-1] == 1:
        frames = np.repeat(frames, 3, axis=-1)
    return np.ascontiguousarray(frames[..., :3].astype(np.uint8))


def _prompt_of(animation: Animation, config: Mapping[str, Any] | None) -> str | None:
    for source in (config or {}, animation.metadata, animation.metadata.get("config") or {}):
        prompt = source.get("prompt") if isinstance(source, Mapping) else None
        if isinstance(prompt, str) and prompt.strip():
            return prompt
    return None


def load_result(result: str | os.PathLike, sketch: str | os.PathLike | None = None, prompt: str | None = None) -> EvalInput:
    """Read ``result`` (a run folder, an animation ``.npz`` or a GIF/MP4) and render what the metrics see.

    For a run folder or an animation the sketch and prompt come from the result itself (the
    folder's ``config.json``, else the animation's metadata); ``sketch`` / ``prompt`` given here
    take precedence. A video needs both. Raises :class:`InputError` (exit code 2 in the CLI).
    """
    from ..svg.reader import load_sketch

    path = Path(result)
    if not path.exists():
        raise InputError(f"result not found: {path}")
    config: dict[str, Any] | None = None
    if path.is_dir():
        npz = path / RUN_ANIMATION
        if not npz.is_file():
            unfinished = " (it has a checkpoint: finish it with `sketchmotion animate --resume`)" if (path / "checkpoint.pt").is_file() else ""
            raise InputError(f"{path} is not a run folder: no {RUN_ANIMATION}{unfinished}")
        if (path / RUN_CONFIG).is_file():
            try:
                config = json.loads((path / RUN_CONFIG).read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError(f"cannot read {path / RUN_CONFIG}: {exc}") from None
        kind = "run"
        animation = Animation.load(npz)
    elif path.suffix.lower() == ".npz":
        kind = "animation"
        animation = Animation.load(path)
    elif path.suffix.lower() in VIDEO_SUFFIXES:
        missing = [name for name, value in (("--sketch", sketch), ("--prompt", prompt)) if not value]
        if missing:
            raise InputError(f"a {path.suffix.lower()} result needs {' and '.join(missing)} (the input sketch and the prompt it was made from)")
        sketch_path = Path(sketch)  # type: ignore[arg-type]
        reference = render_sketch_image(load_sketch(sketch_path))
        frames = eval_frames(read_video_frames(path))
        return EvalInput(str(result), "video", frames, reference, prompt, None, str(sketch_path), None)
    else:
        raise InputError(
            f"cannot evaluate {path}: expected a run folder, an animation .npz or a video ({', '.join(VIDEO_SUFFIXES)})"
        )

    if sketch is not None:
        sketch_path = str(sketch)
        reference = render_sketch_image(load_sketch(sketch))
    else:
        sketch_path = (config or {}).get("sketch") or (animation.metadata.get("config") or {}).get("sketch") or None
        reference = render_sketch_image(animation.sketch)
    method = animation.metadata.get("preset") or (config or {}).get("preset")
    frames = render_animation_frames(animation)
    return EvalInput(str(result), kind, frames, reference, prompt or _prompt_of(animation, config), animation, sketch_path, method)


# ----------------------------------------------------------------------------------------------
# Models, loaded once


_SKIPPABLE = (ModelNotFoundError, MissingDependencyError)


class EvalModels:
    """CLIP and X-CLIP, each loaded on first use and shared by every evaluation that gets this object.

    A model that cannot be loaded (:class:`ModelNotFoundError`: weights missing or offline;
    :class:`MissingDependencyError`) is remembered with its reason, so a batch asks once. Other
    errors (a bad ``device``, a folder of another kind of model) propagate.
    """

    def __init__(
        self,
        clip_model: str | os.PathLike = DEFAULT_CLIP,
        xclip_model: str | os.PathLike = DEFAULT_XCLIP,
        device: str = "auto",
        local_files_only: bool | None = None,
        *,
        clip_revision: str | None = None,
        xclip_revision: str | None = None,
    ) -> None:
        self.requested = {
            "clip": (os.fspath(clip_model), clip_revision),
            "xclip": (os.fspath(xclip_model), xclip_revision),
        }
        self.device = device
        self.local_files_only = local_files_only
        self._loaded: dict[str, tuple[Any, Any]] = {}
        self._errors: dict[str, str] = {}

    def get(self, name: str) -> tuple[Any, Any]:
        """``(model, processor)`` for ``"clip"`` or ``"xclip"``; raises the (remembered) loading error."""
        if name in self._loaded:
            return self._loaded[name]
        if name in self._errors:
            raise ModelNotFoundError(self._errors[name])
        from ..guidance import loader

        load = loader.load_clip if name == "clip" else loader.load_xclip
        model_id, revision = self.requested[name]
        try:
            self._loaded[name] = load(model_id, self.device, None, revision, local_files_only=self.local_files_only)
        except _SKIPPABLE as exc:
            self._errors[name] = str(exc)
            raise
        return self._loaded[name]

    def describe(self) -> dict[str, Any]:
        """Ids, revisions and folders of both models (loaded or not, with the reason) and library versions."""
        from ..guidance.loader import model_description

        described: dict[str, Any] = {}
        for name, (model_id, revision) in self.requested.items():
            if name in self._loaded:
                entry = dict(model_description(self._loaded[name][0]))
                entry.pop("versions", None)
                entry["loaded"] = True
            else:
                entry = {"model": model_id, "revision": revision, "loaded": False}
                if name in self._errors:
                    entry["error"] = self._errors[name]
            described[name] = entry
        described["versions"] = evaluation_versions()
        return described


def evaluation_versions() -> dict[str, str | None]:
    """Versions of everything a score depends on: the model libraries, the renderer, PIL and sketchmotion."""
    return {**library_versions(), **library_versions(("sketchmotion", "resvg-py", "pillow", "imageio", "numpy"))}


# ----------------------------------------------------------------------------------------------
# One result


def score(item: EvalInput, models: EvalModels) -> dict[str, Any]:
    """Every metric of a loaded result: the dict :func:`evaluate` returns (without re-reading anything)."""
    from .clip_metrics import sketch_to_video_consistency, text_to_video_alignment

    skipped: dict[str, str] = {}
    consistency = alignment = None
    if item.sketch_image is None:
        skipped[CONSISTENCY] = "no input sketch to compare with (pass --sketch)"
    else:
        try:
            model, processor = models.get("clip")
            consistency = sketch_to_video_consistency(model, processor, item.sketch_image, item.frames)
        except _SKIPPABLE as exc:
            skipped[CONSISTENCY] = f"CLIP model not available: {exc}"
    if not item.prompt:
        skipped[ALIGNMENT] = "no prompt (the result has none; pass --prompt)"
    else:
        try:
            model, processor = models.get("xclip")
            alignment = text_to_video_alignment(model, processor, item.prompt, item.frames, XCLIP_FRAMES)
        except _SKIPPABLE as exc:
            skipped[ALIGNMENT] = f"X-CLIP model not available: {exc}"
    if item.animation is not None:
        motion: dict[str, Any] | None = motion_metrics(item.animation)
    else:
        motion = None
        skipped[MOTION] = "needs the control points: only sketchmotion results (run folder or animation .npz) have them"
    return {
        "result": item.result,
        "kind": item.kind,
        "sketch": item.sketch,
        "prompt": item.prompt,
        "method": item.method,
        CONSISTENCY: consistency,
        ALIGNMENT: alignment,
        MOTION: motion,
        "skipped": skipped,
        "frames": {
            "count": int(item.frames.shape[0]),
            "size": EVAL_SIZE,
            "background": "white",
            "xclip_indices": sample_frame_indices(int(item.frames.shape[0]), XCLIP_FRAMES),
        },
        "models": models.describe(),
    }


def evaluate(
    result: str | os.PathLike,
    sketch: str | os.PathLike | None = None,
    prompt: str | None = None,
    clip_model: str | os.PathLike = DEFAULT_CLIP,
    xclip_model: str | os.PathLike = DEFAULT_XCLIP,
    device: str = "auto",
    local_files_only: bool | None = None,
    *,
    models: EvalModels | None = None,
) -> dict[str, Any]:
    """Score one result: a run folder, an animation ``.npz`` or a GIF/MP4 (then ``sketch`` and ``prompt`` are required).

    Args:
        result: what to evaluate.
        sketch: the input SVG (default: the result's own sketch).
        prompt: the text prompt (default: the result's own prompt).
        clip_model / xclip_model: hub ids or local folders (ignored when ``models`` is given).
        device: where the models run (``auto``: cuda, then mps, then cpu).
        local_files_only: never download weights (default: ``HF_HUB_OFFLINE``).
        models: already loaded models to share across calls (:class:`EvalModels`).

    Returns:
        A JSON-ready dict: ``sketch_to_video_consistency`` and ``text_to_video_alignment`` (float in
        [−1, 1] or None), ``motion`` (the :func:`~.motion_metrics.motion_metrics` dict or None),
        ``skipped`` ({metric: reason} for every None), ``models`` (ids, revisions, folders,
        library versions), ``frames`` (count, size, X-CLIP's frame indices), ``result``, ``kind``,
        ``sketch``, ``prompt``, ``method``.

    Raises:
        InputError: an unreadable or unsupported result, a missing sketch/prompt for a video.
    """
    item = load_result(result, sketch, prompt)
    models = models or EvalModels(clip_model, xclip_model, device, local_files_only)
    return score(item, models)


# ----------------------------------------------------------------------------------------------
# Manifests and the paper-style table


@dataclass
class ManifestEntry:
    """One line of a manifest; paths are resolved against the manifest's folder."""

    result: Path | None
    sketch: Path | None
    prompt: str | None
    method: str | None
    line: int
    name: str | None = None


def read_manifest(path: str | os.PathLike, *, require: Sequence[str] = ("result",)) -> list[ManifestEntry]:
    """Read a manifest: JSON Lines (any suffix but ``.json``) of ``{"result", "sketch", "prompt",
    "method", "name"}`` (every key optional unless in ``require``), or a ``.json`` file holding one
    object ``{sketch path: prompt}`` like ``examples/prompts.json``.

    Blank lines and lines starting with ``#`` are ignored. Relative paths are relative to the
    manifest's folder. ``name`` (optional) names the run folder ``ablate`` writes (default: the
    sketch's file stem). Files named by ``result`` and ``sketch`` must exist. Raises
    :class:`InputError` naming the line.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"manifest not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read manifest {path}: {exc}") from None
    base = path.parent
    records: list[tuple[int, Any]] = []
    if path.suffix.lower() == ".json":  # {sketch path: prompt}, like examples/prompts.json
        try:
            mapping = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(mapping, dict) or not all(isinstance(value, str) for value in mapping.values()):
            raise InputError(f"{path}: a .json manifest must be an object {{sketch path: prompt}}; use .jsonl for lines")
        records = [(index + 1, {"sketch": key, "prompt": value}) for index, (key, value) in enumerate(mapping.items())]
    else:
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                records.append((number, json.loads(line)))
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}:{number}: not a JSON line ({exc.msg})") from None
    entries = []
    for number, record in records:
        if not isinstance(record, dict):
            raise InputError(f"{path}:{number}: expected a JSON object with result, sketch, prompt, method")
        missing = [key for key in require if not record.get(key)]
        if missing:
            raise InputError(f"{path}:{number}: missing {', '.join(missing)}")
        for key in ("result", "sketch", "prompt", "method", "name"):
            if record.get(key) is not None and not isinstance(record[key], str):
                raise InputError(f"{path}:{number}: {key} must be a string")
        resolved: dict[str, Path | None] = {}
        for key in ("result", "sketch"):
            value = record.get(key)
            if value:
                target = Path(value).expanduser()
                target = target if target.is_absolute() else base / target
                if not target.exists():
                    raise InputError(f"{path}:{number}: {key} not found: {target}")
                resolved[key] = target
            else:
                resolved[key] = None
        entries.append(ManifestEntry(resolved["result"], resolved["sketch"], record.get("prompt") or None,
                                     record.get("method") or None, number, record.get("name") or None))
    if not entries:
        raise InputError(f"manifest {path} lists nothing")
    return entries


def flat_metrics(row: Mapping[str, Any]) -> dict[str, float | None]:
    """The table's numbers of one evaluation: the two model scores and the motion scalars (None when skipped)."""
    motion = row.get(MOTION) or {}
    values: dict[str, float | None] = {CONSISTENCY: row.get(CONSISTENCY), ALIGNMENT: row.get(ALIGNMENT)}
    for key in MOTION_METRIC_KEYS:
        values[key] = motion.get(key)
    return values


def aggregate(rows: Iterable[Mapping[str, Any]], by: str = "method", order: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """Mean ± standard deviation of every table metric per ``row[by]``.

    Returns ``{method: {"count": runs, metric: {"mean", "std", "n"}}}`` in ``order`` (methods not
    in it follow in order of first appearance). ``std`` is the population standard deviation
    (``ddof = 0``; one run gives 0). Rows where a metric is None (skipped) or that carry an
    ``error`` are left out of that metric; a metric no row has gets ``mean`` and ``std`` None,
    ``n`` 0. Rows without ``by`` are grouped under ``"all"``.
    """
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for name in order or ():
        groups[name] = []
    for row in rows:
        groups.setdefault(str(row.get(by) or "all"), []).append(row)
    table: dict[str, dict[str, Any]] = {}
    for name, members in groups.items():
        if not members and order and name in order:
            continue
        summary: dict[str, Any] = {"count": len(members)}
        for metric in TABLE_METRICS:
            values = [flat_metrics(row)[metric] for row in members if not row.get("error")]
            values = [float(value) for value in values if value is not None and math.isfinite(value)]
            if values:
                summary[metric] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "n": len(values)}
            else:
                summary[metric] = {"mean": None, "std": None, "n": 0}
        table[name] = summary
    return table


def evaluate_manifest(
    manifest: str | os.PathLike,
    *,
    models: EvalModels | None = None,
    clip_model: str | os.PathLike = DEFAULT_CLIP,
    xclip_model: str | os.PathLike = DEFAULT_XCLIP,
    device: str = "auto",
    local_files_only: bool | None = None,
    progress: Callable[[int, int, ManifestEntry], None] | None = None,
) -> dict[str, Any]:
    """Evaluate every line of a manifest (``result`` required) and aggregate per ``method``.

    ``progress(index, total, entry)`` is called before each result (index from 0). A line without
    ``method`` takes the preset recorded in its result, else ``"all"``.

    Returns ``{"manifest", "runs": [evaluate() dicts, each with its "method"], "methods":
    aggregate(runs), "models"}``.
    """
    entries = read_manifest(manifest, require=("result",))
    models = models or EvalModels(clip_model, xclip_model, device, local_files_only)
    runs = []
    for index, entry in enumerate(entries):
        if progress is not None:
            progress(index, len(entries), entry)
        row = score(load_result(entry.result, entry.sketch, entry.prompt), models)  # type: ignore[arg-type]
        row["method"] = entry.method or row.get("method") or "all"
        row.pop("models", None)
        runs.append(row)
    order = list(dict.fromkeys(row["method"] for row in runs))
    return {"manifest": str(manifest), "runs": runs, "methods": aggregate(runs, "method", order), "models": models.describe()}


def skipped_reasons(rows: Iterable[Mapping[str, Any]]) -> dict[str, str]:
    """One reason per skipped metric over many evaluations (the first seen), for a table's footnotes."""
    reasons: dict[str, str] = {}
    for row in rows:
        for metric, reason in (row.get("skipped") or {}).items():
            reasons.setdefault(metric, reason)
    return reasons


def to_json(data: Any, indent: int | None = 2) -> str:
    """Strict JSON (no NaN) of an evaluation or a table and a final newline; ``indent`` None gives one
    line (a JSON Lines record). Dataclasses, paths and numpy scalars are converted."""

    def default(value: Any) -> Any:
        if isinstance(value, Path):
            return str(value)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return dataclasses.asdict(value)
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(f"cannot write {type(value).__name__} as JSON")

    return json.dumps(data, indent=indent, ensure_ascii=False, allow_nan=False, default=default) + "\n"
