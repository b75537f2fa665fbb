"""One batch worker: loads the prior once, then does runs one at a time (the same code in-process and in a Ray actor).

:meth:`RunWorker.execute` takes a :class:`~.plan.BatchRun`, decides how it goes on from its run
folder (skipped when finished, resumed from ``checkpoint.pt`` when it has one of the same
configuration, else animated from scratch), drives :func:`sketchmotion.pipeline.animate` with the
worker's already loaded text-to-video components, optionally scores the result, and returns a
:class:`RunOutcome`. Each attempt is logged in the run folder's ``attempts.jsonl`` (``start``, the
step it ``running`` from, then ``done`` / ``failed`` / ``interrupted``), so a run whose worker was
lost shows where the next attempt resumed. A run that fails (a corrupt sketch, a NaN loss, any
error) is a failed row; only a prior that cannot be loaded, which every run needs, is raised.
Progress leaves through ``report`` (:class:`WorkerState`); nothing is printed.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..bounded_io import read_json
from ..errors import InputError, Interrupted, OutputPathError, SketchMotionError
from ..io import atomic_write_text
from ..limits import MAX_RUN_LOG_BYTES
from ..runs.folder import RunFolder, RunStatus
from .plan import BatchRun, BatchSettings
from .results import DONE, FAILED, SKIPPED, BatchRow

__all__ = ["RunOutcome", "RunWorker", "WorkerState", "one_line", "skipped_row", "worker_id"]


def worker_id() -> str:
    """``host:pid`` of this process: how rows and progress name a worker."""
    return f"{socket.gethostname()}:{os.getpid()}"


def one_line(exc: BaseException) -> str:
    """An error as one line: the message's first line (with the class name unless it is one of ours)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, SketchMotionError) and text:
        return text
    return f"{exc.__class__.__name__}: {text}" if text else exc.__class__.__name__


@dataclass
class WorkerState:
    """What one worker is doing: ``doing`` is ``loading``, ``animating``, ``resuming``, ``evaluating`` or ``idle``."""

    slot: int
    worker: str
    doing: str = "idle"
    run: str | None = None
    step: int = 0
    total: int = 0


@dataclass
class RunOutcome:
    """What :meth:`RunWorker.execute` returns: the row, or ``interrupted`` (stopped by a Ctrl-C; no row)."""

    run: BatchRun
    row: BatchRow | None = None
    interrupted: bool = False
    fatal: BaseException | None = None
    """An error every run would hit (the prior cannot be loaded): the batch stops with it."""


def _row(run: BatchRun, status: str, mode: RunStatus, **fields: Any) -> BatchRow:
    return BatchRow(run.preset, run.name, str(run.sketch.resolve()), run.prompt, run.seed,
                    os.path.relpath(run.run_dir, run.out_dir), str(run.run_dir.resolve()), status, mode,
                    fields.pop("worker", worker_id()), **fields)


def skipped_row(run: BatchRun) -> BatchRow:
    """The row of a run finished earlier, without scores (what the driver writes when no evaluation is asked)."""
    return _row(run, SKIPPED, RunStatus.SKIPPED, steps=run.steps)


# ---- evaluation (cached in the run folder's eval.json)

def _eval_request(folder: RunFolder, models) -> dict[str, Any]:
    return {"models": {name: list(value) for name, value in models.requested.items()}, "animation": folder.animation_stamp()}


def _cached_evaluation(folder: RunFolder, models):
    from ..evaluation.records import Evaluation

    if not folder.eval_path.is_file():
        return None
    try:  # a bounded regular file; anything unreadable is no cache
        cached = read_json(folder.eval_path, "cached evaluation", MAX_RUN_LOG_BYTES)
    except InputError:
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


def evaluate_run(run_dir: Path, models):
    """The :class:`~sketchmotion.evaluation.records.Evaluation` of a finished run: from ``eval.json`` when it
    was computed from the same animation and models, else scored now and cached there."""
    from ..evaluation.evaluate import load_result, score
    from ..evaluation.records import to_json

    folder = RunFolder(run_dir)
    cached = _cached_evaluation(folder, models)
    if cached is not None:
        return cached
    evaluation = dataclasses.replace(score(load_result(run_dir), models), models=None)  # the models: once, in the result
    atomic_write_text(folder.eval_path, to_json({"request": _eval_request(folder, models), "evaluation": evaluation}))
    return evaluation


