"""Motion networks: per-frame control points from a sketch (LiveSketch's network and a scalable field).

``build_motion_model(kind, sketch, num_frames, config)`` returns a :class:`MotionModel` whose
``forward()`` gives a :class:`MotionOutput` (points, local offsets, global points, affine).

============  =======================================  ===============================
kind          parameters (H = 128)                     notes
============  =======================================  ===============================
livesketch    ≈ 2·F·P·H² (50.9 M at P = 64, F = 24)    LiveSketch's architecture
field         0.22 M, independent of P and F            shared per-point MLP + context
============  =======================================  ===============================

Both are float32 on the CPU when built, deterministic given ``MotionConfig.seed`` (the caller's RNG
is left untouched) and movable with ``model.to(device, dtype)``.
"""

from __future__ import annotations

from ..errors import ConfigError
from .. import names as _names
from ..svg.sketch import Sketch
from .base import MotionModel, MotionOutput
from .config import MotionConfig
from .field import MotionField
from .livesketch import LiveSketchMotion
from .optimizer import PathOptimizers, TensorwiseAdam, adam

MOTION_KINDS = _names.MOTION_KINDS

__all__ = [
    "MOTION_KINDS",
    "LiveSketchMotion",
    "MotionConfig",
    "MotionField",
    "MotionModel",
    "MotionOutput",
    "PathOptimizers",
    "TensorwiseAdam",
    "adam",
    "build_motion_model",
]


def build_motion_model(kind: str, sketch: Sketch, num_frames: int, config: MotionConfig | None = None, *,
                       periodic: bool = False) -> MotionModel:
    """Build the motion network ``kind`` (``"livesketch"`` or ``"field"``) for ``sketch`` over ``num_frames`` frames.

    ``periodic``: a looping motion (``--loop``; see :class:`MotionModel`), frame ``F`` being frame 0 again.

    Raises:
        ConfigError: unknown ``kind``, ``num_frames < 1`` (``< 3`` when periodic), or more parameters
        than ``config.max_parameters``.
    """
    config = config or MotionConfig()
    if isinstance(num_frames, bool) or not isinstance(num_frames, int) or num_frames < 1:
        raise ConfigError(f"num_frames must be a positive integer, got {num_frames!r}")
    if kind == "livesketch":
        return LiveSketchMotion(sketch, num_frames, config, periodic)
    if kind == "field":
        return MotionField(sketch, num_frames, config, periodic)
    raise ConfigError(f"unknown motion network {kind!r}; choose one of: {', '.join(MOTION_KINDS)}")
