"""The local executor: the batch's runs one after another in this process, through the same :class:`~.worker.RunWorker` a Ray actor uses."""

from __future__ import annotations

from typing import Callable, Sequence

from ..errors import Interrupted
from .plan import BatchRun, BatchSettings
from .results import BatchRow
from .worker import RunWorker, WorkerState

__all__ = ["run_local"]


def run_local(
    runs: Sequence[BatchRun],
    settings: BatchSettings,
    session: str,
    *,
    on_row: Callable[[BatchRow], None],
    on_workers: Callable[[list[WorkerState]], None] = lambda states: None,
    log: Callable[[str], None] = lambda message: None,
    eval_models=None,
) -> None:
    """Do ``runs`` in order with one worker; every finished run goes to ``on_row``.

    Ctrl-C: the run in progress finishes its step and saves its checkpoint (the optimisation loop's
    own handling), then :class:`~sketchmotion.errors.Interrupted` is raised.
    """
    worker = RunWorker(settings, report=lambda state: on_workers([state]), log=log, eval_models=eval_models)
    for run in runs:
        outcome = worker.execute(run, session)
        if outcome.interrupted:
            raise Interrupted(f"interrupted in {run.label}")
        on_row(outcome.row)  # type: ignore[arg-type]
