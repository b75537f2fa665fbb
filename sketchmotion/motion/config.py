"""Settings of the motion networks (LiveSketch-compatible and the scalable motion field)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..errors import ConfigError


@dataclass
class MotionConfig:
    """How the per-frame control points are produced.

    Shared by both networks (``build_motion_model(kind, ...)``); fields prefixed ``field_`` only
    affect the ``field`` network. Network inputs and outputs are expressed in px of the 256-px
    reference canvas and converted to the sketch's canvas, so the same settings (and learning rates)
    mean the same at any canvas size.
    """

    hidden: int = 128
    """Width of every hidden layer (LiveSketch ``inter_dim``: 128)."""
    seed: int = 0
    """Seed of the parameter initialisation; the caller's global RNG is left untouched."""

    scale_weight: float = 0.05
    """Global path: per-frame scale = 1 + scale_weight · head output (LiveSketch: 0.05)."""
    shear_weight: float = 0.1
    """Global path: shear = shear_weight · head output (LiveSketch: 0.1)."""
    rotation_weight: float = 0.01
    """Global path: rotation (radians) = rotation_weight · head output (LiveSketch: 0.01)."""
    translation_weight: float = 1.0
    """Global path: translation (px of the 256-px canvas) = translation_weight · head output (LiveSketch: 1)."""

    input_normalisation: Literal["none", "canvas"] = "none"
    """Network input = control points relative to the centre of mass, in px of the 256-px canvas
    (``none``, LiveSketch's default ``normalize_input=0``) or divided by the canvas size
    (``canvas``, LiveSketch's ``normalize_tensor``). Only the input features change: the global
    affine always acts on the centred points in px."""
    positional_encoding_base: float = 10000.0
    """LiveSketch network: base of the sinusoidal encoding of the flat (frame, point) index
    ``frame · P + point`` (the transformer encoding; 10000 in LiveSketch)."""
    positional_dropout: float = 0.0
    """LiveSketch network: dropout on the positional encoding in training mode. LiveSketch trains
    with 0.1 (its module is never put in eval mode); 0 keeps ``forward()`` a pure function of the
    parameters."""
    output_init_gain: float = 0.01
    """Factor on the PyTorch-default initialisation of the last layer of the local path and of the
    global head(s), both networks. 0.01: the first output is within ~0.1 px of the rest pose while
    every layer receives gradient. 1 reproduces LiveSketch's initialisation exactly (its first
    output is up to ~12 px off the rest pose, mostly from shear); 0 starts exactly at the rest pose
    (the first step then only trains those last layers)."""
    max_parameters: int | None = None
    """Refuse to build a network with more parameters than this (``ConfigError``), e.g. a LiveSketch
    network for a large SVG whose flat layers would not fit in memory. ``None``: no limit."""

    field_point_frequencies: int = 6
    """Field network: octaves of the Fourier features of the centred (x, y) (scaled to about
    [−1, 1]); frequencies π·2^k, k < this (finest wavelength ≈ 8 px at 256 px)."""
    field_frame_frequencies: int = 4
    """Field network: octaves of the Fourier features of the normalised frame time t ∈ [0, 1]
    (finest period 1/8 of the clip: 3 frames of 24)."""
    field_layers: int = 2
    """Field network: hidden layers after the first of each head."""

    loop_harmonics: int = 4
    """Both networks, looping runs (``--loop``) only: the per-frame outputs are the nearest
    trigonometric polynomial of this degree in the phase ``2π f / F``, capped so that its fastest
    cycle spans 4 frames or more (:func:`~sketchmotion.geometry.timing.periodic_degree`): 4 keeps
    cycles of 24, 12, 8 and 6 frames of a 24-frame clip, 2 (cycles of 8 and 4 frames) of an
    8-frame one. Lower: smoother loops."""

    local_space: Literal["free", "nonaffine"] = "free"
    """Both networks: what the local path may add. ``free`` (LiveSketch): any offset per point and
    frame. ``nonaffine``: each frame's offsets minus their least-squares affine part over each
    object's rest points (``δ − A (AᵀA)⁺ Aᵀ δ``, ``A = [1, x, y]``), so the local path makes only
    what the global path's affine cannot, and its gradient is the pull's non-affine part."""

    def __post_init__(self) -> None:
        if not isinstance(self.hidden, int) or isinstance(self.hidden, bool) or self.hidden < 2 or self.hidden % 2:
            raise ConfigError(f"motion.hidden must be an even integer >= 2, got {self.hidden!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"motion.seed must be an integer, got {self.seed!r}")
        for name in ("scale_weight", "shear_weight", "rotation_weight", "translation_weight", "output_init_gain"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not (value >= 0 and value != float("inf")):
                raise ConfigError(f"motion.{name} must be a finite number >= 0, got {value!r}")
        if self.input_normalisation not in ("none", "canvas"):
            raise ConfigError(f"motion.input_normalisation must be 'none' or 'canvas', got {self.input_normalisation!r}")
        if not self.positional_encoding_base > 1:
            raise ConfigError(f"motion.positional_encoding_base must be > 1, got {self.positional_encoding_base!r}")
        if not 0 <= self.positional_dropout < 1:
            raise ConfigError(f"motion.positional_dropout must be in [0, 1), got {self.positional_dropout!r}")
        if not isinstance(self.loop_harmonics, int) or isinstance(self.loop_harmonics, bool) or not 1 <= self.loop_harmonics <= 64:
            raise ConfigError(f"motion.loop_harmonics must be an integer in [1, 64], got {self.loop_harmonics!r}")
        for name in ("field_point_frequencies", "field_frame_frequencies", "field_layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 16:
                raise ConfigError(f"motion.{name} must be an integer in [0, 16], got {value!r}")
        if self.local_space not in ("free", "nonaffine"):
            raise ConfigError(f"motion.local_space must be 'free' or 'nonaffine', got {self.local_space!r}")
        if self.max_parameters is not None and not (isinstance(self.max_parameters, int) and self.max_parameters > 0):
            raise ConfigError(f"motion.max_parameters must be a positive integer or None, got {self.max_parameters!r}")
