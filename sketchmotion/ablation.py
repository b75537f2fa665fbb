"""The ablation runner behind ``sketchmotion ablate``: every sketch of a manifest × every preset, animated, evaluated, tabled.

Layout of the output folder ``DIR``::

    DIR/<preset>/<name>/      a run folder of sketchmotion.pipeline.animate (config.json,
                              animation.npz, history.json, checkpoint.pt, animation.svg) + eval.json
    DIR/results.jsonl         one line per run (an :class:`AblationRow`): method (= preset), name,
                              sketch, prompt, result (the run folder, relative to DIR), status
                              (:class:`~sketchmotion.runs.RunStatus`) and every evaluate() number

``results.jsonl`` is itself an eval manifest: ``sketchmotion eval --manifest DIR/results.jsonl``
re-scores it (e.g. once the CLIP weights are available).

The manifest is the eval manifest's format read by
:func:`~sketchmotion.evaluation.records.read_manifest`: JSON Lines with ``sketch`` and ``prompt``
(``name`` optional, default the sketch's file stem; ``result`` / ``method`` are ignored), or a
``.json`` object ``{sketch path: prompt}`` such as ``examples/prompts.json``. Relative paths are
relative to the manifest's folder.

Resumable: a run whose ``animation.npz`` was made with the same configuration (every setting but
the device and the unused ``motion.seed``) for all its steps is skipped; a run folder with the same ``config.json`` and a
``checkpoint.pt`` but no finished animation is resumed; a folder made with another configuration is
started over. Its evaluation is reused from ``eval.json`` when the animation and the evaluation
models are unchanged and no metric was skipped.

This module sits above the pipeline (it drives :func:`sketchmotion.pipeline.animate`), which it
imports when a run starts. Progress leaves through callbacks; nothing is printed.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from .errors import ConfigError, InputError, NonFiniteLossError
from .pretrained import DEFAULT_CLIP, DEFAULT_TEXT_TO_VIDEO, DEFAULT_XCLIP
from .io import atomic_write_text
from .evaluation.evaluate import EvalModels, load_result, score, summarise
from .evaluation.records import Evaluation, ManifestEntry, read_manifest, to_json
from .runs.folder import EVAL_NAME, PREVIEW_NAME, RunFolder, RunStatus

DEFAULT_PRESETS = ("livesketch", "no-la", "no-arap", "paper")
"""The paper's ablation (Table 2) and baseline (Table 1, LiveSketch row), in table order."""

RESULTS_NAME = "results.jsonl"
"""The ablation folder's table of runs (the run folders' own files are named in :mod:`sketchmotion.runs`)."""

__all__ = [  # EVAL_NAME, PREVIEW_NAME, read_manifest are re-exported from runs and evaluation.records
    "DEFAULT_PRESETS", "EVAL_NAME", "PREVIEW_NAME", "RESULTS_NAME", "AblationResult", "AblationRow", "AblationRun",
    "AblationSettings", "RunStatus", "plan_runs", "read_manifest", "run_ablation", "run_config", "run_state",
]


@dataclass
class AblationSettings:
    """Settings shared by every run of an ablation (the presets set the loss weights).

    ``steps`` None keeps each preset's default (1000). ``dtype``/``canvas_size``/``seed`` are as in
    ``sketchmotion animate``.
    """

    presets: Sequence[str] = DEFAULT_PRESETS
    steps: int | None = None
    num_frames: int | None = None
    """None: the model folder's native frame count (``--model toy``: 8), else 24."""
    render_size: int | None = None
    """None: the model folder's native size (``--model toy``: 64), else 256."""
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
class AblationRow:
    """One line of ``results.jsonl``: a run and its :class:`~sketchmotion.evaluation.records.Evaluation`.

    ``status`` says how the run was done; a failed run (its loss became NaN) has an ``error`` and
    no evaluation, and is counted but left out of the table's numbers.
    """

    preset: str
    name: str
    sketch: str
    prompt: str
    result: str
    """The run folder, relative to the ablation folder."""
    status: RunStatus
    evaluation: Evaluation | None = None
    error: str | None = None

    @property
    def method(self) -> str:
        """The table row the run belongs to (its preset)."""
        return self.preset

    def metrics(self) -> dict[str, float | None] | None:
        """The table's numbers of the run (None for a failed run)."""
        return None if self.error is not None or self.evaluation is None else self.evaluation.metrics()

    def to_dict(self) -> dict[str, Any]:
        """The ``results.jsonl`` line: the run's keys, then its evaluation's numbers (or its ``error``)."""
        row: dict[str, Any] = {
            "method": self.preset,
            "preset": self.preset,
            "name": self.name,
            "sketch": self.sketch,
            "prompt": self.prompt,
            "result": self.result,
            "status": self.status.value,
        }
        if self.error is not None:
            row["error"] = self.error
        elif self.evaluation is not None:
            row.update({key: value for key, value in self.evaluation.to_dict().items()
                        if key not in ("result", "sketch", "prompt", "method", "models")})
        return row


@dataclass
class AblationRun:
    """One (preset, sketch) run, as given to the callbacks and returned.

    ``status``: how it is done (:class:`~sketchmotion.runs.RunStatus`: animated from scratch,
    resumed from its checkpoint, or skipped, finished earlier), known when it starts;
    ``finished``: False when ``on_run`` is called as it starts, True when it ends; ``error``: why
    it failed.
    """

    index: int
    total: int
    preset: str
    name: str
    sketch: Path
    prompt: str
    run_dir: Path
    steps: int
    status: RunStatus = RunStatus.ANIMATED
    finished: bool = False
    error: str | None = None
    row: AblationRow | None = None
    config: Any = field(default=None, repr=False)
    """The run's :class:`~sketchmotion.optim.RunConfig`."""


