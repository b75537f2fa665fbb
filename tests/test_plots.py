"""Pictures of a run: losses.png, motion.png, and write_run_pictures on a run folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from browser_utils import SAMPLE_FRAMES, sample_animation
from sketchmotion import Animation
from sketchmotion.errors import AnimationFileError, InputError
from sketchmotion.evaluation import motion_metrics
from sketchmotion.runs import report as plots


def _history(num_steps: int = 60) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for step in range(1, num_steps + 1):
        row = {"step": step, "sds": float(rng.normal(0.1, 0.3)), "length": 0.1 / step, "arap": float(0.05 + 0.01 * rng.random()), "t": int(rng.integers(50, 950))}
        if step % 2 == 0:
            row["area_global"] = 1e-5 * step  # a term logged only every other step
        rows.append(row)
    return rows


def _visible_axes(figure):
    return [ax for ax in figure.axes if ax.get_visible()]


def _png(path):
    with Image.open(path) as image:
        assert image.format == "PNG"
        return np.asarray(image.convert("RGB"))


def test_loss_series_keeps_numeric_terms_only():
    history = [
        {"step": 1, "sds": 0.5, "length": 0.2, "t": 900, "note": "x", "flag": True},
        {"step": 2, "sds": float("nan"), "length": 0.1, "t": 800},
        {"sds": 0.25, "area": 3e-5},  # no step: its position
    ]
    series = plots.loss_series(history)
    assert list(series) == ["sds", "length", "area"]
    assert series["sds"] == ([1.0, 3.0], [0.5, 0.25])
    assert series["length"] == ([1.0, 2.0], [0.2, 0.1])
    assert series["area"] == ([3.0], [3e-5])


def test_losses_figure_has_one_panel_per_term_log_where_positive_over_a_decade():
    history = _history()
    figure = plots.losses_figure(history, title="a horse")
    axes = {ax.get_title(): ax for ax in _visible_axes(figure)}
    assert sorted(axes) == ["arap", "area_global", "length", "sds"]
    assert axes["length"].get_yscale() == "log" and axes["area_global"].get_yscale() == "log"  # 0.1 -> 0.0017, 2e-5 -> 6e-4
    assert axes["arap"].get_yscale() == "linear"  # positive, but within 0.05-0.06
    assert axes["sds"].get_yscale() == "linear"  # the SDS surrogate takes negative values
    figure.canvas.draw()  # a log axis is labelled in plain numbers at its decades, with no minor ticks
    labels = [label.get_text() for label in axes["length"].get_yticklabels() if label.get_text()]
    assert labels and all("$" not in text for text in labels) and "0.01" in labels, labels
    assert axes["length"].yaxis.get_minorticklocs().size == 0
    assert [plots.log_scaled(v) for v in ([1.0, 10.0], [1.0, 9.9], [0.0, 100.0], [-1.0, 5.0], [])] == [True, False, False, False, False]
    raw, smooth = axes["length"].get_lines()  # 60 steps: raw curve and running mean
    np.testing.assert_allclose(raw.get_xdata(), np.arange(1, 61))
    np.testing.assert_allclose(raw.get_ydata(), [0.1 / s for s in range(1, 61)])
    assert len(smooth.get_ydata()) == 60 and smooth.get_ydata()[-1] > raw.get_ydata()[-1]  # mean lags a falling curve
    np.testing.assert_allclose(axes["area_global"].get_lines()[0].get_xdata(), np.arange(2, 61, 2))
    assert figure.get_suptitle() == "a horse"
    short = plots.losses_figure(_history(10))
    assert all(len(ax.get_lines()) == 1 for ax in _visible_axes(short))


def test_run_pictures_label_at_most_a_few_ticks_per_axis():
    """Whole steps and frames, at most TICK_BINS + 1 labelled ticks on each x axis and linear y axis
    (matplotlib's own choice was up to ten, each drawn as marks, labels and a grid line)."""
    animation = sample_animation()
    for figure in (plots.losses_figure(_history(200)), plots.motion_figure(animation)):
        figure.canvas.draw()
        for ax in _visible_axes(figure):
            low, high = ax.get_xlim()
            xs = [x for x in ax.get_xticks() if low <= x <= high]
            assert 2 <= len(xs) <= plots.TICK_BINS + 1 and all(float(x).is_integer() for x in xs), (ax.get_title(), xs)
            if ax.get_yscale() == "linear":
                low, high = ax.get_ylim()
                assert 2 <= len([y for y in ax.get_yticks() if low <= y <= high]) <= plots.TICK_BINS + 1, ax.get_title()


def test_plot_losses_writes_a_png_atomically(tmp_path):
    path = plots.plot_losses(_history(), tmp_path / "losses.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["losses.png"]
    pixels = _png(path)
    assert pixels.shape == (2 * 260, 2 * 400, 3)  # 2 x 2 panels of 4 x 2.6 in at 100 dpi
    assert (pixels.min(axis=-1) < 128).mean() > 0.005  # curves and text, not a blank page
    with pytest.raises(InputError):
        plots.plot_losses([{"step": 1, "t": 500}], tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


def test_motion_series_places_every_metric_on_the_frame_axis():
    anim = sample_animation()
    series = plots.motion_series(anim)
    per_frame = motion_metrics(anim)["per_frame"]
    assert list(series) == list(per_frame)
    for name, (frames, values) in series.items():
        assert values == pytest.approx(per_frame[name])
    assert series["motion_magnitude"][0] == [float(f) for f in range(SAMPLE_FRAMES)]
    assert series["swept_area"][0] == [f + 0.5 for f in range(SAMPLE_FRAMES - 1)]
    assert series["jitter"][0] == [float(f) for f in range(1, SAMPLE_FRAMES - 1)]


def test_plot_motion_writes_one_panel_per_metric(tmp_path):
    anim = sample_animation()
    figure = plots.motion_figure(anim)
    axes = _visible_axes(figure)
    metrics = motion_metrics(anim)
    assert len(axes) == len(metrics["per_frame"])
    titles = " ".join(ax.get_title() for ax in axes)
    assert f"mean {metrics['motion_magnitude']:.3g}" in titles
    path = plots.plot_motion(anim, tmp_path / "motion.png")
    assert _png(path).shape == (2 * 260, 3 * 400, 3)
    # one frame: nothing between frames (sweep, jitter), the per-frame metrics as single points
    single = plots.motion_figure(Animation.static(anim.sketch, 1))
    assert len(_visible_axes(single)) == 3


def _run_folder(tmp_path, anim, history=None, config=True):
    run = tmp_path / "run"
    run.mkdir(parents=True)
    anim.save(run / "animation.npz")
    if history is not None:
        (run / "history.json").write_text(json.dumps(history))
    if config:
        (run / "config.json").write_text(json.dumps({"prompt": "a wave", "fps": anim.fps}))
    return run


def test_write_run_pictures_writes_all_three(tmp_path):
    run = _run_folder(tmp_path, sample_animation(metadata={}), _history())
    written = plots.write_run_pictures(run, size=64)
    assert [p.name for p in written] == ["losses.png", "motion.png", "filmstrip.png"]
    assert sorted(p.name for p in run.iterdir()) == ["animation.npz", "config.json", "filmstrip.png", "history.json", "losses.png", "motion.png"]
    strip = _png(run / "filmstrip.png")
    assert strip.shape[0] == 32 and strip.shape[1] == SAMPLE_FRAMES * 64 + (SAMPLE_FRAMES - 1)  # 200 x 100 viewBox, 1-px rules
    for name in ("losses.png", "motion.png"):
        assert _png(run / name).size > 0


def test_write_run_pictures_without_history_or_motion(tmp_path):
    anim = sample_animation()
    run = _run_folder(tmp_path, anim, history=None, config=False)
    assert [p.name for p in plots.write_run_pictures(run, size=32)] == ["motion.png", "filmstrip.png"]
    single = _run_folder(tmp_path / "one", Animation.static(anim.sketch, 1), history=[])
    assert [p.name for p in plots.write_run_pictures(single, size=32)] == ["filmstrip.png"]


def test_write_run_pictures_bad_folders(tmp_path):
    with pytest.raises(AnimationFileError):
        plots.write_run_pictures(tmp_path)
    run = _run_folder(tmp_path, sample_animation(), history=None)
    (run / "history.json").write_text('{"step": 1}')
    with pytest.raises(AnimationFileError):
        plots.write_run_pictures(run)
    (run / "history.json").write_text("not json")
    with pytest.raises(AnimationFileError):
        plots.write_run_pictures(run)
    # nothing half-written
    assert sorted(p.name for p in run.iterdir()) == ["animation.npz", "config.json", "history.json"]
