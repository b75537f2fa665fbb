"""Model-free motion metrics of an animation (used by ``eval``): shape change, sweep, distortion, jitter, amount.

All lengths are px and all areas px² **of the 256-px reference canvas** (an animation on a 512-px
canvas is measured after scaling by 256/512), so numbers compare across canvas sizes. Lower is
smoother / more shape-preserving for every key except ``motion_magnitude``, which says how much
happens at all: a static result scores 0 on everything, ``motion_magnitude`` included, so it
cannot look good.
"""

from __future__ import annotations

from typing import Any

import torch

from ..animation import Animation
from ..conventions import REFERENCE_CANVAS
from ..losses import arap_energy, stroke_lengths, swept_area

MOTION_METRIC_KEYS = ("length_change", "swept_area", "arap_energy", "jitter", "motion_magnitude")


def motion_metrics(animation: Animation) -> dict[str, Any]:
    """Motion metrics of ``animation`` against its rest pose ``animation.sketch.points``.

    Returns a dict with floats

    * ``length_change``: mean over frames and strokes of ``|L_{f,k} − L⁰_k| / L⁰_k`` (relative stroke
      length change vs the input; strokes of zero length are left out);
    * ``swept_area``: mean over frame transitions of the area swept by all strokes (px², linear
      interpolation, :func:`~sketchmotion.losses.swept_area`);
    * ``arap_energy``: mean over frames of the paper's ARAP energy against the rest pose (px²,
      :func:`~sketchmotion.losses.arap_energy`, rigid variant, Delaunay mesh of the rest points);
    * ``jitter``: mean over interior frames and points of ``‖p_{f+1} − 2 p_f + p_{f−1}‖`` (px);
    * ``motion_magnitude``: mean over frames and points of ``‖p_f − p_rest‖`` (px);

    and ``"per_frame"``: ``{key: list of float}`` — ``F`` values for ``length_change``,
    ``arap_energy`` and ``motion_magnitude``, ``F − 1`` (transitions ``f → f + 1``) for
    ``swept_area``, ``F − 2`` (frames 1 … F − 2) for ``jitter``. A mean over an empty list is 0.
    """
    sketch = animation.sketch
    unit = REFERENCE_CANVAS / sketch.canvas_size
    with torch.no_grad():
        points = animation.points.to(torch.float64)
        rest = sketch.points.to(torch.float64)

        lengths = stroke_lengths(points, sketch)  # (F, K)
        rest_lengths = stroke_lengths(rest, sketch)  # (K,)
        measurable = rest_lengths > 1e-9
        relative = (lengths - rest_lengths).abs() / rest_lengths.clamp_min(1e-9)
        if measurable.any():
            length_change = relative[:, measurable].mean(dim=1)
        else:
            length_change = torch.zeros(points.shape[0], dtype=torch.float64)

        sweep = swept_area(points, sketch).sum(dim=1) * unit**2  # (F - 1,)
        arap = arap_energy(points, sketch) * unit**2  # (F,)
        if points.shape[0] >= 3:
            second = points[2:] - 2 * points[1:-1] + points[:-2]
            jitter = second.norm(dim=-1).mean(dim=1) * unit  # (F - 2,)
        else:
            jitter = torch.zeros(0, dtype=torch.float64)
        magnitude = (points - rest).norm(dim=-1).mean(dim=1) * unit  # (F,)

    per_frame = {
        "length_change": length_change,
        "swept_area": sweep,
        "arap_energy": arap,
        "jitter": jitter,
        "motion_magnitude": magnitude,
    }
    result: dict[str, Any] = {key: float(values.mean()) if values.numel() else 0.0 for key, values in per_frame.items()}
    result["per_frame"] = {key: [float(v) for v in values] for key, values in per_frame.items()}
    return result


def object_motion_metrics(animation: Animation) -> dict[str, dict[str, float]]:
    """:func:`motion_metrics` of every object of a sketch of several objects (:attr:`Sketch.objects`),
    each measured on its own strokes and control points (its own stroke lengths, ARAP mesh and
    jitter): ``{object id: {key: float}}`` with the scalar keys of :data:`MOTION_METRIC_KEYS`.
    Empty for a sketch of one object (its metrics are the whole animation's)."""
    from dataclasses import replace

    from ..svg.sketch import Sketch

    sketch = animation.sketch
    if sketch.num_objects < 2:
        return {}
    result: dict[str, dict[str, float]] = {}
    for obj in sketch.objects:
        rows = torch.cat([sketch.segments[s.segment_start : s.segment_start + s.segment_count]
                          for s in (sketch.strokes[k] for k in obj.strokes)])
        used = torch.unique(rows)  # the object's control points, in order
        remap = torch.full((sketch.num_points,), -1, dtype=torch.long)
        remap[used] = torch.arange(used.numel())
        strokes, start = [], 0
        for stroke_idx in obj.strokes:
            stroke = sketch.strokes[stroke_idx]
            strokes.append(replace(stroke, segment_start=start))
            start += stroke.segment_count
        part = Sketch(sketch.points[used], remap[rows], strokes, canvas_size=sketch.canvas_size, mapping=sketch.mapping)
        metrics = motion_metrics(Animation(part, animation.points[:, used], fps=animation.fps))
        result[obj.id] = {key: metrics[key] for key in MOTION_METRIC_KEYS}
    return result
