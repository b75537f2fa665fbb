"""The optimisation stage: configs and presets, the LiveSketch schedule, the loop."""

from .config import PRESETS, OptimConfig, RunConfig, apply_preset, apply_target_defaults
from .loop import CHECKPOINT_NAME, OptimResult, StepInfo, optimise
from .refine import RefinementMLP
from .schedule import livesketch_lr_factor

__all__ = [
    "CHECKPOINT_NAME",
    "OptimConfig",
    "OptimResult",
    "PRESETS",
    "RefinementMLP",
    "RunConfig",
    "StepInfo",
    "apply_preset",
    "apply_target_defaults",
    "livesketch_lr_factor",
    "optimise",
]
