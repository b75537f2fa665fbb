"""Evaluate one result (run folder, animation file, GIF/MP4) or a manifest of results, as ``sketchmotion eval`` does.

Every result is scored on the same pixels: its frames are rendered by the export renderer
(:func:`~sketchmotion.writers.frames.render_frames`, resvg) over white so that the longer side is
:data:`~.clip_metrics.EVAL_SIZE` (224) px and padded to a 224 × 224 white square; a GIF/MP4 is read
with imageio, composited over white and fitted into the same square with PIL. The reference picture
of sketch-to-video consistency is the input sketch rendered the same way.

Scores (see :mod:`.clip_metrics` for exactly what is computed): ``sketch_to_video_consistency``
(CLIP), ``text_to_video_alignment`` (X-CLIP), both cosine similarities in [−1, 1], and ``motion``
(:func:`~.motion_metrics.motion_metrics`, needs the control points, so sketchmotion animations only;
with ``motion.vocabulary``, the model-free judge's reading of the motion,
:func:`~.motion_judge.judge_motion`: ``{"best": prompt, "scores": {prompt: score}}``).
A metric that cannot be computed is ``None`` and its reason is under ``skipped`` — missing weights
(:class:`~sketchmotion.errors.ModelNotFoundError`), no prompt, or a video without control points.
Never a silent zero.

:func:`score` and :func:`score_manifest` return typed records (:class:`~.records.Evaluation`,
:class:`ManifestEvaluation`); :func:`evaluate` and :func:`evaluate_manifest` return their JSON dicts,
the files ``sketchmotion eval --json`` writes.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..animation import Animation
from ..errors import ConfigError, InputError, MissingDependencyError, ModelNotFoundError
from ..pretrained import DEFAULT_CLIP, DEFAULT_XCLIP, EvalModel, library_versions
from ..runs.folder import RunFolder
from ..video_io import VIDEO_SUFFIXES, is_video, read_video_frames
from .clip_metrics import EVAL_SIZE, XCLIP_FRAMES, eval_frames, sample_frame_indices
from .motion_judge import judge_motion
from .motion_metrics import MOTION_METRIC_KEYS, motion_metrics, object_motion_metrics
from .records import ALIGNMENT, CONSISTENCY, MOTION, Evaluation, FrameSample, ManifestEntry, read_manifest, to_json, table_metrics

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

__all__ = [  # read_manifest, ManifestEntry, to_json and VIDEO_SUFFIXES live in .records and video_io
    "ALIGNMENT", "CONSISTENCY", "METRIC_LABELS", "MOTION", "TABLE_METRICS", "VIDEO_SUFFIXES", "EvalInput", "EvalModels",
    "Evaluation", "ManifestEntry", "ManifestEvaluation", "aggregate", "evaluate", "evaluate_manifest", "evaluation_versions",
    "flat_metrics", "load_result", "read_manifest", "read_video_frames", "render_animation_frames", "render_sketch_image",
    "score", "score_manifest", "skipped_reasons", "summarise", "to_json",
]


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
    from ..writers.frames import raster_size, render_frames

    from ..svg.assemble import MAX_FRAME_ASPECT

    height = raster_size(animation.sketch, size)[1]  # from the document's size: nothing rendered yet
    if height > MAX_FRAME_ASPECT * size:  # a hand-made animation file: its frames would be slivers of 1 px
        raise ConfigError(f"the drawing's frame is {height / size:.3g} times as tall as wide; at most {MAX_FRAME_ASPECT:g} "
                          "(MAX_FRAME_ASPECT) is evaluated")
    width = size if height <= size else max(1, (size * size) // height)  # a tall viewBox: fit its height
    return eval_frames(render_frames(animation, width, background="white"), size)


def render_sketch_image(sketch: Any, size: int = EVAL_SIZE) -> np.ndarray:
    """The rest pose of ``sketch`` rendered exactly like an animation frame: ``(size, size, 3)`` uint8."""
    return render_animation_frames(Animation.static(sketch, 1), size)[0]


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
        folder = RunFolder(path)
        npz = folder.require_animation()
        config = folder.config_data() if folder.has_config() else None
        kind = "run"
        animation = Animation.load(npz)
    elif path.suffix.lower() == ".npz":
        kind = "animation"
        animation = Animation.load(path)
    elif is_video(path):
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
        self._loaded: dict[str, EvalModel] = {}
        self._errors: dict[str, str] = {}

    def get(self, name: str) -> tuple[Any, Any]:
        """``(model, processor)`` for ``"clip"`` or ``"xclip"``; raises the (remembered) loading error."""
        if name not in self._loaded:
            if name in self._errors:
                raise ModelNotFoundError(self._errors[name])
            from ..pretrained import load_eval_model

            model_id, revision = self.requested[name]
            try:
                self._loaded[name] = load_eval_model(name, model_id, self.device, None, revision, local_files_only=self.local_files_only)
            except _SKIPPABLE as exc:
                self._errors[name] = str(exc)
                raise
        loaded = self._loaded[name]
        return loaded.model, loaded.processor

    def describe(self) -> dict[str, Any]:
        """Ids, revisions and folders of both models (loaded or not, with the reason) and library versions."""
        described: dict[str, Any] = {}
        for name, (model_id, revision) in self.requested.items():
            if name in self._loaded:
                entry = dict(self._loaded[name].source.describe())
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


def score(item: EvalInput, models: EvalModels) -> Evaluation:
    """Every metric of a loaded result (without re-reading anything); :func:`evaluate` returns its dict."""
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
        motion["vocabulary"] = judge_motion(item.animation.points, canvas_size=item.animation.sketch.canvas_size)
        per_object = object_motion_metrics(item.animation)
        if per_object:
            motion["objects"] = per_object
    else:
        motion = None
        skipped[MOTION] = "needs the control points: only sketchmotion results (run folder or animation .npz) have them"
    count = int(item.frames.shape[0])
    return Evaluation(
        result=item.result,
        kind=item.kind,
        sketch=item.sketch,
        prompt=item.prompt,
        method=item.method,
        sketch_to_video_consistency=consistency,
        text_to_video_alignment=alignment,
        motion=motion,
        skipped=skipped,
        frames=FrameSample(count, EVAL_SIZE, "white", sample_frame_indices(count, XCLIP_FRAMES)),
        models=models.describe(),
    )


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
    return score(item, models).to_dict()


# ----------------------------------------------------------------------------------------------
# Manifests and the paper-style table


def flat_metrics(row: Mapping[str, Any] | Evaluation) -> dict[str, float | None]:
    """The table's numbers of one evaluation (or its dict): the two model scores and the motion scalars (None when skipped)."""
    if isinstance(row, Evaluation):
        return row.metrics()
    return table_metrics(row.get(CONSISTENCY), row.get(ALIGNMENT), row.get(MOTION))


