"""The ablation runner behind ``sketchmotion ablate``: every sketch of a manifest × every preset, animated, evaluated, tabled.

Layout of the output folder ``DIR``::

    DIR/<preset>/<name>/      a run folder of sketchmotion.pipeline.animate (config.json,
                              animation.npz, history.json, checkpoint.pt, animation.svg) + eval.json
    DIR/results.jsonl         one line per run: method (= preset), name, sketch, prompt, result
                              (the run folder, relative to DIR), status and every evaluate() number

``results.jsonl`` is itself an eval manifest: ``sketchmotion eval --manifest DIR/results.jsonl``
re-scores it (e.g. once the CLIP weights are available).

The manifest is the eval manifest's format read by
:func:`~sketchmotion.evaluation.evaluate.read_manifest`: JSON Lines with ``sketch`` and ``prompt``
(``name`` optional, default the sketch's file stem; ``result`` / ``method`` are ignored), or a
``.json`` object ``{sketch path: prompt}`` such as ``examples/prompts.json``. Relative paths are
relative to the manifest's folder.

Resumable: a run whose ``animation.npz`` was made with the same configuration (every setting but
the device) for all its steps is skipped; a run folder with the same ``config.json`` and a
``checkpoint.pt`` but no finished animation is resumed; a folder made with another configuration is
started over. Its evaluation is reused from ``eval.json`` when the animation and the evaluation
models are unchanged and no metric was skipped.

This module sits above the pipeline (it drives :func:`sketchmotion.pipeline.animate`), which it
imports when a run starts. Progress leaves through callbacks; nothing is printed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from .errors import ConfigError, InputError, NonFiniteLossError
from .guidance.loader import DEFAULT_CLIP, DEFAULT_TEXT_TO_VIDEO, DEFAULT_XCLIP
from .io import atomic_write_text
from .evaluation.evaluate import EvalModels, ManifestEntry, aggregate, load_result, read_manifest, score, to_json

DEFAULT_PRESETS = ("livesketch", "no-la", "no-arap", "paper")
"""The paper's ablation (Table 2) and baseline (Table 1, LiveSketch row), in table order."""

RESULTS_NAME = "results.jsonl"
EVAL_NAME = "eval.json"
PREVIEW_NAME = "animation.svg"

_STALE = ("animation.npz", "checkpoint.pt", "history.json", EVAL_NAME, PREVIEW_NAME)


@dataclass
class AblationSettings:
    """Settings shared by every run of an ablation (the presets set the loss weights).

    ``steps`` None keeps each preset's default (1000). ``dtype``/``canvas_size``/``seed`` are as in
    ``sketchmotion animate``.
    """

    presets: Sequence[str] = DEFAULT_PRESETS
    steps: int | None = None
    num_frames: int = 24
    render_size: int = 256
    model: str = DEFAULT_TEXT_TO_VIDEO
    device: str = "auto"
    dtype: str = "auto"
    motion_kind: str = "livesketch"
    regularizer_schedule: str = "joint"
    optimizer: str = "adam"
    """``adam`` (LiveSketch's) or ``tensorwise-adam``, see :class:`~sketchmotion.optim.OptimConfig`."""
    fit: str = "content"
    """How each sketch is placed in the canvas (``content`` or ``viewbox``)."""
    seed: int = 0
    canvas_size: int = 256
    fps: float = 8.0
    clip_model: str = DEFAULT_CLIP
    xclip_model: str = DEFAULT_XCLIP
    local_files_only: bool | None = None
    preview: bool = True
    """Write ``animation.svg`` (animated SVG) into each run folder to look at the result."""


@dataclass
class AblationRun:
    """One (preset, sketch) run, as given to the callbacks and returned.

    ``status``: ``"animate"`` (from scratch), ``"resume"`` (from its checkpoint), ``"skip"``
    (finished earlier); after the run ``"done"`` or ``"failed"`` (``error`` says why).
    """

    index: int
    total: int
    preset: str
    name: str
    sketch: Path
    prompt: str
    run_dir: Path
    steps: int
    status: str = "animate"
    error: str | None = None
    row: dict[str, Any] = field(default_factory=dict)
    config: Any = field(default=None, repr=False)
    """The run's :class:`~sketchmotion.optim.RunConfig`."""


@dataclass
class AblationResult:
    """``rows``: one results.jsonl dict per run; ``methods``: :func:`~.evaluate.aggregate` by preset."""

    rows: list[dict[str, Any]]
    methods: dict[str, dict[str, Any]]
    results_path: Path
    runs: list[AblationRun]
    models: dict[str, Any]


