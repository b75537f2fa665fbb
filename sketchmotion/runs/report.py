"""The report of a run: loss terms over steps (``losses.png``), per-frame motion metrics
(``motion.png``) and the filmstrip, drawn from a run folder.

A run report, not an export format: it reads the run folder (:class:`~.folder.RunFolder`) and the
motion metrics (:mod:`sketchmotion.evaluation`), so it sits above the writers and the evaluation.
matplotlib is imported lazily and used without pyplot (a ``Figure`` on an Agg canvas), so plotting
never changes the backend or global state of a program that imports sketchmotion.
:func:`write_run_pictures` writes all three into a run folder. Every file is written atomically.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

from ..animation import Animation
from ..errors import InputError, MissingDependencyError
from ..io import atomic_path
from .folder import FILMSTRIP_PICTURE, LOSSES_PICTURE, MOTION_PICTURE, RunFolder

NOT_PLOTTED = ("step", "t")
"""History columns that are not loss terms: the step counter and the sampled diffusion timestep."""

SMOOTH_FROM = 50
"""With at least this many steps a running mean (window ~ steps / 25) is drawn over the raw curve."""

DPI = 100

FILMSTRIP_SIZE = 256
"""Width in px of each frame of a run folder's ``filmstrip.png``."""

_MOTION_LABELS = {
    "length_change": "relative length change",
    "swept_area": "swept area (px², f → f+1)",
    "arap_energy": "ARAP energy (px²)",
    "jitter": "jitter (px)",
    "motion_magnitude": "motion magnitude (px)",
}


def _figure(width_in: float, height_in: float) -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency of the package
        raise MissingDependencyError("plots need matplotlib: pip install matplotlib") from exc
    figure = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(figure)
    return figure


def _layout(figure: Any, rows: int, cols: int) -> None:
    """Fixed margins in inches (room for tick labels, panel titles and the suptitle): a third of
    the time of matplotlib's constrained layout, whose text measuring made the two run pictures
    cost ~2 s of every run."""
    width, height = figure.get_size_inches()
    figure.subplots_adjust(left=0.8 / width, right=1 - 0.15 / width, bottom=0.5 / height, top=1 - 0.55 / height,
                           wspace=0.4, hspace=0.65 if rows > 1 else 0.2)


def _grid(count: int) -> tuple[int, int]:
    cols = 1 if count == 1 else 2 if count <= 4 else 3
    return math.ceil(count / cols), cols


def _save(figure: Any, path: str | os.PathLike) -> Path:
    with atomic_path(path, suffix=".png") as tmp:
        figure.savefig(tmp, format="png", dpi=DPI, facecolor="white")
    return Path(path)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def loss_series(history: Sequence[dict[str, Any]]) -> dict[str, tuple[list[float], list[float]]]:
    """``{term: (steps, values)}`` of every numeric column except :data:`NOT_PLOTTED`, in first-seen order.

    A row without ``"step"`` counts as its 1-based position; non-finite and missing values are skipped.
    """
    series: dict[str, tuple[list[float], list[float]]] = {}
    for position, row in enumerate(history, start=1):
        step = row.get("step", position)
        step = float(step) if _is_number(step) else float(position)
        for name, value in row.items():
            if name in NOT_PLOTTED or not _is_number(value):
                continue
            steps, values = series.setdefault(name, ([], []))
            steps.append(step)
            values.append(float(value))
    return series


def _running_mean(values: Sequence[float], window: int) -> list[float]:
    out, total = [], 0.0
    for idx, value in enumerate(values):
        total += value
        if idx >= window:
            total -= values[idx - window]
        out.append(total / min(idx + 1, window))
    return out


LOG_FROM_RATIO = 10.0
"""A loss panel is drawn on a log axis when its values are all positive and span this factor (a decade) or more."""


def log_scaled(values: Sequence[float]) -> bool:
    """Whether a loss term's panel is drawn on a log axis: every value positive, spanning at least
    :data:`LOG_FROM_RATIO` (a narrower positive range reads better on a linear axis)."""
    return bool(values) and min(values) > 0 and max(values) >= LOG_FROM_RATIO * min(values)


def _log_axis(ax: Any) -> None:
    """A log y axis labelled in plain numbers (``0.01``, ``1e-05``) at its decades, without minor
    ticks: matplotlib's default labels are typeset math and its minor ticks are dozens of artists
    per panel, together about half of the picture's drawing time; a decade or more always has a
    labelled tick."""
    from matplotlib import ticker

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda value, _: f"{value:g}"))
    ax.yaxis.set_minor_locator(ticker.NullLocator())


TICK_BINS = 4
"""At most this many intervals between labelled ticks per axis (five ticks or fewer): matplotlib's
automatic choice puts up to ten on each of a panel's axes, and every tick is made and drawn as two
marks, two labels and a grid line. Both run pictures of a horse run, in a warm process: 0.50 s
with matplotlib's ticks, 0.41-0.42 s with these."""


def _sparse_ticks(ax: Any) -> None:
    """At most :data:`TICK_BINS` intervals on the x axis (whole steps or frames) and on a linear y
    axis (a log axis keeps its decades)."""
    from matplotlib import ticker

    ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=TICK_BINS, integer=True))
    if ax.get_yscale() == "linear":
        ax.yaxis.set_major_locator(ticker.MaxNLocator(nbins=TICK_BINS))