@dataclass
class AblationResult:
    """``rows``: one :class:`AblationRow` per run; ``methods``: :func:`~.evaluate.summarise` by preset."""

    rows: list[AblationRow]
    methods: dict[str, dict[str, Any]]
    results_path: Path
    runs: list[AblationRun]
    models: dict[str, Any]


def run_config(entry: ManifestEntry, preset: str, settings: AblationSettings):
    """The :class:`~sketchmotion.optim.RunConfig` of one run (absolute sketch path)."""
    from .optim import RunConfig
    from .optim.model_defaults import apply_model_defaults

    given = {
        "optim.steps": settings.steps, "optim.num_frames": settings.num_frames, "optim.render_size": settings.render_size,
        "motion_kind": settings.motion_kind, "optim.regularizer_schedule": settings.regularizer_schedule,
        "optim.optimizer": settings.optimizer, "optim.seed": settings.seed, "fps": settings.fps,
    }
    config = RunConfig().with_overrides({
        "sketch": str(Path(entry.sketch).resolve()),  # type: ignore[arg-type]
        "prompt": entry.prompt or "",
        "model": settings.model,
        "device": settings.device,
        "dtype": settings.dtype,
        "canvas_size": settings.canvas_size,
        "fps": settings.fps,
        "motion_kind": settings.motion_kind,
        "fit": settings.fit,
        "preset": preset,
        "optim.num_frames": settings.num_frames,
        "optim.render_size": settings.render_size,
        "optim.seed": settings.seed,
        "optim.regularizer_schedule": settings.regularizer_schedule,
        "optim.optimizer": settings.optimizer,
        "optim.steps": settings.steps,  # None keeps the preset's
    })
    # a model folder's own settings (--model toy) where the ablation left them unset
    return apply_model_defaults(config, given=[key for key, value in given.items() if value is not None], preset_chosen=True)[0]


def run_state(run_dir: Path, config) -> RunStatus:
    """How a run of ``config`` goes on in ``run_dir`` (see :meth:`~sketchmotion.runs.RunFolder.status_for`)."""
    return RunFolder(run_dir).status_for(config.to_dict(), config.optim.steps)


def _cached_evaluation(folder: RunFolder, models: EvalModels) -> Evaluation | None:
    if not folder.eval_path.is_file():
        return None
    try:
        cached = json.loads(folder.eval_path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(cached, dict) or cached.get("request") != _eval_request(folder, models):
        return None
    evaluation = cached.get("evaluation")
    if not isinstance(evaluation, dict) or evaluation.get("skipped"):
        return None  # skipped metrics may be computable now (weights downloaded since)
    try:
        return Evaluation.from_dict(evaluation)
    except (TypeError, ValueError):
        return None


def _eval_request(folder: RunFolder, models: EvalModels) -> dict[str, Any]:
    return {"models": {name: list(value) for name, value in models.requested.items()}, "animation": folder.animation_stamp()}


def _evaluate_run(run: AblationRun, models: EvalModels) -> Evaluation:
    folder = RunFolder(run.run_dir)
    cached = _cached_evaluation(folder, models)
    if cached is not None:
        return cached
    evaluation = dataclasses.replace(score(load_result(run.run_dir), models), models=None)  # the models: once, in the result
    atomic_write_text(folder.eval_path, to_json({"request": _eval_request(folder, models), "evaluation": evaluation}))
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
    from .device import resolve_device, resolve_dtype
    from .pretrained import load_text_to_video

    device = resolve_device(config.device)
    return load_text_to_video(
        config.model, device, resolve_dtype(config.dtype, device), config.revision,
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
    rows: list[AblationRow] = []
    components = None  # the text-to-video model, loaded once at the first run that needs it

    for run in runs:
        config = run.config
        folder = RunFolder(run.run_dir)
        run.status = folder.status_for(config.to_dict(), config.optim.steps)
        if run.status is RunStatus.ANIMATED:
            folder.remove_results()  # another configuration's files must not be resumed or reused
        if on_run is not None:
            on_run(run)
        if run.status is not RunStatus.SKIPPED:
            outputs = [folder.preview_path] if settings.preview else []
            try:
                if components is None:
                    components = _load_prior(config, settings)
                animate(config, outputs=outputs, run_dir=run.run_dir, resume=run.status is RunStatus.RESUMED, progress=on_step,
                        log=log, components=components)
            except Interrupted as exc:
                raise Interrupted(
                    f"interrupted in {run.preset}/{run.name}; finished runs are kept: run the same ablate command "
                    f"again to continue ({exc})"
                ) from None
            except NonFiniteLossError as exc:
                run.error = str(exc)
        row = AblationRow(run.preset, run.name, str(run.sketch.resolve()), run.prompt, os.path.relpath(run.run_dir, out_dir),
                          run.status, error=run.error)
        if run.error is None:
            row.evaluation = _evaluate_run(run, models)
        else:
            log(f"warning: {run.preset}/{run.name} failed: {run.error}")
        run.row, run.finished = row, True
        rows.append(row)
        atomic_write_text(results_path, "".join(to_json(r, indent=None) for r in rows))
        if on_run is not None:
            on_run(run)

    methods = summarise(((row.preset, row.metrics()) for row in rows), list(dict.fromkeys(settings.presets)))
    return AblationResult(rows, methods, results_path, runs, models.describe())
