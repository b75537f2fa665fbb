"""The Ray executor: a pool of actors, each a :class:`~.worker.RunWorker` that loads the prior ONCE and takes runs from the driver's queue.

* **Pool**: ``workers`` actors, each reserving ``num_gpus`` (``--gpus-per-run``; 0 on CPU-only
  clusters) and ``num_cpus``; the driver keeps one run in flight per actor and hands the next one
  to whichever finishes first.
* **Lost workers**: the actors are created with ``max_restarts=-1`` and ``max_task_retries``: when
  a worker process dies mid-run (killed, out of memory, node lost), Ray restarts the actor (it
  loads the prior again) and resubmits the run, which finds its ``checkpoint.pt`` in the run folder
  and resumes from it (the folder is on a filesystem every node sees). A run that still loses its
  worker after ``max_task_retries`` resubmissions is a failed row, and its actor is replaced.
* **Progress**: each actor reports its :class:`~.worker.WorkerState` (and its log lines) to a
  small board actor, at most every ``report_every`` seconds; the driver polls the board.
* **Ctrl-C** in the driver: no new runs start, the board tells every actor to stop, and each one
  still optimising interrupts itself as a Ctrl-C would (``_thread.interrupt_main``: the SIGINT
  handler of the optimisation loop runs, the step finishes, the checkpoint is saved), the driver waits for them (a second Ctrl-C does not wait), and
  :class:`~sketchmotion.errors.Interrupted` is raised.

This module imports ray; :func:`sketchmotion.batch.require_ray` checks it is installed first.
"""

from __future__ import annotations

import _thread
import collections
import signal
import threading
import time
import uuid
from typing import Any, Callable, Sequence

import ray
from ray.exceptions import GetTimeoutError, RayActorError, RayError, RayTaskError

from ..errors import ConfigError, Interrupted
from .plan import BatchRun, BatchSettings
from .results import FAILED, BatchRow
from .worker import RunOutcome, RunWorker, WorkerState, _row, one_line

__all__ = ["RayPool", "RaySession", "run_ray"]

STOP_WAIT_S = 600.0
"""How long a Ctrl-C waits for the workers to finish their step and save a checkpoint."""


@ray.remote(num_cpus=0)
class ProgressBoard:
    """The workers' states and log lines, polled by the driver; it also carries the driver's stop request."""

    def __init__(self) -> None:
        self.states: dict[int, WorkerState] = {}
        self.messages: list[str] = []
        self.stopping = False

    def report(self, state: WorkerState, messages: list[str]) -> bool:
        self.states[state.slot] = state
        self.messages.extend(messages)
        return self.stopping

    def snapshot(self) -> tuple[list[WorkerState], list[str]]:
        messages, self.messages = self.messages, []
        return [self.states[slot] for slot in sorted(self.states)], messages

    def stop(self) -> None:
        self.stopping = True


class _RunActor:
    """A :class:`RunWorker` in a Ray actor: state and log lines go to the board."""

    def __init__(self, settings: BatchSettings, board_name: str, slot: int, report_every: float) -> None:
        from ..host_memory import keep_freed_memory

        keep_freed_memory()  # the actor's process is ours: large CPU buffers reused across steps
        # the board by name, not by handle: a handle among the constructor's arguments would live in
        # the object store, and a restart (after a lost worker) must not depend on it
        self.board = ray.get_actor(board_name)
        self.report_every = report_every
        self.pending: list[str] = []
        self.last_sent = 0.0
        self.last_doing: tuple | None = None
        self.stop_raised = False
        self.worker = RunWorker(settings, slot=slot, report=self._report, log=self.pending.append)
        self._report(WorkerState(slot, self.worker.name))

    def _report(self, state: WorkerState) -> None:
        now = time.monotonic()
        changed = (state.doing, state.run) != self.last_doing
        if not changed and now - self.last_sent < self.report_every:
            return
        self.last_doing, self.last_sent = (state.doing, state.run), now
        messages, self.pending[:] = list(self.pending), []
        try:
            stop = ray.get(self.board.report.remote(state, messages), timeout=30)
        except RayError:
            return  # progress is best effort: a board that does not answer never stops a run
        busy = state.doing in ("loading", "animating", "resuming")  # a run being scored or written is let finish
        if stop and busy and not self.stop_raised and threading.current_thread() is threading.main_thread():
            # the driver's Ctrl-C, passed on as this process's own: the optimisation loop finishes
            # its step, saves the checkpoint and stops (outside the loop it is a KeyboardInterrupt).
            # interrupt_main runs the SIGINT handler without a real signal, which Ray's worker blocks.
            self.stop_raised = True
            _thread.interrupt_main(signal.SIGINT)

    def execute(self, run: BatchRun, session: str) -> RunOutcome:
        try:
            return self.worker.execute(run, session)
        except KeyboardInterrupt:
            return RunOutcome(run, interrupted=True)
        except Exception as exc:  # the prior cannot be loaded: every run would fail the same way
            return RunOutcome(run, fatal=exc)
        finally:
            self._report(WorkerState(self.worker.slot, self.worker.name))
            self.last_doing = None