def losses_figure(history: Sequence[dict[str, Any]], title: str | None = None) -> Any:
    """A matplotlib ``Figure``: one panel per loss term over steps, log y where the term is positive and spans a decade (:func:`log_scaled`).

    Raises:
        InputError: the history holds no numeric loss term.
    """
    series = loss_series(history)
    if not series:
        raise InputError("the history has no loss terms to plot")
    rows, cols = _grid(len(series))
    figure = _figure(4.0 * cols, 2.6 * rows)
    axes = figure.subplots(rows, cols, squeeze=False)
    _layout(figure, rows, cols)
    for slot, (name, (steps, values)) in enumerate(series.items()):
        ax = axes[slot // cols][slot % cols]
        smooth = len(values) >= SMOOTH_FROM
        ax.plot(steps, values, color="#0a66c2", linewidth=1.0, alpha=0.35 if smooth else 1.0, label=name)
        if smooth:
            ax.plot(steps, _running_mean(values, max(2, len(values) // 25)), color="#0a66c2", linewidth=1.6)
        if log_scaled(values):
            _log_axis(ax)
        _sparse_ticks(ax)
        ax.set_title(name, fontsize=10, y=1.0)  # a fixed place: matplotlib measures every tick label to place a title itself
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
    for slot in range(len(series), rows * cols):
        axes[slot // cols][slot % cols].set_visible(False)
    if title:
        figure.suptitle(title, fontsize=11)
    return figure


def plot_losses(history: Sequence[dict[str, Any]], path: str | os.PathLike, title: str | None = None) -> Path:
    """Write ``losses.png``: each loss term of ``history`` (rows ``{"step": 1, "sds": …, "length": …}``) over steps."""
    return _save(losses_figure(history, title), path)


def motion_series(animation: Animation) -> dict[str, tuple[list[float], list[float]]]:
    """``{metric: (frames, values)}`` of ``motion_metrics(animation)["per_frame"]`` placed on the frame axis.

    ``F`` values sit on frames ``0 … F-1``, ``F - 1`` (transitions) on ``f + 0.5``, ``F - 2``
    (second differences) on the interior frames ``1 … F-2``.
    """
    from ..evaluation import motion_metrics

    num_frames = animation.num_frames
    series: dict[str, tuple[list[float], list[float]]] = {}
    for name, values in motion_metrics(animation)["per_frame"].items():
        count = len(values)
        if count == num_frames:
            frames = [float(f) for f in range(count)]
        elif count == num_frames - 1:
            frames = [f + 0.5 for f in range(count)]
        else:
            first = (num_frames - count) / 2.0
            frames = [first + f for f in range(count)]
        if count:
            series[name] = (frames, [float(v) for v in values])
    return series


def motion_figure(animation: Animation, title: str | None = None) -> Any:
    """A matplotlib ``Figure``: one panel per motion metric over frames (the panel title shows its mean)."""
    series = motion_series(animation)
    if not series:
        raise InputError("an animation of one frame has no motion to plot")
    rows, cols = _grid(len(series))
    figure = _figure(4.0 * cols, 2.6 * rows)
    axes = figure.subplots(rows, cols, squeeze=False)
    _layout(figure, rows, cols)
    for slot, (name, (frames, values)) in enumerate(series.items()):
        ax = axes[slot // cols][slot % cols]
        ax.plot(frames, values, color="#c2410a", marker="o", markersize=3, linewidth=1.2)
        mean = sum(values) / len(values)
        ax.axhline(mean, color="#c2410a", linewidth=0.8, linestyle="--", alpha=0.6)
        ax.set_title(f"{_MOTION_LABELS.get(name, name)} · mean {mean:.3g}", fontsize=10, y=1.0)
        ax.set_xlabel("frame", fontsize=8)
        ax.set_xlim(-0.5, animation.num_frames - 0.5)
        _sparse_ticks(ax)
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
    for slot in range(len(series), rows * cols):
        axes[slot // cols][slot % cols].set_visible(False)
    facts = f"{animation.num_frames} frames at {animation.fps:g} fps"
    figure.suptitle(f"{title} · {facts}" if title else f"motion of {facts}", fontsize=11)
    return figure


def plot_motion(animation: Animation, path: str | os.PathLike, title: str | None = None) -> Path:
    """Write ``motion.png``: the per-frame motion metrics of ``animation`` (see :func:`motion_series`)."""
    return _save(motion_figure(animation, title), path)


def write_run_pictures(run_dir: str | os.PathLike, *, size: int = FILMSTRIP_SIZE, filmstrip_frames: int = 8) -> list[Path]:
    """Write ``losses.png``, ``motion.png`` and ``filmstrip.png`` into a run folder.

    The folder holds ``animation.npz`` and, from ``animate``, ``history.json`` and ``config.json``.
    ``losses.png`` is left out when there is no history (or it has no loss terms) and ``motion.png``
    when the animation has a single frame or was made by a run of no steps (its ``steps`` metadata
    is 0: the only motion is the network's initialisation, a tenth of a pixel); the filmstrip shows
    up to ``filmstrip_frames`` frames ``size`` px wide.

    Returns:
        the written paths.

    Raises:
        AnimationFileError: no readable ``animation.npz`` or a malformed ``history.json``.
    """
    from ..writers import write_outputs

    folder = RunFolder(run_dir)
    animation = folder.animation()
    prompt = folder.prompt(animation)
    title = f"“{prompt}”" if prompt else None
    written: list[Path] = []
    history = folder.history()
    if loss_series(history):
        written.append(plot_losses(history, folder.picture_path(LOSSES_PICTURE), title))
    if animation.num_frames > 1 and animation.metadata.get("steps") != 0:
        written.append(plot_motion(animation, folder.picture_path(MOTION_PICTURE), title))
    written += write_outputs(animation, [folder.picture_path(FILMSTRIP_PICTURE)], size=size, filmstrip_frames=filmstrip_frames)
    return written
