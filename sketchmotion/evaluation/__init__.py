"""Evaluation of animations. Light on import: heavy metrics (CLIP, X-CLIP) live in their own
modules and are imported only when used.

``motion_metrics(animation) -> dict``: model-free motion metrics (see :mod:`.motion_metrics`).
"""

from .motion_metrics import MOTION_METRIC_KEYS, motion_metrics

__all__ = ["MOTION_METRIC_KEYS", "motion_metrics"]
