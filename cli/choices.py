"""Choices shared by the CLI commands (Typer shows them as enumerations in --help).

The values come from the library's own lists, so a new preset, network or optimiser shows up here
without an edit: :data:`~sketchmotion.optim.PRESETS`, :data:`~sketchmotion.motion.MOTION_KINDS`,
the optimiser settings' lists and :data:`~sketchmotion.svg.reader.FITS`. A member's name is its
value with ``-`` as ``_`` (``Preset.no_la`` is ``"no-la"``).
"""

from __future__ import annotations

from enum import Enum
from typing import Iterable

from sketchmotion.motion import MOTION_KINDS
from sketchmotion.optim import OPTIMIZERS, PASSES, PRESETS, REGULARIZER_SCHEDULES
from sketchmotion.pretrained.families import FAMILIES
from sketchmotion.svg.reader import FITS


def one_of(values: Iterable[str]) -> str:
    """``a, b or c``: the values of a choice, for a help line."""
    values = list(values)
    return ", ".join(values[:-1]) + " or " + values[-1] if len(values) > 1 else "".join(values)


def _choices(name: str, values: Iterable[str]) -> type[Enum]:
    return Enum(name, {value.replace("-", "_"): value for value in values}, type=str, module=__name__)  # type: ignore[return-value]


Preset = _choices("Preset", PRESETS)
MotionKind = _choices("MotionKind", MOTION_KINDS)
Schedule = _choices("Schedule", REGULARIZER_SCHEDULES)
Passes = _choices("Passes", PASSES)
Optimizer = _choices("Optimizer", OPTIMIZERS)
Fit = _choices("Fit", FITS)
PriorFamily = _choices("PriorFamily", FAMILIES)
PRIOR_FAMILY_HELP = one_of(FAMILIES) + " (default: detected from the model)."

PRESET_HELP = "Settings: " + one_of(PRESETS) + "."
PRESET_NAMES = ", ".join(PRESETS)


class Device(str, Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"
    mps = "mps"


class DType(str, Enum):
    auto = "auto"
    float32 = "float32"
    float16 = "float16"
    bfloat16 = "bfloat16"


DEVICE_HELP = one_of(Device) + " (auto: cuda, then mps, then cpu)."
DTYPE_HELP = one_of(DType) + " (auto: float16 on CUDA)."


FIT_HELP = "Placement: " + one_of(FITS) + " (its tight bounds or the page's frame)."
