"""``sketchmotion batch``: many sketches × presets × seeds, one run folder each, in-process or on a Ray cluster.

* :mod:`.plan`: :class:`BatchSettings`, the manifest's runs (:func:`plan_runs`) and their configs.
* :mod:`.results`: :class:`BatchRow`, ``results.jsonl`` (:class:`ResultsFile`).
* :mod:`.worker`: :class:`RunWorker`, the code that does a run, with the prior loaded once.
* :mod:`.local` / :mod:`.ray_executor`: the executors (Ray is optional and imported only there).
* :mod:`.runner`: :func:`run_batch`, what the CLI and ``ablate`` call.

This package sits above the pipeline (it drives :func:`sketchmotion.pipeline.animate`) and below
the CLI; progress leaves through callbacks, nothing is printed.
"""

from .plan import BatchRun, BatchSettings, plan_runs, run_config, run_name, run_state
from .results import DONE, FAILED, RESULTS_NAME, SKIPPED, BatchRow, ResultsFile
from .runner import EXECUTORS, RAY_INSTALL_HINT, BatchResult, ExecutorOptions, require_ray, run_batch
from .worker import RunOutcome, RunWorker, WorkerState, evaluate_run, worker_id

__all__ = [
    "DONE", "EXECUTORS", "FAILED", "RAY_INSTALL_HINT", "RESULTS_NAME", "SKIPPED", "BatchResult", "BatchRow", "BatchRun",
    "BatchSettings", "ExecutorOptions", "ResultsFile", "RunOutcome", "RunWorker", "WorkerState", "evaluate_run",
    "plan_runs", "require_ray", "run_batch", "run_config", "run_name", "run_state", "worker_id",
]
