"""LiveSketch's motion network, re-implemented layer for layer (minus two defects of the reference).

Architecture (Gal et al., "Breathing Life Into Sketches Using Text-to-Video Priors", their
``PointMLP``), with ``H = hidden`` (128), ``P`` control points, ``F`` frames, ``N = F·P``:

* input: the rest control points relative to the centre of mass, copied for every frame;
* shared projection ``g_shared``: Linear(2→H), LayerNorm, LeakyReLU, Linear(H→H), plus the
  sinusoidal positional encoding of the flat (frame, point) index ``f·P + p``;
* **local path**: Flatten (N·H) → Linear(N·H→H), LayerNorm, LeakyReLU → 2 × [Linear(H→H),
  LayerNorm, LeakyReLU] → Linear(H→2N): per-point per-frame offsets;
* **global path**: Flatten → Linear(N·H→H), LN, LeakyReLU, Linear(H→H), LN, LeakyReLU, then four
  heads: translation (3 × [Linear, LN, LeakyReLU] + Linear(H→2F)), rotation (Linear, LN,
  LeakyReLU, Linear(H→F)), shear and scale (same, → 2F each). Per frame
  ``M = R(θ) [[1, sh_y], [sh_x, 1]] diag(s_x, s_y)`` with ``θ = 0.01·rot``, ``sh = 0.1·shear``,
  ``s = 1 + 0.05·scale``, ``t = 1·translation`` px, applied about the centre of mass.

Output ``points = centre + M (rest − centre) + t + local``. A sketch of several objects
(:attr:`Sketch.objects`) gets one affine per frame AND object from the same heads (their last
layers are ``O`` times wider), each about its object's centre; one object is exactly the above.

The two flat Linear layers hold ``2·N·H·H`` weights: 50.9 M parameters for a 16-stroke sketch
(P = 64) at 24 frames, 397 M at P = 500 (:meth:`LiveSketchMotion.count_parameters` counts without
building). Use the ``field`` network for large sketches.

Differences from the reference code, on purpose:

* the scale is read from the **scale** head (the reference reads it from the shear head, so its
  scale head is dead and scale always equals 1 + 0.05/0.1 × shear);
* the unused ``nn.Embedding`` of the reference (its output is discarded by the positional
  encoder) is left out, so every parameter receives gradient;
* the last layer of the local path and of each global head starts at ``output_init_gain`` (0.01)
  × PyTorch's default initialisation, so the first output is within ~0.1 px of the rest pose (the
  reference's default initialisation puts it up to ~12 px off, mostly by shear); gain 1 restores it;
* dropout on the positional encoding defaults to 0 (the reference trains with 0.1), see
  :attr:`MotionConfig.positional_dropout`;
* the shared projection belongs to the local parameter group only (the reference gives it to both
  optimisers); and the training loop must zero both groups every pass (the reference never zeroes
  the global one) — :class:`~sketchmotion.motion.PathOptimizers` does.

Looping (``periodic=True``, ``--loop``): every output has one slot per frame, so no input feature
can tie frame ``F`` to frame 0; instead the local offsets and each head's per-frame values pass
through the periodic projection (:meth:`MotionModel._looped`), a fixed ``(F, F)`` matrix. The
layers, their sizes and their initialisation are those of the unlooped network.

"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from ..errors import ConfigError
from ..geometry.affine import compose_affine
from ..svg.sketch import Sketch
from .base import MotionModel, MotionOutput, retarget_linear, seeded
from .config import MotionConfig


def sinusoidal_encoding(length: int, dim: int, base: float = 10000.0) -> torch.Tensor:
    """Transformer positional encoding: ``(length, dim)``, even columns sin, odd columns cos."""
    position = torch.arange(length, dtype=torch.float64)[:, None]
    inv_freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float64) * (-math.log(base) / dim))
    encoding = torch.zeros(length, dim, dtype=torch.float64)
    encoding[:, 0::2] = torch.sin(position * inv_freq)
    encoding[:, 1::2] = torch.cos(position * inv_freq)
    return encoding.float()


def _block(dim_in: int, dim_out: int) -> list[nn.Module]:
    return [nn.Linear(dim_in, dim_out), nn.LayerNorm(dim_out), nn.LeakyReLU()]


class LiveSketchMotion(MotionModel):
    """LiveSketch's local + global motion MLP for one sketch and frame count (see module docstring)."""

    kind = "livesketch"

    def __init__(self, sketch: Sketch, num_frames: int, config: MotionConfig | None = None, periodic: bool = False) -> None:
        config = config or MotionConfig()
        super().__init__(sketch, num_frames, config, periodic)
        hidden, frames, points = config.hidden, self.num_frames, self.num_points
        flat = frames * points * hidden
        count = self.count_parameters(points, frames, hidden, self.num_objects)
        if config.max_parameters is not None and count > config.max_parameters:
            raise ConfigError(
                f"the LiveSketch network would have {count:,} parameters for {points} points x {frames} frames "
                f"(limit {config.max_parameters:,}); use the 'field' motion network for large sketches"
            )
        self.register_buffer(
            "positional", sinusoidal_encoding(frames * points, hidden, config.positional_encoding_base), persistent=False
        )
        with seeded(config.seed):
            self.project_points = nn.Sequential(nn.Linear(2, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden))
            self.local_in = nn.Sequential(*_block(flat, hidden))
            self.local_body = nn.Sequential(*_block(hidden, hidden), *_block(hidden, hidden))
            self.local_out = nn.Linear(hidden, frames * points * 2)
            self.global_shared = nn.Sequential(*_block(flat, hidden), *_block(hidden, hidden))
            per_frame = frames * self.num_objects  # one affine per frame and object
            self.translation_head = nn.Sequential(*_block(hidden, hidden), *_block(hidden, hidden), *_block(hidden, hidden), nn.Linear(hidden, per_frame * 2))
            self.rotation_head = nn.Sequential(*_block(hidden, hidden), nn.Linear(hidden, per_frame))
            self.shear_head = nn.Sequential(*_block(hidden, hidden), nn.Linear(hidden, per_frame * 2))
            self.scale_head = nn.Sequential(*_block(hidden, hidden), nn.Linear(hidden, per_frame * 2))
        gain = config.output_init_gain
        if gain != 1.0:
            with torch.no_grad():
                for layer in (self.local_out, self.translation_head[-1], self.rotation_head[-1], self.shear_head[-1], self.scale_head[-1]):
                    layer.weight.mul_(gain)
                    layer.bias.mul_(gain)
        self.local_modules.extend([self.project_points, self.local_in, self.local_body, self.local_out])
        self.global_modules.extend([self.global_shared, self.translation_head, self.rotation_head, self.shear_head, self.scale_head])

    @staticmethod
    def count_parameters(num_points: int, num_frames: int, hidden: int = 128, num_objects: int = 1) -> int:
        """Parameters of the network for ``num_points`` × ``num_frames`` (× ``num_objects`` global affines) without building it."""
        h, n, f = hidden, num_points * num_frames, num_frames * num_objects
        block = h * h + h + 2 * h  # Linear(H, H) + LayerNorm(H)
        shared = (2 * h + h) + 2 * h + (h * h + h)
        local = (n * h * h + h + 2 * h) + 2 * block + (h * 2 * n + 2 * n)
        global_ = (n * h * h + h + 2 * h) + block
        heads = (3 * block + h * 2 * f + 2 * f) + (block + h * f + f) + 2 * (block + h * 2 * f + 2 * f)
        return shared + local + global_ + heads

    def features(self) -> torch.Tensor:
        """``(1, F·P·H)`` the flattened shared features (projection + positional encoding)."""
        frames, points, hidden = self.num_frames, self.num_points, self.config.hidden
        positional = self.positional
        if self.config.positional_dropout > 0 and self.training:
            positional = F.dropout(positional, self.config.positional_dropout, training=True)
        projected = self.project_points(self.centred_input())  # (P, H), the same for every frame
        return (projected[None] + positional.view(frames, points, hidden)).reshape(1, -1)

    @torch.no_grad()
    def set_global_motion(self, angle: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, centre: torch.Tensor) -> None:
        """Start the global path at a similarity per frame (see :meth:`MotionModel.set_global_motion`):
        each head's last layer, fed its own hidden features, is retargeted to the raw outputs (a
        periodic model then starts at their periodic projection)."""
        raw = self.similarity_raw(angle, scale, shift, centre)
        shared = self.global_shared(self.features())  # (1, H)
        for head, name in ((self.translation_head, "translation"), (self.rotation_head, "rotation"),
                           (self.shear_head, "shear"), (self.scale_head, "scale")):
            retarget_linear(head[-1], head[:-1](shared), raw[name].reshape(1, -1))

    def forward(self) -> MotionOutput:
        """Every frame's control points (see :class:`MotionOutput`); differentiable w.r.t. all parameters."""
        frames, points, cfg = self.num_frames, self.num_points, self.config
        flat = self.features()
        local = self._looped(self.local_out(self.local_body(self.local_in(flat))).view(frames, points, 2))
        shared = self.global_shared(flat)
        objects = self.num_objects
        translation = self._looped(self.translation_head(shared).view(frames, objects, 2)) * (cfg.translation_weight * self.unit)
        rotation = self._looped(self.rotation_head(shared).view(frames, objects)) * cfg.rotation_weight
        shear = self._looped(self.shear_head(shared).view(frames, objects, 2)) * cfg.shear_weight
        scale = 1.0 + self._looped(self.scale_head(shared).view(frames, objects, 2)) * cfg.scale_weight
        affine = compose_affine(scale, shear, rotation, translation)
        return self._output(local, affine)
