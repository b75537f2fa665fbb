"""Choices shared by the CLI commands (Typer shows them as enumerations in --help).

The values come from the library's own lists in :mod:`sketchmotion.names` (torch-free, so that
``--help`` imports no torch), which the stages re-export and a test matches against their objects. A member's name is its
value with ``-`` as ``_`` (``Preset.no_la`` is ``"no-la"``).
"""

from __future__ import annotations

from enum import Enum
from typing import Iterable

# sketchmotion.names only: building --help must not import torch (tests/test_cli_startup.py)
from sketchmotion.names import FAMILIES, FITS, MOTION_KINDS, OPTIMIZERS, PASSES, INTERPOLATIONS, PRESET_DESCRIPTIONS, REGULARIZER_SCHEDULES


def one_of(values: Iterable[str]) -> str:
    """``a, b or c``: the values of a choice, for a help line."""
    values = list(values)
    return ", ".join(values[:-1]) + " or " + values[-1] if len(values) > 1 else "".join(values)


def _choices(name: str, values: Iterable[str]) -> type[Enum]:
    return Enum(name, {value.replace("-", "_"): value for value in values}, type=str, module=__name__)  # type: ignore[return-value]


Preset = _choices("Preset", PRESET_DESCRIPTIONS)
MotionKind = _choices("MotionKind", MOTION_KINDS)
Schedule = _choices("Schedule", REGULARIZER_SCHEDULES)
Passes = _choices("Passes", PASSES)
Optimizer = _choices("Optimizer", OPTIMIZERS)
Fit = _choices("Fit", FITS)
PriorFamily = _choices("PriorFamily", FAMILIES)
Interpolation = _choices("Interpolation", INTERPOLATIONS)
INTERPOLATE_HELP = "Between keyframes with --fps: cubic (C1) or linear."
PRIOR_FAMILY_HELP = one_of(FAMILIES) + " (default: detected from the model)."

PRESET_HELP = "Settings: " + one_of(PRESET_DESCRIPTIONS) + "."
PRESET_NAMES = ", ".join(PRESET_DESCRIPTIONS)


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