class RunWorker:
    """Does the runs of a batch one after another, with ONE loaded prior (and evaluation models).

    Args:
        settings: the batch's settings (model, device, evaluation).
        slot: the worker's number in its pool (progress lines).
        report: called with a :class:`WorkerState` when the worker starts, loads, steps or ends a run.
        log: the pipeline's warnings, prefixed with the run.
        eval_models: an :class:`~sketchmotion.evaluation.evaluate.EvalModels` to share (default: built
            from ``settings`` on the first evaluation).
    """

    def __init__(self, settings: BatchSettings, *, slot: int = 0, report: Callable[[WorkerState], None] | None = None,
                 log: Callable[[str], None] = lambda message: None, eval_models=None) -> None:
        self.settings = settings
        self.slot = slot
        self.report = report or (lambda state: None)
        self.log = log
        self.eval_models = eval_models
        self._components = None
        self._components_key: tuple | None = None

    @property
    def name(self) -> str:
        return worker_id()

    def _state(self, doing: str, run: BatchRun | None = None, step: int = 0, total: int = 0) -> None:
        self.report(WorkerState(self.slot, self.name, doing, run.label if run else None, step, total))

    def prior(self, config):
        """The text-to-video components every run shares (same model, device, dtype), loaded on first use."""
        from .. import pretrained
        from ..device import resolve_device, resolve_dtype

        device = resolve_device(config.device)
        key = (config.model, str(device), config.dtype, config.revision, config.prior_family)
        if self._components is None or self._components_key != key:
            self._components = None  # the old model goes before the new one loads
            self._components = pretrained.load_text_to_video(
                config.model, device, resolve_dtype(config.dtype, device), config.revision,
                local_files_only=self.settings.local_files_only, family=config.prior_family,
            )
            self._components_key = key
        return self._components

    def _models(self):
        if self.eval_models is None:
            from ..evaluation.evaluate import EvalModels

            settings = self.settings
            self.eval_models = EvalModels(settings.clip_model, settings.xclip_model, settings.device, settings.local_files_only)
        return self.eval_models

    def execute(self, run: BatchRun, session: str = "") -> RunOutcome:
        """Do one run (see the module docstring); ``session`` names the batch start, to count its attempts.

        Raises:
            SketchMotionError: only when the prior cannot be loaded (every run needs it).
        """
        from ..pipeline import animate

        config = run.config
        folder = RunFolder(run.run_dir)
        started = time.perf_counter()
        mode = folder.status_for(config.to_dict(), config.optim.steps)
        error: str | None = None
        if mode is not RunStatus.SKIPPED:
            try:  # planned runs were checked, but the folder may have changed since (a link planted, a foreign config)
                folder.require_run_folder()
                if mode is RunStatus.ANIMATED:
                    folder.remove_results()  # another configuration's files must not be resumed or reused
                self._state("loading", run, 0, run.steps)
                components = self.prior(config)  # errors here are every run's: raised
                attempt = 1 + sum(1 for event in folder.attempts() if event.get("event") == "start" and event.get("session") == session)
                event = {"session": session, "attempt": attempt, "worker": self.name}
                folder.append_attempt({"event": "start", **event, "mode": mode.value, "time": time.time()})
            except OutputPathError as exc:  # this run's folder cannot be written: its row fails, the batch goes on
                self._state("idle")
                return RunOutcome(run, _row(run, FAILED, mode, worker=self.name, seconds=time.perf_counter() - started,
                                            steps=run.steps, attempts=0, error=one_line(exc)))
            doing = "resuming" if mode is RunStatus.RESUMED else "animating"
            first_step: list[int] = []

            def on_step(info) -> None:
                if not first_step:
                    first_step.append(info.step)
                    folder.append_attempt({"event": "running", **event, "from_step": info.step - 1})
                self._state(doing, run, info.step, info.total)

            outputs = [folder.preview_path] if self.settings.preview else []
            try:
                animate(config, outputs=outputs, run_dir=run.run_dir, resume=mode is RunStatus.RESUMED, progress=on_step,
                        log=lambda message: self.log(f"{run.label}: {message}"), components=components)
            except (Interrupted, KeyboardInterrupt) as exc:
                folder.append_attempt({"event": "interrupted", **event, "message": one_line(exc) if str(exc) else "interrupted"})
                self._state("idle")
                return RunOutcome(run, interrupted=True)
            except Exception as exc:  # a corrupt sketch, a NaN loss, an out-of-memory: this run fails, the batch goes on
                error = one_line(exc)
                folder.append_attempt({"event": "failed", **event, "error": error})
            if error is None:
                folder.append_attempt({"event": "done", **event, "seconds": round(time.perf_counter() - started, 3)})
        evaluation = None
        if error is None and self.settings.evaluate:
            self._state("evaluating", run, run.steps, run.steps)
            try:
                evaluation = evaluate_run(run.run_dir, self._models())
            except KeyboardInterrupt:
                self._state("idle")
                return RunOutcome(run, interrupted=True)
            except Exception as exc:
                error = f"evaluation: {one_line(exc)}"
        attempts = sum(1 for event in folder.attempts() if event.get("event") == "start" and event.get("session") == session)
        status = FAILED if error is not None else SKIPPED if mode is RunStatus.SKIPPED else DONE
        row = _row(run, status, mode, worker=self.name, seconds=time.perf_counter() - started, steps=run.steps,
                   attempts=attempts, error=error, evaluation=evaluation)
        self._state("idle")
        return RunOutcome(run, row)