def run_config(entry: ManifestEntry, preset: str, settings: AblationSettings):
    """The :class:`~sketchmotion.optim.RunConfig` of one run (absolute sketch path; ``motion.seed`` = run seed)."""
    from .optim import RunConfig, apply_preset

    config = RunConfig(
        sketch=str(Path(entry.sketch).resolve()),  # type: ignore[arg-type]
        prompt=entry.prompt or "",
        model=settings.model,
        device=settings.device,
        dtype=settings.dtype,
        canvas_size=settings.canvas_size,
        fps=settings.fps,
        motion_kind=settings.motion_kind,  # type: ignore[arg-type]
        fit=settings.fit,
    )
    apply_preset(config, preset)
    optim = config.optim
    optim.num_frames, optim.render_size, optim.seed = settings.num_frames, settings.render_size, settings.seed
    optim.regularizer_schedule = settings.regularizer_schedule  # type: ignore[assignment]
    optim.optimizer = settings.optimizer  # type: ignore[assignment]
    if settings.steps is not None:
        optim.steps = settings.steps
    config.motion.seed = optim.seed  # what the pipeline sets, so saved and expected configs compare equal
    return config


def _comparable(config: dict[str, Any] | None) -> Any:
    """A config dict as JSON would hold it, without the fields that do not change the result (device)."""
    if not isinstance(config, dict):
        return None
    data = json.loads(json.dumps(config))
    data.pop("device", None)
    return data


def run_state(run_dir: Path, config) -> str:
    """``"skip"`` (finished with this config), ``"resume"`` (same config, checkpoint, unfinished) or ``"animate"``."""
    from .animation import Animation
    from .errors import AnimationFileError

    expected = _comparable(config.to_dict())
    npz = run_dir / "animation.npz"
    if npz.is_file():
        try:
            metadata = Animation.load(npz).metadata
        except AnimationFileError:
            metadata = {}
        if _comparable(metadata.get("config")) == expected and int(metadata.get("steps", -1)) >= config.optim.steps:
            return "skip"
    saved = None
    if (run_dir / "config.json").is_file():
        try:
            saved = json.loads((run_dir / "config.json").read_text())
        except (OSError, json.JSONDecodeError):
            saved = None
    if saved is not None and _comparable(saved) == expected and (run_dir / "checkpoint.pt").is_file():
        return "resume"
    return "animate"


