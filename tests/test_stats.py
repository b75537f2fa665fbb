"""The tables' confidence intervals: the percentile bootstrap over runs (sketchmotion.evaluation.stats)."""

from __future__ import annotations

import numpy as np
import pytest

from sketchmotion.evaluation.stats import bootstrap_ci, paired_bootstrap_ci


def test_bootstrap_interval_holds_the_mean_and_is_reproducible():
    values = [0.2, 0.5, 0.4, 0.9, 0.6, 0.3]
    low, high = bootstrap_ci(values)
    assert low < np.mean(values) < high
    assert min(values) <= low and high <= max(values)
    assert bootstrap_ci(values) == (low, high)  # seeded: a table prints the same twice
    assert bootstrap_ci(values, seed=1) != (low, high)
    narrow = bootstrap_ci(values, confidence=0.5)
    assert low < narrow[0] < narrow[1] < high


def test_bootstrap_degenerate_cases_and_bad_input():
    assert bootstrap_ci([0.7]) == (0.7, 0.7)  # one run: no spread known
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert bootstrap_ci([0.0, 1.0]) == (0.0, 1.0)  # resampled means 0, 0.5, 1 with 1/4, 1/2, 1/4
    for bad in ([], [1.0, float("nan")], [float("inf")]):
        with pytest.raises(ValueError):
            bootstrap_ci(bad)
    with pytest.raises(ValueError):
        bootstrap_ci([1.0, 2.0], confidence=1.0)


def test_bootstrap_interval_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(3)
    trials, covered, widths = 300, 0, []
    for trial in range(trials):
        sample = rng.normal(1.0, 2.0, size=40)
        low, high = bootstrap_ci(sample, resamples=1000, seed=trial)
        covered += low <= 1.0 <= high
        widths.append(high - low)
    assert 0.89 <= covered / trials <= 0.99
    # the width is about 2 x 1.96 x sigma / sqrt(n) = 1.24
    assert np.mean(widths) == pytest.approx(2 * 1.96 * 2.0 / np.sqrt(40), rel=0.1)


def test_paired_difference_cancels_what_the_cells_share():
    cells = np.array([0.1, 5.0, 0.3, 9.0, 2.0])  # very different cells
    mean, (low, high) = paired_bootstrap_ci(cells + 0.5, cells)
    assert mean == pytest.approx(0.5) and (low, high) == pytest.approx((0.5, 0.5))
    unpaired = bootstrap_ci(cells + 0.5)
    assert unpaired[1] - unpaired[0] > 1.0  # unpaired, the cells' spread hides the shift
    with pytest.raises(ValueError):
        paired_bootstrap_ci([1.0, 2.0], [1.0])
