"""A batch's table of runs: ``DIR/results.jsonl``, one :class:`BatchRow` per finished run.

Each start of a batch begins a new ``results.jsonl`` and appends one line per run as it finishes
(one write per line, flushed: an interrupted batch leaves whole lines); a batch that gets through
all its runs rewrites it, atomically, in manifest order (preset by preset). The file is itself an
eval manifest (``sketchmotion eval --manifest DIR/results.jsonl``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from ..evaluation.records import Evaluation, to_json
from ..io import atomic_write_text
from ..runs.folder import RunStatus, append_json_line

RESULTS_NAME = "results.jsonl"
"""The batch folder's table of runs (the run folders' own files are named in :mod:`sketchmotion.runs`)."""

DONE, FAILED, SKIPPED = "done", "failed", "skipped"
"""The values of a row's ``status``: finished in this start, failed (``error`` says why), finished earlier."""

__all__ = ["DONE", "FAILED", "RESULTS_NAME", "SKIPPED", "BatchRow", "ResultsFile"]


@dataclass
class BatchRow:
    """One line of ``results.jsonl``.

    ``status``: :data:`DONE`, :data:`FAILED` or :data:`SKIPPED`; ``mode``: how the run went on
    (:class:`~sketchmotion.runs.RunStatus`: animated from scratch, resumed from its checkpoint, or
    skipped); ``worker``: ``host:pid`` of the process that finished it; ``attempts``: attempts in
    this start (more than 1 when a worker was lost and the run resumed elsewhere); ``seconds``:
    wall time of the last attempt; ``evaluation``: the scores, with ``--eval`` (and in ``ablate``).
    """

    preset: str
    name: str
    sketch: str
    prompt: str
    seed: int
    result: str
    """The run folder, relative to the batch folder."""
    run_dir: str
    """The run folder, absolute."""
    status: str
    mode: RunStatus
    worker: str
    seconds: float = 0.0
    steps: int = 0
    attempts: int = 0
    error: str | None = None
    evaluation: Evaluation | None = None

    @property
    def method(self) -> str:
        """The table row the run belongs to (its preset)."""
        return self.preset

    @property
    def failed(self) -> bool:
        return self.status == FAILED

    def metrics(self) -> dict[str, float | None] | None:
        """The table's numbers of the run (None for a failed or unscored run)."""
        return None if self.failed or self.evaluation is None else self.evaluation.metrics()

    def to_dict(self) -> dict[str, Any]:
        """The ``results.jsonl`` line: the run's keys, then its evaluation's numbers (when scored)."""
        row: dict[str, Any] = {
            "method": self.preset,
            "preset": self.preset,
            "name": self.name,
            "sketch": self.sketch,
            "prompt": self.prompt,
            "seed": self.seed,
            "result": self.result,
            "run_dir": self.run_dir,
            "status": self.status,
            "mode": self.mode.value,
            "error": self.error,
            "worker": self.worker,
            "seconds": round(self.seconds, 3),
            "steps": self.steps,
            "attempts": self.attempts,
        }
        if self.evaluation is not None and not self.failed:
            row.update({key: value for key, value in self.evaluation.to_dict().items()
                        if key not in ("result", "sketch", "prompt", "method", "models")})
        return row


class ResultsFile:
    """``DIR/results.jsonl``: started empty, appended one row at a time, rewritten in order at the end."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def start(self) -> None:
        """A new, empty table (the previous start's rows are replaced: every run gets a row again)."""
        atomic_write_text(self.path, "")

    def append(self, row: BatchRow) -> None:
        """One line for ``row``, written in one call and flushed to disk."""
        append_json_line(self.path, row.to_dict())

    def rewrite(self, rows: Iterable[BatchRow]) -> None:
        """Replace the table with ``rows`` (atomically)."""
        atomic_write_text(self.path, "".join(to_json(row, indent=None) for row in rows))
