"""Choices shared by the CLI commands (Typer shows them as enumerations in --help)."""

from __future__ import annotations

from enum import Enum


class Preset(str, Enum):
    paper = "paper"
    livesketch = "livesketch"
    no_la = "no-la"
    no_arap = "no-arap"
    fast = "fast"


class MotionKind(str, Enum):
    livesketch = "livesketch"
    field = "field"


class Schedule(str, Enum):
    joint = "joint"
    paper = "paper"


class Passes(str, Enum):
    two = "two"
    single = "single"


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


class Fit(str, Enum):
    content = "content"
    viewbox = "viewbox"


class Optimizer(str, Enum):
    adam = "adam"
    tensorwise_adam = "tensorwise-adam"
