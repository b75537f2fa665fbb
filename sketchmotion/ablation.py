"""The ablation runner behind ``sketchmotion ablate``: a batch (:mod:`sketchmotion.batch`) of every
sketch of a manifest × every preset, every run evaluated, then tabled per preset.

Layout of the output folder ``DIR`` (the batch's)::

    DIR/<preset>/<name>/      a run folder of sketchmotion.pipeline.animate (config.json,
                              animation.npz, history.json, checkpoint.pt, animation.svg,
                              attempts.jsonl) + eval.json
    DIR/results.jsonl         one line per run (a :class:`~sketchmotion.batch.BatchRow`): method
                              (= preset), name, sketch, prompt, seed, result (the run folder,
                              relative to DIR), run_dir, status (done / failed / skipped), mode
                              (animated / resumed / skipped), error, worker, seconds, and every
                              evaluate() number

``results.jsonl`` is itself an eval manifest: ``sketchmotion eval --manifest DIR/results.jsonl``
re-scores it (e.g. once the CLIP weights are available).

The manifest is the batch's (:mod:`sketchmotion.batch.plan`): JSON Lines with ``sketch`` and
``prompt`` (``name`` and ``seed`` optional), or a ``.json`` object ``{sketch path: prompt}`` such as
``examples/prompts.json``. Relative paths are relative to the manifest's folder.

Resumable: a run whose ``animation.npz`` was made with the same configuration (every setting but
the device and the unused ``motion.seed``) for all its steps is skipped; a run folder with the same
``config.json`` and a ``checkpoint.pt`` but no finished animation is resumed; a folder made with
another configuration is started over. Its evaluation is reused from ``eval.json`` when the
animation and the evaluation models are unchanged and no metric was skipped. A run that fails is a
row with its ``error``, left out of the table; the others go on.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from .batch import BatchRow, BatchRun, BatchSettings, ExecutorOptions, WorkerState, plan_runs, run_batch, run_config, run_state
from .batch.results import RESULTS_NAME
from .names import ABLATION_PRESETS
from .evaluation.records import read_manifest
from .runs.folder import EVAL_NAME, PREVIEW_NAME, RunStatus

DEFAULT_PRESETS = ABLATION_PRESETS
"""The paper's ablation (Table 2) and baseline (Table 1, LiveSketch row), in table order."""

AblationRow = BatchRow
"""One line of ``results.jsonl`` (the batch's row)."""
AblationRun = BatchRun
"""One (preset, sketch) run."""

__all__ = [  # EVAL_NAME, PREVIEW_NAME, read_manifest are re-exported from runs and evaluation.records
    "DEFAULT_PRESETS", "EVAL_NAME", "PREVIEW_NAME", "RESULTS_NAME", "AblationResult", "AblationRow", "AblationRun",
    "AblationSettings", "RunStatus", "plan_runs", "read_manifest", "run_ablation", "run_config", "run_state",
]


@dataclass
class AblationSettings(BatchSettings):
    """A batch's settings with the paper's presets, every run evaluated."""

    presets: Sequence[str] = DEFAULT_PRESETS
    evaluate: bool = True


@dataclass
class AblationResult:
    """``rows``: one :class:`AblationRow` per run; ``methods``: :func:`~.evaluate.summarise` by preset."""

    rows: list[BatchRow]
    methods: dict[str, dict[str, Any]]
    results_path: Path
    runs: list[BatchRun]
    models: dict[str, Any]


def run_ablation(
    manifest: str | os.PathLike,
    out_dir: str | os.PathLike,
    settings: AblationSettings | None = None,
    options: ExecutorOptions | None = None,
    *,
    models=None,
    on_start: Callable[[list[BatchRun]], None] | None = None,
    on_row: Callable[[BatchRow], None] | None = None,
    on_workers: Callable[[list[WorkerState]], None] | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> AblationResult:
    """Animate every sketch of ``manifest`` with every preset into ``out_dir``, evaluate all, table them.

    Args:
        manifest: sketches and prompts (see the module docstring).
        out_dir: the output folder (created).
        settings: shared settings (default :class:`AblationSettings`; ``evaluate`` is always on).
        options: the executor (default: local, in this process).
        models: evaluation models to share (local executor; default: built from ``settings``).
        on_start, on_row, on_workers, log: as :func:`sketchmotion.batch.run_batch`.

    Returns:
        The rows, the per-preset table and the results path (failed runs are rows with their
        ``error``, left out of the table).
    """
    from dataclasses import replace

    from .evaluation.evaluate import EvalModels, summarise

    settings = replace(settings or AblationSettings(), evaluate=True)
    models = models or EvalModels(settings.clip_model, settings.xclip_model, settings.device, settings.local_files_only)
    result = run_batch(manifest, out_dir, settings, options, on_start=on_start, on_row=on_row, on_workers=on_workers, log=log,
                       eval_models=models)
    methods = summarise(((row.preset, row.metrics()) for row in result.rows), list(dict.fromkeys(settings.presets)))
    return AblationResult(result.rows, methods, result.results_path, result.runs, models.describe())
