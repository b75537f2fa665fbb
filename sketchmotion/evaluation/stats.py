"""Confidence intervals of the paper-style tables: the percentile bootstrap over runs.

A table cell is the mean of a metric over a preset's runs; its interval says how far that mean
could move with other runs of the same grid. :func:`bootstrap_ci` resamples the runs with
replacement (:data:`BOOTSTRAP_RESAMPLES` times, seeded, so a table prints the same twice) and takes
the central :data:`CONFIDENCE` of the resampled means. :func:`paired_bootstrap_ci` does the same for
the difference of two presets run on the same (drawing, prompt, seed) cells: the mean of the
per-cell differences, which cancels what the cells share (a hard drawing is hard for both).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

CONFIDENCE = 0.95
"""Coverage of the tables' intervals."""
BOOTSTRAP_RESAMPLES = 4000
"""Resamples per interval (the interval's ends move by well under its width from one seed to another)."""


def bootstrap_ci(values: Sequence[float], *, confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap interval ``(low, high)`` of the mean of ``values``.

    One value gives ``(value, value)`` (no spread is known); NaN or infinite values are refused.
    Raises ValueError for no values, a ``confidence`` outside (0, 1) or ``resamples < 1``.
    """
    data = np.asarray(values, dtype=np.float64).ravel()
    if data.size == 0:
        raise ValueError("a confidence interval needs at least one value")
    if not np.isfinite(data).all():
        raise ValueError("values must be finite")
    if not 0.0 < confidence < 1.0 or resamples < 1:
        raise ValueError(f"confidence must be in (0, 1) and resamples >= 1, got {confidence}, {resamples}")
    if data.size == 1:
        return float(data[0]), float(data[0])
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, data.size, size=(resamples, data.size))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(low), float(high)


def paired_bootstrap_ci(first: Sequence[float], second: Sequence[float], **kwargs) -> tuple[float, tuple[float, float]]:
    """``(mean difference, (low, high))`` of ``first - second``, paired element by element
    (the same cell of the grid under two presets); ``kwargs`` as :func:`bootstrap_ci`."""
    a, b = np.asarray(first, dtype=np.float64).ravel(), np.asarray(second, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired values must match one to one, got {a.size} and {b.size}")
    difference = a - b
    interval = bootstrap_ci(difference, **kwargs)  # refuses an empty or non-finite pairing
    return float(difference.mean()), interval
