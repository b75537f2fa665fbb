"""The optimisation stage: configs and presets, the LiveSketch schedule, the loop."""

from ..runs.folder import CHECKPOINT_NAME
from .config import (
    OPTIMIZERS,
    PASSES,
    PRESETS,
    REGULARIZER_SCHEDULES,
    OptimConfig,
    Preset,
    RunConfig,
    apply_preset,
    apply_target_defaults,
)
from .loop import GuidedView, OptimResult, StepInfo, optimise
from .refine import RefinementMLP
from .schedule import livesketch_lr_factor

__all__ = [
    "CHECKPOINT_NAME",
    "GuidedView",
    "OPTIMIZERS",
    "OptimConfig",
    "OptimResult",
    "PASSES",
    "PRESETS",
    "Preset",
    "REGULARIZER_SCHEDULES",
    "RefinementMLP",
    "RunConfig",
    "StepInfo",
    "apply_preset",
    "apply_target_defaults",
    "livesketch_lr_factor",
    "optimise",
]
