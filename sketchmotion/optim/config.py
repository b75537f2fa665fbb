"""Optimisation settings, the composed run configuration and the named presets.

Defaults follow LiveSketch and the paper: 1000 steps, 24 frames, 256 px render, local path lr 0.005
with guidance 30, global path lr 1e-4 with guidance 40, Adam (0.9, 0.9, eps 1e-6), LiveSketch's
warm-up-then-exponential-decay schedule, λ_len 0.1, λ_area 1e-5, λ_arap 0.1.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError
from ..guidance import GuidanceConfig
from ..losses import LossConfig
from ..motion import MotionConfig


@dataclass
class OptimConfig:
    """How the motion network is optimised."""

    steps: int = 1000
    """Optimisation steps (LiveSketch: 1000)."""
    num_frames: int = 24
    """Frames of the animation (ModelScope was trained on 16-24)."""
    render_size: int = 256
    """Side in px of the frames given to the guidance."""
    passes: Literal["two", "single"] = "two"
    """``two``: a local pass (guidance ``guidance_scale_local``, local optimiser) and a global pass
    (``guidance_scale_global``, global optimiser) per step, as LiveSketch does; ``single``: one
    guidance call per step updating both paths."""
    lr_local: float = 0.005
    """Base learning rate of the local path (and the shared backbone)."""
    lr_global: float = 1e-4
    """Base learning rate of the global path."""
    guidance_scale_local: float = 30.0
    """Classifier-free guidance scale of the local pass."""
    guidance_scale_global: float = 40.0
    """Classifier-free guidance scale of the global pass."""
    optimizer: Literal["adam", "tensorwise-adam"] = "adam"
    """``adam``: LiveSketch's. ``tensorwise-adam``: Adam with ONE second moment per parameter tensor
    (:class:`~sketchmotion.motion.TensorwiseAdam`), which keeps the relative sizes of the gradients
    inside a tensor; used for the LiveSketch network with target-video guidance."""
    adam_betas: tuple[float, float] = (0.9, 0.9)
    adam_eps: float = 1e-6
    lr_init: float = 0.002
    """LiveSketch schedule: log-linear decay from ``lr_init`` to ``lr_final`` (as a multiplier of the
    base rates, normalised by ``lr_init``), with a sine warm-up from ``lr_delay_mult`` over
    ``lr_delay_steps`` steps."""
    lr_final: float = 0.0008
    lr_delay_mult: float = 0.1
    lr_delay_steps: int = 100
    constant_lr: bool = False
    """Keep the base learning rates (no schedule)."""
    regularizer_schedule: Literal["joint", "paper"] = "joint"
    """``joint``: LA and ARAP are added to the loss of the same backward pass. ``paper``: after each
    guidance update a small refinement MLP maps the control points to refined ones, trained on
    LA + ARAP + a fidelity term to the guided result (the paper's two-stage description)."""
    refine_steps: int = 1
    """Refinement-MLP updates per step (``paper`` schedule)."""
    refine_lr: float = 1e-3
    """Learning rate of the refinement MLP."""
    refine_fidelity: float = 1.0
    """Weight of the fidelity term ``Σ ‖refined − guided‖²`` over frames and points (px² of a 256-px
    canvas; summed like the LA and ARAP terms it balances)."""
    grad_clip: float | None = None
    """Clip the gradient norm of each optimiser (``None``: no clipping)."""
    edge_start: float = 1.0
    """Anti-aliasing band of the rasterizer (output px) at step 0; widened bands let image gradients
    reach strokes farther away early in optimisation."""
    edge_end: float = 1.0
    """Anti-aliasing band at the last step (linear in between)."""
    checkpoint_every: int = 50
    """Write a checkpoint every N steps (and always at the end)."""
    seed: int = 0
    """Seed of the network initialisation and of every random draw of the run."""

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        checks = [
            (self.steps >= 0, "steps must be >= 0"),
            (self.num_frames >= 2, "frames must be >= 2"),
            (8 <= self.render_size <= 2048, "size must be between 8 and 2048"),
            (self.passes in ("two", "single"), "passes must be 'two' or 'single'"),
            (self.optimizer in ("adam", "tensorwise-adam"), "optimizer must be 'adam' or 'tensorwise-adam'"),
            (self.regularizer_schedule in ("joint", "paper"), "regularizer schedule must be 'joint' or 'paper'"),
            (self.lr_local >= 0 and self.lr_global >= 0, "learning rates must be >= 0"),
            (self.checkpoint_every >= 1, "checkpoint-every must be >= 1"),
            (self.edge_start > 0 and self.edge_end > 0, "edge widths must be > 0"),
            (self.refine_steps >= 0, "refine-steps must be >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)


@dataclass
class RunConfig:
    """Everything a run needs; written as ``config.json`` into every run folder."""

    sketch: str = ""
    """Path of the input SVG."""
    prompt: str = ""
    """Text prompt (empty with target-video guidance)."""
    negative_prompt: str = ""
    target: str | None = None
    """Target animation/video for target-video guidance (instead of the text-to-video prior)."""
    model: str = "ali-vilab/text-to-video-ms-1.7b"
    """Hub id or local folder of the text-to-video model."""
    revision: str | None = None
    offline: bool = False
    """Never contact the hub: use only a local folder or the Hugging Face cache."""
    device: str = "auto"
    dtype: str = "auto"
    canvas_size: int = 256
    """Canvas the sketch is fitted into (losses are expressed in 256-px units whatever this is)."""
    fit: str = "content"
    """How the sketch is placed in the canvas: ``content`` (tight bounds, 5% margin) or ``viewbox``
    (the document's own frame); see :func:`sketchmotion.svg.load_sketch`."""
    max_segment_length: float | None = None
    fps: float = 8.0
    motion_kind: Literal["livesketch", "field"] = "livesketch"
    preset: str = "paper"
    motion: MotionConfig = field(default_factory=MotionConfig)
    losses: LossConfig = field(default_factory=LossConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "RunConfig":
        data = dict(data)
        sub = {
            "motion": MotionConfig,
            "losses": LossConfig,
            "guidance": GuidanceConfig,
            "optim": OptimConfig,
        }
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in sub:
                kwargs[key] = _build(sub[key], value)
            elif key in {f.name for f in dataclasses.fields(cls)}:
                kwargs[key] = value
        return cls(**kwargs)

    def save(self, path: str | Path) -> None:
        from ..io import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "RunConfig":
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, TypeError) as exc:
            raise ConfigError(f"cannot read run config {path}: {exc}") from None


def _build(cls, value: dict[str, Any]):
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, item in value.items():
        if key not in names:
            continue
        if isinstance(item, list):
            item = tuple(item)
        kwargs[key] = item
    return cls(**kwargs)


PRESETS: dict[str, str] = {
    "paper": "full method: LiveSketch SDS + Length-Area + ARAP (paper weights)",
    "livesketch": "LiveSketch baseline: SDS only, no LA, no ARAP",
    "no-la": "ablation: SDS + ARAP, without Length-Area",
    "no-arap": "ablation: SDS + Length-Area, without ARAP",
    "fast": "quick look: full method, 200 steps, single pass per step",
}


def apply_preset(config: RunConfig, preset: str) -> RunConfig:
    """Set the loss weights and schedule of a named preset (see :data:`PRESETS`) on ``config``."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    config.preset = preset
    losses = config.losses
    defaults = LossConfig()
    losses.lambda_length, losses.lambda_area, losses.lambda_arap = (
        defaults.lambda_length,
        defaults.lambda_area,
        defaults.lambda_arap,
    )
    if preset == "livesketch":
        losses.lambda_length = losses.lambda_area = losses.lambda_arap = 0.0
    elif preset == "no-la":
        losses.lambda_length = losses.lambda_area = 0.0
    elif preset == "no-arap":
        losses.lambda_arap = 0.0
    elif preset == "fast":
        config.optim.steps = 200
        config.optim.passes = "single"
    return config


def apply_target_defaults(config: RunConfig) -> RunConfig:
    """Optimiser settings for target-video guidance (a deterministic, exact prior).

    LiveSketch's rates are tuned for noisy SDS gradients: a global-path rate of 1e-4 moves the
    per-frame affine by a fraction of a pixel in a hundred steps. Against a known target the global
    path gets the local path's order of rate, the warm-up is short and one pass per step suffices
    (the two passes only differ by their guidance scale, which a target does not have). Measured
    with ``bench/recovery.py``.
    """
    optim = config.optim
    optim.passes = "single"
    optim.lr_global = 0.01
    optim.lr_delay_steps = 10
    if config.motion_kind == "livesketch":
        optim.optimizer = "tensorwise-adam"
        optim.lr_local = 0.01
    return config