def summarise(members: Iterable[tuple[str, Mapping[str, float | None] | None]], order: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """Mean, standard deviation and 95 % confidence interval of every table metric per group, from
    ``(group, metrics)`` pairs.

    ``metrics`` is an :meth:`Evaluation.metrics` dict, or None for a failed run (counted, no
    numbers). Returns ``{group: {"count": runs, metric: {"mean", "std", "ci_low", "ci_high", "n"}}}``
    in ``order`` (groups not in it follow in order of first appearance; groups of ``order`` without
    members are left out). ``std`` is the population standard deviation (``ddof = 0``; one run
    gives 0); ``ci_low`` / ``ci_high`` the percentile bootstrap over the runs
    (:func:`~.stats.bootstrap_ci`; one run gives its value twice). A metric that is None (skipped)
    is left out of its mean; a metric no member has gets None everywhere and ``n`` 0.
    """
    from .stats import bootstrap_ci

    groups: dict[str, list[Mapping[str, float | None] | None]] = {name: [] for name in order or ()}
    for name, metrics in members:
        groups.setdefault(name, []).append(metrics)
    table: dict[str, dict[str, Any]] = {}
    for name, group in groups.items():
        if not group:
            continue
        summary: dict[str, Any] = {"count": len(group)}
        for metric in TABLE_METRICS:
            values = [metrics[metric] for metrics in group if metrics is not None]
            values = [float(value) for value in values if value is not None and math.isfinite(value)]
            if values:
                low, high = bootstrap_ci(values)
                summary[metric] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "ci_low": low,
                                   "ci_high": high, "n": len(values)}
            else:
                summary[metric] = {"mean": None, "std": None, "ci_low": None, "ci_high": None, "n": 0}
        table[name] = summary
    return table


def aggregate(rows: Iterable[Mapping[str, Any]], by: str = "method", order: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """Mean, standard deviation and confidence interval of every table metric per ``row[by]`` (see :func:`summarise`).

    Rows are evaluation dicts (``eval --json``, ``results.jsonl`` lines). Rows that carry an
    ``error`` are counted but left out of every metric. Rows without ``by`` are grouped under
    ``"all"``.
    """
    return summarise(((str(row.get(by) or "all"), None if row.get("error") else flat_metrics(row)) for row in rows), order)


@dataclass
class ManifestEvaluation:
    """Every result of a manifest (each with its method, without ``models``), the table per method, the models."""

    manifest: str
    runs: list[Evaluation]
    methods: dict[str, dict[str, Any]]
    models: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"manifest": self.manifest, "runs": [run.to_dict() for run in self.runs], "methods": self.methods, "models": self.models}


def score_manifest(
    manifest: str | os.PathLike,
    models: EvalModels,
    progress: Callable[[int, int, ManifestEntry], None] | None = None,
) -> ManifestEvaluation:
    """Evaluate every line of a manifest (``result`` required) and summarise per method.

    ``progress(index, total, entry)`` is called before each result (index from 0). A line without
    ``method`` takes the preset recorded in its result, else ``"all"``.
    """
    entries = read_manifest(manifest, require=("result",))
    runs = []
    for index, entry in enumerate(entries):
        if progress is not None:
            progress(index, len(entries), entry)
        evaluation = score(load_result(entry.result, entry.sketch, entry.prompt), models)  # type: ignore[arg-type]
        runs.append(dataclasses.replace(evaluation, method=entry.method or evaluation.method or "all", models=None))
    order = list(dict.fromkeys(run.method or "all" for run in runs))
    table = summarise(((run.method or "all", run.metrics()) for run in runs), order)
    return ManifestEvaluation(str(manifest), runs, table, models.describe())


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

    Returns the dict of :func:`score_manifest`: ``{"manifest", "runs": [evaluate() dicts, each
    with its "method"], "methods": aggregate(runs), "models"}``.
    """
    models = models or EvalModels(clip_model, xclip_model, device, local_files_only)
    return score_manifest(manifest, models, progress).to_dict()


def skipped_reasons(rows: Iterable[Mapping[str, Any] | Evaluation]) -> dict[str, str]:
    """One reason per skipped metric over many evaluations (the first seen), for a table's footnotes."""
    reasons: dict[str, str] = {}
    for row in rows:
        skipped = row.skipped if isinstance(row, Evaluation) else (row.get("skipped") or {})
        for metric, reason in skipped.items():
            reasons.setdefault(metric, reason)
    return reasons
