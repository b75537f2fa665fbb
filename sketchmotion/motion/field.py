"""A scalable motion field: the same local/global split, with a parameter count independent of P and F.

LiveSketch flattens all F·P point features into one Linear layer per path, so its size grows as
``2·F·P·H²``. Here every layer is shared across points and frames:

* **shared backbone** (local group): a point encoder on Fourier features of the centred rest
  position ``(x, y)`` (scaled to about [−1, 1]) and a frame encoder on Fourier features of the
  normalised time ``t = f / (F − 1)``, each Linear → LayerNorm → LeakyReLU → Linear (→ H); a sketch
  context = [mean, max] over points of the point embeddings (2H);
* **local head**: ``A·point + B·frame + C·context`` (a Linear on their concatenation, computed
  without materialising it), then ``field_layers`` × [LayerNorm, LeakyReLU, Linear(H→H)] and
  LayerNorm, LeakyReLU, Linear(H→2) per (frame, point): offsets in px of the 256-px canvas;
* **global head**: ``D·frame + E·context`` per frame through the same kind of MLP to 7 numbers:
  translation (2), rotation (1), shear (2), scale (2), weighted as LiveSketch's
  (``MotionConfig.*_weight``) and composed into ``M = R H S`` about the centre of mass.

Parameters: 221,961 at the defaults (H = 128) whatever the sketch and frame count. The heads' last
layers start at ``output_init_gain`` × their default initialisation, so the first output is within
~0.1 px of the rest pose while every layer already receives gradient.

Looping (``periodic=True``, ``--loop``): the frame encoder reads the phase ``φ = 2π f / F`` as
``[sin(2^k φ), cos(2^k φ)]_{k < field_frame_frequencies}`` (:func:`periodic_features`; 1, 2, 4, 8
cycles per clip), so frame ``F`` would have frame 0's features and the last frame sits beside the
first, and both heads' per-frame outputs pass through the periodic projection
(:meth:`MotionModel._looped`). The frame encoder then has one input fewer (the linear ``t``).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ..errors import ConfigError
from ..geometry.affine import compose_affine
from ..svg.sketch import Sketch
from .base import MotionModel, MotionOutput, retarget_linear, seeded
from .config import MotionConfig


def fourier_features(values: torch.Tensor, octaves: int) -> torch.Tensor:
    """``[x, sin(π 2^k x), cos(π 2^k x)]_{k < octaves}``. ``values: (..., D)`` -> ``(..., D (1 + 2·octaves))``."""
    if octaves == 0:
        return values
    freqs = math.pi * (2.0 ** torch.arange(octaves, dtype=values.dtype, device=values.device))
    angles = (values[..., :, None] * freqs).flatten(-2)  # (..., D·octaves)
    return torch.cat([values, torch.sin(angles), torch.cos(angles)], dim=-1)


def periodic_features(phase: torch.Tensor, octaves: int) -> torch.Tensor:
    """``[sin(2^k φ), cos(2^k φ)]_{k < max(octaves, 1)}`` of a phase in radians: ``(..., 1)`` -> ``(..., 2·max(octaves, 1))``;
    the same at ``φ`` and ``φ + 2π``."""
    orders = 2.0 ** torch.arange(max(octaves, 1), dtype=phase.dtype, device=phase.device)
    angles = phase * orders  # (..., octaves)
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


def frame_feature_count(octaves: int, periodic: bool = False) -> int:
    """Inputs of the frame encoder: ``1 + 2·octaves`` (time ``t``), ``2·max(octaves, 1)`` (phase, periodic)."""
    return 2 * max(octaves, 1) if periodic else 1 + 2 * octaves


def _mlp_tail(hidden: int, layers: int, out: int) -> nn.Sequential:
    modules: list[nn.Module] = []
    for _ in range(layers):
        modules += [nn.LayerNorm(hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden)]
    modules += [nn.LayerNorm(hidden), nn.LeakyReLU(), nn.Linear(hidden, out)]
    return nn.Sequential(*modules)


class MotionField(MotionModel):
    """Per-point MLP motion field with a pooled sketch context (see module docstring)."""

    kind = "field"

    def __init__(self, sketch: Sketch, num_frames: int, config: MotionConfig | None = None, periodic: bool = False) -> None:
        config = config or MotionConfig()
        super().__init__(sketch, num_frames, config, periodic)
        hidden = config.hidden
        point_dim = 2 * (1 + 2 * config.field_point_frequencies)
        frame_dim = frame_feature_count(config.field_frame_frequencies, self.periodic)
        count = self.count_parameters(hidden, config.field_point_frequencies, config.field_frame_frequencies, config.field_layers,
                                      self.num_objects, self.periodic)
        if config.max_parameters is not None and count > config.max_parameters:
            raise ConfigError(f"the field network would have {count:,} parameters (limit {config.max_parameters:,})")
        frames = torch.arange(self.num_frames, dtype=torch.float32)
        if self.periodic:  # the phase 2π f / F
            self.register_buffer("frame_time", (frames * (2 * math.pi / self.num_frames))[:, None], persistent=False)
        else:
            self.register_buffer("frame_time", (frames / max(self.num_frames - 1, 1))[:, None], persistent=False)
        with seeded(config.seed):
            self.point_encoder = nn.Sequential(nn.Linear(point_dim, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden))
            self.frame_encoder = nn.Sequential(nn.Linear(frame_dim, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden))
            self.local_point = nn.Linear(hidden, hidden)
            self.local_frame = nn.Linear(hidden, hidden, bias=False)
            self.local_context = nn.Linear(2 * hidden, hidden, bias=False)
            self.local_tail = _mlp_tail(hidden, config.field_layers, 2)
            self.global_frame = nn.Linear(hidden, hidden)
            self.global_context = nn.Linear(2 * hidden, hidden, bias=False)
            self.global_tail = _mlp_tail(hidden, config.field_layers, 7 * self.num_objects)  # an affine per object
        with torch.no_grad():
            for layer in (self.local_tail[-1], self.global_tail[-1]):
                layer.weight.mul_(config.output_init_gain)
                layer.bias.mul_(config.output_init_gain)
        self.local_modules.extend([self.point_encoder, self.frame_encoder, self.local_point, self.local_frame, self.local_context, self.local_tail])
        self.global_modules.extend([self.global_frame, self.global_context, self.global_tail])

    @staticmethod
    def count_parameters(hidden: int = 128, point_frequencies: int = 6, frame_frequencies: int = 4, layers: int = 2,
                         num_objects: int = 1, periodic: bool = False) -> int:
        """Parameters of the field network (independent of the sketch's points and the frame count;
        the last global layer has one affine per object; ``periodic``: the looping network's)."""
        h = hidden
        point_dim, frame_dim = 2 * (1 + 2 * point_frequencies), frame_feature_count(frame_frequencies, periodic)
        encoders = (point_dim * h + h + 2 * h + h * h + h) + (frame_dim * h + h + 2 * h + h * h + h)
        tail = layers * (2 * h + h * h + h) + 2 * h
        local = (h * h + h) + h * h + 2 * h * h + tail + (2 * h + 2)
        global_ = (h * h + h) + 2 * h * h + tail + 7 * num_objects * (h + 1)
        return encoders + local + global_

    @torch.no_grad()
    def set_global_motion(self, angle: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, centre: torch.Tensor) -> None:
        """Start the global path at a similarity per frame (see :meth:`MotionModel.set_global_motion`):
        the last layer of the global tail, fed each frame's hidden features, is retargeted (F ≤ hidden
        frames are met exactly; a periodic model then starts at their periodic projection)."""
        raw = self.similarity_raw(angle, scale, shift, centre)
        _, frame_emb, context = self._embeddings()
        hidden = self.global_tail[:-1](self.global_frame(frame_emb) + self.global_context(context))  # (F, H)
        objects = self.num_objects
        packed = torch.cat([raw["translation"], raw["rotation"][..., None], raw["shear"], raw["scale"]], dim=-1)  # (F, O, 7)
        retarget_linear(self.global_tail[-1], hidden, packed.reshape(self.num_frames, objects * 7))

    def _embeddings(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(point_emb (P, H), frame_emb (F, H), context (2H,))`` shared by both paths."""
        cfg = self.config
        # centred rest positions in units of half the 256-px canvas: about [-1, 1]
        position = (self.rest - self.centre) / (self.unit * 128.0)
        point_emb = self.point_encoder(fourier_features(position, cfg.field_point_frequencies))  # (P, H)
        features = periodic_features if self.periodic else fourier_features
        frame_emb = self.frame_encoder(features(self.frame_time, cfg.field_frame_frequencies))  # (F, H)
        return point_emb, frame_emb, torch.cat([point_emb.mean(0), point_emb.amax(0)])

    def forward(self) -> MotionOutput:
        """Every frame's control points (see :class:`MotionOutput`); differentiable w.r.t. all parameters."""
        cfg = self.config
        point_emb, frame_emb, context = self._embeddings()
        local_hidden = self.local_point(point_emb)[None] + self.local_frame(frame_emb)[:, None] + self.local_context(context)
        local = self._looped(self.local_tail(local_hidden))  # (F, P, 2), px of the 256-px canvas

        raw = self.global_tail(self.global_frame(frame_emb) + self.global_context(context))
        raw = self._looped(raw.view(self.num_frames, self.num_objects, 7))  # (F, O, 7)
        translation = raw[..., 0:2] * (cfg.translation_weight * self.unit)
        rotation = raw[..., 2] * cfg.rotation_weight
        shear = raw[..., 3:5] * cfg.shear_weight
        scale = 1.0 + raw[..., 5:7] * cfg.scale_weight
        return self._output(local, compose_affine(scale, shear, rotation, translation))
