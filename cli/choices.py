"""Choices shared by the CLI commands (Typer shows them as enumerations in --help).

The values come from the library's own lists, so a new preset, network or optimiser shows up here
without an edit: :data:`~sketchmotion.optim.PRESETS`, :data:`~sketchmotion.motion.MOTION_KINDS`,
the optimiser settings' lists and :data:`~sketchmotion.svg.reader.FITS`. A member's name is its
value with ``-`` as ``_`` (``Preset.no_la`` is ``"no-la"``).
"""

from __future__ import annotations

from enum import Enum
from typing import Iterable

from sketchmotion.geometry.timing import INTERPOLATIONS
from sketchmotion.motion import MOTION_KINDS
from sketchmotion.optim import OPTIMIZERS, PASSES, PRESETS, REGULARIZER_SCHEDULES
from sketchmotion.pretrained.families import FAMILIES
from sketchmotion.svg.reader import FITS


def _choices(name: str, values: Iterable[str]) -> type[Enum]:
    return Enum(name, {value.replace("-", "_"): value for value in values}, type=str, module=__name__)  # type: ignore[return-value]


Preset = _choices("Preset", PRESETS)
MotionKind = _choices("MotionKind", MOTION_KINDS)
Schedule = _choices("Schedule", REGULARIZER_SCHEDULES)
Passes = _choices("Passes", PASSES)
Optimizer = _choices("Optimizer", OPTIMIZERS)
Fit = _choices("Fit", FITS)
PriorFamily = _choices("PriorFamily", FAMILIES)
Interpolation = _choices("Interpolation", INTERPOLATIONS)
INTERPOLATE_HELP = (
    "How the control points move between the run's frames when --fps resamples them: cubic (a C1 curve through "
    "every frame, Catmull-Rom) or linear; periodic for a --loop run."
)
PRIOR_FAMILY_HELP = (
    "Family of the text-to-video model: modelscope (UNet3D: ModelScope, ZeroScope), animatediff (SD-1.5 + motion "
    "adapter) or wan (Wan 2.1, flow matching); default: read from the folder's model_index.json or the known hub id."
)

PRESET_HELP = "Named settings: " + "; ".join(f"{name}: {preset.description}" for name, preset in PRESETS.items()) + "."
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


FIT_HELP = (
    "How the drawing is placed in the canvas: content fits its tight bounds (5% margin); viewbox keeps the "
    "document's own frame (its viewBox), so stroke widths and framing keep their proportions."
)
