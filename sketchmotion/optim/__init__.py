"""The optimisation stage: configs and presets, the LiveSketch schedule, the loop, the track fitter."""

from ..runs.folder import CHECKPOINT_NAME
from .config import (
    FITTERS,
    GLOBAL_INITS,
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
from .track import TrackConfig, fit  # the module stays reachable as sketchmotion.optim.track
from .refine import RefinementMLP
from .schedule import livesketch_lr_factor

__all__ = [
    "CHECKPOINT_NAME",
    "FITTERS",
    "GLOBAL_INITS",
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
    "TrackConfig",
    "apply_preset",
    "apply_target_defaults",
    "fit",
    "livesketch_lr_factor",
    "optimise",
]
