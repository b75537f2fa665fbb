"""Evaluation of animations. Light on import: heavy metrics (CLIP, X-CLIP) live in their own
modules and are imported only when used.

``motion_metrics(animation) -> dict``: model-free motion metrics (see :mod:`.motion_metrics`).
``judge_motion(points) -> {"best": prompt, "scores": {...}}``: which vocabulary motion the control
points make, model-free (see :mod:`.motion_judge`).
"""

from .motion_judge import judge_motion
from .motion_metrics import MOTION_METRIC_KEYS, motion_metrics

__all__ = ["MOTION_METRIC_KEYS", "judge_motion", "motion_metrics"]
