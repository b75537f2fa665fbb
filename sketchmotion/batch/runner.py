"""``run_batch``: plan the runs of a manifest, skip what is finished, hand the rest to an executor, keep ``results.jsonl``."""

from __future__ import annotations

import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..errors import Interrupted, MissingDependencyError
from ..evaluation.records import read_manifest
from ..runs.folder import RunFolder, RunStatus
from .plan import BatchRun, BatchSettings, plan_runs, run_state
from .results import DONE, FAILED, RESULTS_NAME, SKIPPED, BatchRow, ResultsFile
from .worker import WorkerState, skipped_row

__all__ = ["EXECUTORS", "BatchResult", "ExecutorOptions", "RAY_INSTALL_HINT", "require_ray", "run_batch"]

EXECUTORS = ("local", "ray")
RAY_INSTALL_HINT = "pip install 'sketchmotion[ray]'"


@dataclass
class ExecutorOptions:
    """How the runs are spread: ``local`` (in this process, one after another) or ``ray`` (a pool of actors).

    ``workers`` None: one per GPU of the cluster (``gpus_per_run`` each; default 1 where the cluster
    has GPUs, else 0), or one per ``cpus_per_run`` CPUs on a CPU-only cluster. ``ray_address``:
    None starts a local Ray, ``auto`` / ``HOST:PORT`` join a running cluster. ``max_task_retries``:
    how often a run whose worker died is resubmitted (resuming from its checkpoint).
    """

    executor: str = "local"
    workers: int | None = None
    ray_address: str | None = None
    gpus_per_run: float | None = None
    cpus_per_run: float = 1.0
    max_task_retries: int = 2
    report_every: float = 0.5
    """Seconds between two progress reports of a Ray worker."""
    poll_every: float = 0.2
    """Seconds between two looks of the driver at the workers' progress."""


@dataclass
class BatchResult:
    """``rows``: one :class:`BatchRow` per run in manifest order (preset by preset)."""

    rows: list[BatchRow]
    runs: list[BatchRun]
    results_path: Path
    counts: dict[str, int] = field(default_factory=dict)
    """Rows by ``status`` (done, failed, skipped)."""

    @property
    def ok(self) -> bool:
        """Every run is done (now or earlier)."""
        return not self.counts.get(FAILED)


def require_ray() -> None:
    """:class:`MissingDependencyError` naming the extra when ray is not installed."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise MissingDependencyError(f"--executor ray needs Ray: {RAY_INSTALL_HINT}") from None


def run_batch(
    manifest: str | os.PathLike,
    out_dir: str | os.PathLike,
    settings: BatchSettings | None = None,
    options: ExecutorOptions | None = None,
    *,
    on_start: Callable[[list[BatchRun]], None] | None = None,
    on_row: Callable[[BatchRow], None] | None = None,
    on_workers: Callable[[list[WorkerState]], None] | None = None,
    log: Callable[[str], None] = lambda message: None,
    eval_models: Any = None,
) -> BatchResult:
    """Animate every (sketch, prompt, preset, seed) of ``manifest`` into ``out_dir``, one run folder each.

    Args:
        manifest: sketches and prompts (:mod:`sketchmotion.batch.plan`).
        out_dir: the batch folder: ``<preset>/<name>/`` run folders and ``results.jsonl`` (created).
        settings: shared run settings (default :class:`BatchSettings`).
        options: the executor (default local).
        on_start: called with every planned run before the first starts.
        on_row: called with each row as its run finishes (in finishing order).
        on_workers: called with the workers' :class:`WorkerState` as they change.
        log: the runs' warnings and the executor's messages.
        eval_models: evaluation models to share with the local executor.

    Returns:
        The rows in manifest order; ``results.jsonl`` holds the same. A run that failed is a row
        with its ``error``; the others go on.

    Raises:
        InputError: a bad manifest or setting (before anything is written).
        MissingDependencyError: ``ray`` asked for and not installed.
        Interrupted: Ctrl-C; finished runs have their rows, the next start skips them and resumes the others.
    """
    settings = settings or BatchSettings()
    options = options or ExecutorOptions()
    if options.executor not in EXECUTORS:
        from ..errors import ConfigError

        raise ConfigError(f"unknown executor {options.executor!r}; choose from: {', '.join(EXECUTORS)}")
    if options.executor == "ray":
        require_ray()
    out_dir = Path(out_dir)
    runs = plan_runs(read_manifest(manifest, require=("sketch", "prompt")), out_dir, settings)
    # finished runs need no worker unless they are to be scored
    finished_earlier = {run.index for run in runs if not settings.evaluate and run_state(run.run_dir, run.config) is RunStatus.SKIPPED}
    ray_session = None
    if options.executor == "ray" and len(finished_earlier) < len(runs):
        from .ray_executor import RaySession

        ray_session = RaySession(options.ray_address)  # an unreachable cluster fails before any output
    try:
        return _run(runs, finished_earlier, out_dir, settings, options, on_start, on_row, on_workers, log, eval_models)
    finally:
        if ray_session is not None:
            ray_session.close()


def _run(runs, finished_earlier, out_dir, settings, options, on_start, on_row, on_workers, log, eval_models) -> BatchResult:
    out_dir.mkdir(parents=True, exist_ok=True)
    results = ResultsFile(out_dir / RESULTS_NAME)
    results.start()
    session = uuid.uuid4().hex
    rows: dict[int, BatchRow] = {}

    def finished(row: BatchRow, run: BatchRun) -> None:
        if row.status in (DONE, SKIPPED) and not settings.keep_checkpoints:  # animation.npz marks it finished
            RunFolder(run.run_dir).remove_checkpoint()
        rows[run.index] = row
        results.append(row)
        if on_row is not None:
            on_row(row)

    if on_start is not None:
        on_start(runs)
    todo = []
    for run in runs:
        if run.index in finished_earlier:
            finished(skipped_row(run), run)
        else:
            todo.append(run)
    by_label = {run.label: run for run in todo}

    def on_done(row: BatchRow) -> None:
        finished(row, by_label[f"{row.preset}/{row.name}"])

    try:
        if options.executor == "local":
            from .local import run_local

            run_local(todo, settings, session, on_row=on_done, on_workers=on_workers or (lambda states: None), log=log,
                      eval_models=eval_models)
        else:
            from .ray_executor import run_ray

            run_ray(todo, settings, session, on_row=on_done, on_workers=on_workers or (lambda states: None), log=log,
                    workers=options.workers, gpus_per_run=options.gpus_per_run,
                    cpus_per_run=options.cpus_per_run, max_task_retries=options.max_task_retries,
                    report_every=options.report_every, poll_every=options.poll_every)
    except Interrupted as exc:
        raise Interrupted(
            f"{exc}; {len(rows)} of {len(runs)} runs finished (in {results.path}): run the same command again to "
            "continue (finished runs are skipped, interrupted ones resume from their checkpoints)"
        ) from None
    ordered = [rows[run.index] for run in runs if run.index in rows]
    results.rewrite(ordered)
    counts = {status: sum(row.status == status for row in ordered) for status in (DONE, FAILED, SKIPPED)}
    return BatchResult(ordered, runs, results.path, counts)