def _animation_stamp(run_dir: Path) -> dict[str, int]:
    stat = (run_dir / "animation.npz").stat()
    return {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def _cached_evaluation(run_dir: Path, models: EvalModels) -> dict[str, Any] | None:
    path = run_dir / EVAL_NAME
    if not path.is_file():
        return None
    try:
        cached = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if cached.get("request") != _eval_request(run_dir, models):
        return None
    evaluation = cached.get("evaluation")
    if not isinstance(evaluation, dict) or evaluation.get("skipped"):
        return None  # skipped metrics may be computable now (weights downloaded since)
    return evaluation


def _eval_request(run_dir: Path, models: EvalModels) -> dict[str, Any]:
    return {"models": {name: list(value) for name, value in models.requested.items()}, "animation": _animation_stamp(run_dir)}


def _evaluate_run(run: AblationRun, models: EvalModels) -> dict[str, Any]:
    cached = _cached_evaluation(run.run_dir, models)
    if cached is not None:
        return cached
    evaluation = score(load_result(run.run_dir), models)
    evaluation.pop("models", None)
    atomic_write_text(run.run_dir / EVAL_NAME, to_json({"request": _eval_request(run.run_dir, models), "evaluation": evaluation}))
    return evaluation


def plan_runs(entries: Sequence[ManifestEntry], out_dir: Path, settings: AblationSettings) -> list[AblationRun]:
    """Every (preset, sketch) run in table order, with its folder; checks names and presets first."""
    from .optim import PRESETS

    presets = list(dict.fromkeys(settings.presets))
    if not presets:
        raise ConfigError("no presets given")
    unknown = [preset for preset in presets if preset not in PRESETS]
    if unknown:
        raise ConfigError(f"unknown preset(s) {', '.join(unknown)}; choose from: {', '.join(PRESETS)}")
    names: dict[str, int] = {}
    for entry in entries:
        if entry.sketch is None:
            raise InputError(f"manifest line {entry.line}: missing sketch")
        if not entry.prompt:
            raise InputError(f"manifest line {entry.line}: missing prompt")
        name = entry.name or entry.sketch.stem
        if name in names:
            raise InputError(
                f"manifest lines {names[name]} and {entry.line} both make runs named {name!r}; give one a \"name\""
            )
        names[name] = entry.line
    total = len(presets) * len(entries)
    runs = []
    for preset in presets:
        for entry in entries:
            name = entry.name or entry.sketch.stem  # type: ignore[union-attr]
            config = run_config(entry, preset, settings)
            runs.append(AblationRun(len(runs), total, preset, name, entry.sketch, entry.prompt or "",  # type: ignore[arg-type]
                                    out_dir / preset / name, config.optim.steps, config=config))
    return runs


def _load_prior(config, settings: AblationSettings):
    """The text-to-video components every run of the ablation shares (same model, device, dtype)."""
    from .guidance.loader import load_text_to_video, parse_dtype
    from .pipeline import resolve_device

    device = resolve_device(config.device)
    return load_text_to_video(
        config.model, device, parse_dtype(config.dtype, device), config.revision,
        local_files_only=settings.local_files_only,
    )


def run_ablation(
    manifest: str | os.PathLike,
    out_dir: str | os.PathLike,
    settings: AblationSettings | None = None,
    *,
    models: EvalModels | None = None,
    on_run: Callable[[AblationRun], None] | None = None,
    on_step: Callable[[Any], None] | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> AblationResult:
    """Animate every sketch of ``manifest`` with every preset into ``out_dir``, evaluate all, write ``results.jsonl``.

    Args:
        manifest: sketches and prompts (see the module docstring).
        out_dir: the output folder (created).
        settings: shared settings (default :class:`AblationSettings`).
        models: evaluation models to share (default: built from ``settings``).
        on_run: called when a run starts (``status`` animate / resume / skip) and when it ends
            (``done`` / ``failed``).
        on_step: the pipeline's per-step callback (:class:`~sketchmotion.optim.StepInfo`).
        log: warnings of the pipeline and of the runner.

    Returns:
        The rows, the per-preset table and the results path. A run whose loss became NaN is
        recorded with its ``error`` and left out of the table; other errors stop the ablation
        (finished runs are kept and skipped next time).
    """
    from .pipeline import Interrupted, animate

    settings = settings or AblationSettings()
    out_dir = Path(out_dir)
    entries = read_manifest(manifest, require=("sketch", "prompt"))
    runs = plan_runs(entries, out_dir, settings)
    models = models or EvalModels(settings.clip_model, settings.xclip_model, settings.device, settings.local_files_only)
    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / RESULTS_NAME
    rows: list[dict[str, Any]] = []
    components = None  # the text-to-video model, loaded once at the first run that needs it

    for run in runs:
        config = run.config
        run.status = run_state(run.run_dir, config)
        if run.status == "animate":
            for stale in _STALE:  # another configuration's files must not be resumed or reused
                (run.run_dir / stale).unlink(missing_ok=True)
        if on_run is not None:
            on_run(run)
        started_as = run.status
        if run.status != "skip":
            outputs = [run.run_dir / PREVIEW_NAME] if settings.preview else []
            try:
                if components is None:
                    components = _load_prior(config, settings)
                animate(config, outputs=outputs, run_dir=run.run_dir, resume=run.status == "resume", progress=on_step, log=log,
                        components=components)
            except Interrupted as exc:
                raise Interrupted(
                    f"interrupted in {run.preset}/{run.name}; finished runs are kept: run the same ablate command "
                    f"again to continue ({exc})"
                ) from None
            except NonFiniteLossError as exc:
                run.error = str(exc)
        row: dict[str, Any] = {
            "method": run.preset,
            "preset": run.preset,
            "name": run.name,
            "sketch": str(run.sketch.resolve()),
            "prompt": run.prompt,
            "result": os.path.relpath(run.run_dir, out_dir),
            "status": {"skip": "skipped", "resume": "resumed", "animate": "animated"}[started_as],
        }
        if run.error is None:
            row.update({key: value for key, value in _evaluate_run(run, models).items()
                        if key not in ("result", "sketch", "prompt", "method")})
            run.status = "done"
        else:
            row["error"] = run.error
            run.status = "failed"
            log(f"warning: {run.preset}/{run.name} failed: {run.error}")
        run.row = row
        rows.append(row)
        atomic_write_text(results_path, "".join(to_json(r, indent=None) for r in rows))
        if on_run is not None:
            on_run(run)

    methods = aggregate(rows, "method", list(dict.fromkeys(settings.presets)))
    return AblationResult(rows, methods, results_path, runs, models.describe())