RunActor = ray.remote(_RunActor)


CONNECT_TIMEOUT_S = 10.0
"""How long a HOST:PORT is given to answer before the batch says it cannot reach the cluster."""


class RaySession:
    """This process's link to Ray: joined (``auto``, ``HOST:PORT``, ``ray://…``) or started locally
    (``None``); :meth:`close` shuts down only a Ray this session started. One already initialised in
    this process (a test's ``ray.init``) is used as it is."""

    def __init__(self, address: str | None) -> None:
        self.started = False
        if ray.is_initialized():
            return
        if address and "://" not in address and address != "auto":
            _check_reachable(address)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level="warning",
                     configure_logging=True)
        except (ConnectionError, ValueError) as exc:
            raise ConfigError(f"cannot reach the Ray cluster at {address!r}: {one_line(exc)}") from None
        self.started = True

    def close(self) -> None:
        if self.started:
            ray.shutdown()
            self.started = False


def _check_reachable(address: str) -> None:
    """A HOST:PORT that does not answer fails now (ray.init would wait for it for minutes)."""
    import socket

    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--ray-address must be auto, HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ConfigError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc}") from None


class RayPool:
    """The driver's side: actors, the board, the queue of runs and the runs in flight."""

    def __init__(self, runs: Sequence[BatchRun], settings: BatchSettings, session: str, *, workers: int | None,
                 gpus_per_run: float | None, cpus_per_run: float, max_task_retries: int, report_every: float,
                 log: Callable[[str], None]) -> None:
        resources = ray.cluster_resources()
        gpus, cpus = float(resources.get("GPU", 0.0)), float(resources.get("CPU", 0.0))
        self.gpus_per_run = (1.0 if gpus >= 1 else 0.0) if gpus_per_run is None else float(gpus_per_run)
        if self.gpus_per_run > gpus:
            raise ConfigError(f"--gpus-per-run {self.gpus_per_run:g}: the Ray cluster has {gpus:g} GPU(s)")
        if cpus_per_run > cpus:
            raise ConfigError(f"each worker asks for {cpus_per_run:g} CPU(s): the Ray cluster has {cpus:g}")
        room = int(gpus // self.gpus_per_run) if self.gpus_per_run > 0 else int(cpus // cpus_per_run)
        count = workers if workers is not None else max(1, room)
        if workers is not None and workers > room:
            log(f"warning: {workers} workers asked for, the cluster has room for {room} at once; the others wait for resources")
        self.count = max(1, min(count, len(runs)))
        self.settings, self.session = settings, session
        self.cpus_per_run, self.max_task_retries, self.report_every = cpus_per_run, max_task_retries, report_every
        self.log = log
        self.board_name = f"sketchmotion-batch-board-{session}"
        self.board = ProgressBoard.options(name=self.board_name).remote()
        self.actors = [self._actor(slot) for slot in range(self.count)]

    def _actor(self, slot: int):
        return RunActor.options(
            num_cpus=self.cpus_per_run, num_gpus=self.gpus_per_run, max_restarts=-1,
            max_task_retries=self.max_task_retries,
        ).remote(self.settings, self.board_name, slot, self.report_every)

    def replace(self, slot: int) -> None:
        """A fresh actor in ``slot`` (after one that lost its worker too often)."""
        ray.kill(self.actors[slot], no_restart=True)
        self.actors[slot] = self._actor(slot)

    def snapshot(self) -> tuple[list[WorkerState], list[str]]:
        try:
            return ray.get(self.board.snapshot.remote(), timeout=10)
        except (RayError, GetTimeoutError):
            return [], []

    def close(self) -> None:
        for actor in self.actors:
            ray.kill(actor, no_restart=True)
        ray.kill(self.board, no_restart=True)


def _lost_row(run: BatchRun, exc: BaseException, retries: int) -> BatchRow:
    return _row(run, FAILED, _mode_of(run), worker="(lost)", steps=run.steps, attempts=retries + 1,
                error=f"its worker was lost {retries + 1} times: {one_line(exc)}")


def _mode_of(run: BatchRun):
    from ..runs.folder import RunFolder

    return RunFolder(run.run_dir).status_for(run.config.to_dict(), run.config.optim.steps)


def run_ray(
    runs: Sequence[BatchRun],
    settings: BatchSettings,
    session: str,
    *,
    on_row: Callable[[BatchRow], None],
    on_workers: Callable[[list[WorkerState]], None] = lambda states: None,
    log: Callable[[str], None] = lambda message: None,
    workers: int | None = None,
    gpus_per_run: float | None = None,
    cpus_per_run: float = 1.0,
    max_task_retries: int = 2,
    report_every: float = 0.5,
    poll_every: float = 0.2,
) -> None:
    """Do ``runs`` on a pool of Ray actors (see the module docstring); every finished run goes to ``on_row``.

    Ray must be initialised (:class:`RaySession`).

    Raises:
        Interrupted: Ctrl-C (finished runs have their rows; the others resume next time).
        SketchMotionError: what a worker hit loading the prior (every run needs it).
    """
    if not runs:
        return
    session = session or uuid.uuid4().hex
    pool = None
    try:
        pool = RayPool(runs, settings, session, workers=workers, gpus_per_run=gpus_per_run,
                       cpus_per_run=cpus_per_run, max_task_retries=max_task_retries, report_every=report_every, log=log)
        queue = collections.deque(runs)
        in_flight: dict[Any, tuple[int, BatchRun]] = {}
        idle = list(range(pool.count))[::-1]
        stopping, deadline, interrupted = False, None, 0

        def publish() -> None:
            states, messages = pool.snapshot()
            for message in messages:
                log(message)
            if states:
                on_workers(states)

        while in_flight or (queue and not stopping):
            try:
                while idle and queue and not stopping:
                    slot = idle.pop()
                    run = queue.popleft()
                    in_flight[pool.actors[slot].execute.remote(run, session)] = (slot, run)
                done, _ = ray.wait(list(in_flight), num_returns=1, timeout=poll_every)
                publish()
                for ref in done:
                    slot, run = in_flight.pop(ref)
                    idle.append(slot)
                    try:
                        outcome = ray.get(ref)
                    except RayActorError as exc:  # the worker died more often than Ray resubmits
                        pool.replace(slot)
                        outcome = RunOutcome(run, _lost_row(run, exc, max_task_retries))
                    except RayTaskError as exc:
                        outcome = RunOutcome(run, _row(run, FAILED, _mode_of(run), worker="(unknown)", steps=run.steps,
                                                       error=one_line(exc.cause if exc.cause is not None else exc)))
                    if outcome.fatal is not None:
                        raise outcome.fatal
                    if outcome.interrupted:
                        interrupted += 1
                    elif outcome.row is not None:
                        on_row(outcome.row)
                if stopping and deadline is not None and time.monotonic() > deadline:
                    break
            except KeyboardInterrupt:
                if stopping:  # a second Ctrl-C: stop waiting, the last checkpoints are kept
                    break
                stopping, deadline = True, time.monotonic() + STOP_WAIT_S
                log(f"stopping: {len(in_flight)} run(s) finish their step and save a checkpoint (Ctrl-C again not to wait)")
                ray.get(pool.board.stop.remote())
        publish()
        if stopping:
            left = len(queue) + len(in_flight) + interrupted
            raise Interrupted(f"interrupted with {left} run(s) left")
    finally:
        if pool is not None:
            pool.close()
