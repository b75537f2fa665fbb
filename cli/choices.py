"""Choices shared by the CLI commands (Typer shows them as enumerations in --help).

The values come from the library's own lists in :mod:`sketchmotion.names` (torch-free, so that
``--help`` imports no torch), which the stages re-export and a test matches against their objects. A member's name is its
value with ``-`` as ``_`` (``Preset.no_la`` is ``"no-la"``).
"""

from __future__ import annotations

from enum import Enum
from typing import Iterable

# sketchmotion.names only: building --help must not import torch (tests/test_cli_startup.py)
from sketchmotion.names import FAMILIES, FITS, MOTION_KINDS, OPTIMIZERS, PASSES, PRESET_DESCRIPTIONS, REGULARIZER_SCHEDULES


def _choices(name: str, values: Iterable[str]) -> type[Enum]:
    return Enum(name, {value.replace("-", "_"): value for value in values}, type=str, module=__name__)  # type: ignore[return-value]


Preset = _choices("Preset", PRESET_DESCRIPTIONS)
MotionKind = _choices("MotionKind", MOTION_KINDS)
Schedule = _choices("Schedule", REGULARIZER_SCHEDULES)
Passes = _choices("Passes", PASSES)
Optimizer = _choices("Optimizer", OPTIMIZERS)
Fit = _choices("Fit", FITS)
PriorFamily = _choices("PriorFamily", FAMILIES)
PRIOR_FAMILY_HELP = (
    "Family of the text-to-video model: modelscope (UNet3D: ModelScope, ZeroScope), animatediff (SD-1.5 + motion "
    "adapter) or wan (Wan 2.1, flow matching); default: read from the folder's model_index.json or the known hub id."
)

PRESET_HELP = "Named settings: " + "; ".join(f"{name}: {text}" for name, text in PRESET_DESCRIPTIONS.items()) + "."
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


FIT_HELP = (
    "How the drawing is placed in the canvas: content fits its tight bounds (5% margin); viewbox keeps the "
    "document's own frame (its viewBox), so stroke widths and framing keep their proportions."
)
