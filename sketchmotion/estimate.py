"""What a run costs before it starts: FLOPs per part of one step, memory, seconds on named GPUs.

The public face of the estimate (``sketchmotion estimate``, the one line a run logs first, the
benchmarks). It lives in the :mod:`sketchmotion.cost` package, one seam per module:

* :mod:`sketchmotion.cost.model_configs`: the model's configs, read without weights;
* :mod:`sketchmotion.cost.counting`: the prior's parts on the meta device, the sketch's parts;
* :mod:`sketchmotion.cost.step`: one step's FLOPs by part for each way of passing;
* :mod:`sketchmotion.cost.run`: :func:`estimate_run`, memory and seconds per named GPU;
* :mod:`sketchmotion.cost.report`: :class:`RunEstimate` and the formatting of its numbers.
"""

from __future__ import annotations

from .cost.model_configs import MODELSCOPE_CONFIGS, ModelConfigs, model_configs
from .cost.report import RunEstimate, format_bytes, format_flops, format_seconds
from .cost.run import CHUNKED_FRAMES, estimate_run
from .cost.step import PASS_KINDS

__all__ = [
    "CHUNKED_FRAMES",
    "MODELSCOPE_CONFIGS",
    "PASS_KINDS",
    "ModelConfigs",
    "RunEstimate",
    "estimate_run",
    "format_bytes",
    "format_flops",
    "format_seconds",
    "model_configs",
]
