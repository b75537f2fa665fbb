"""The motion-model interface: a module whose ``forward()`` returns every frame's control points."""

from __future__ import annotations

import abc
import contextlib
from dataclasses import dataclass
from typing import Iterator

import torch
from torch import nn

from ..conventions import REFERENCE_CANVAS
from ..errors import ConfigError
from ..geometry.affine import apply_affine, rotation_matrices
from ..geometry.timing import periodic_projection
from ..svg.sketch import Sketch
from .config import MotionConfig


LOOP_MIN_FRAMES = 3
"""Fewest frames of a periodic motion: with two, a loop has no smooth harmonic (only ``(−1)^f``)."""


@dataclass
class MotionOutput:
    """What a motion model produces (all differentiable w.r.t. the model's parameters).

    Attributes:
        points: ``(F, P, 2)`` canvas px, ``global_points + local_offsets``.
        local_offsets: ``(F, P, 2)`` canvas px, the local path's per-point per-frame offsets.
        global_points: ``(F, P, 2)`` canvas px, the rest pose moved by the frame's affine(s) only.
        affine: ``(F, 2, 3)`` ``[M | t]`` about the sketch's centre of mass ``c = sketch.points.mean(0)``:
            ``global_points[f] = c + (rest − c) @ M_fᵀ + t_f`` (``M`` dimensionless, ``t`` canvas px);
            see :func:`sketchmotion.geometry.affine.apply_affine`. None when the sketch has several
            objects (each has its own: ``object_affines``).
        object_affines: ``(F, O, 2, 3)`` the global affine of each of the sketch's ``O`` objects
            (:attr:`Sketch.objects`) about the object's own centre of mass
            (:attr:`MotionModel.object_centres`); with one object ``object_affines[:, 0] == affine``.
    """

    points: torch.Tensor
    local_offsets: torch.Tensor
    global_points: torch.Tensor
    affine: torch.Tensor | None
    object_affines: torch.Tensor | None = None


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Run a block with the CPU RNG seeded, restoring the caller's RNG state afterwards."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


@torch.no_grad()
def retarget_linear(layer: nn.Linear, inputs: torch.Tensor, targets: torch.Tensor) -> None:
    """Change ``layer`` (in place) by the least-norm ``(ΔW, Δb)`` so that ``layer(inputs) = targets``.

    ``inputs``: ``(N, in)``; ``targets``: ``(N, out)``. With the inputs augmented by a column of
    ones, ``[ΔW | Δb] = Rᵀ pinv([X | 1])ᵀ`` for the residual ``R = targets − layer(inputs)``: exact when the
    ``N`` augmented inputs are linearly independent (N ≤ in + 1), the least-squares fit otherwise.
    """
    augmented = torch.cat([inputs, torch.ones_like(inputs[:, :1])], dim=1).double()
    residual = (targets.to(inputs) - layer(inputs)).double()
    change = residual.T @ torch.linalg.pinv(augmented).T  # (out, in + 1)
    layer.weight.add_(change[:, :-1].to(layer.weight))
    layer.bias.add_(change[:, -1].to(layer.bias))


def _affine_basis(rest: torch.Tensor, point_object: torch.Tensor, num_objects: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(design (P, 3·O), solve (3·O, P))`` of each object's affine offsets over its rest points
    ``rest (P, 2)`` px: object ``o``'s columns are ``A_o = [1, x, y]`` of its points (centred and
    scaled for conditioning) and its rows of ``solve`` are ``A_o⁺``, so that for offsets ``δ (P, 2)``
    ``design @ (solve @ δ)`` is their least-squares affine part per object (O(P) per frame)."""
    count, objects = rest.shape[0], max(int(num_objects), 1)
    if rest.is_meta:  # the cost estimate builds networks on the meta device
        return (torch.empty(count, 3 * objects, dtype=rest.dtype, device="meta"),
                torch.empty(3 * objects, count, dtype=rest.dtype, device="meta"))
    design = torch.zeros(count, 3 * objects, dtype=torch.float64, device=rest.device)
    solve = torch.zeros(3 * objects, count, dtype=torch.float64, device=rest.device)
    for obj in range(objects):
        index = torch.nonzero(point_object == obj).flatten()
        if index.numel() == 0:
            continue
        pts = rest[index].double()
        pts = (pts - pts.mean(0)) / pts.std().clamp(min=1e-6)
        block = torch.cat([torch.ones(len(index), 1, dtype=torch.float64, device=rest.device), pts], dim=1)  # (n, 3)
        design[index, 3 * obj:3 * obj + 3] = block
        solve[3 * obj:3 * obj + 3, index] = torch.linalg.pinv(block)
    return design.to(rest.dtype), solve.to(rest.dtype)


class MotionModel(nn.Module, abc.ABC):
    """Base of the motion networks: rest pose, centre, units, parameter groups.

    Subclasses build ``self.local_modules`` and ``self.global_modules`` (``nn.ModuleList``; the
    shared backbone is part of the local group, as the global path's parameters are only the
    global heads) and implement :meth:`forward`.

    Device and dtype: parameters and buffers are float32 on the CPU after construction;
    ``model.to(device, dtype)`` moves everything (outputs follow). Units: networks work in px of
    the 256-px reference canvas; ``self.unit = canvas_size / 256`` converts their offsets to canvas px.

    ``periodic`` (``--loop``): the motion repeats every ``F`` frames. Each network reads time as
    the phase ``2π f / F`` where it reads time at all, and passes its per-frame outputs (local
    offsets, raw global-head values) through :meth:`_looped`: the nearest trigonometric polynomial
    of degree ``config.loop_harmonics`` in the phase. Frame ``F`` would then be frame 0, and the
    step from the last frame to the first is built like every other step. Frame 0 is not pinned
    (neither network pins it): it starts within ~0.1 px of the rest pose, as without ``periodic``.
    """

    kind: str = ""

    def __init__(self, sketch: Sketch, num_frames: int, config: MotionConfig, periodic: bool = False) -> None:
        super().__init__()
        self.sketch = sketch
        self.num_frames = int(num_frames)
        self.periodic = bool(periodic)
        if self.periodic:
            if self.num_frames < LOOP_MIN_FRAMES:
                raise ConfigError(f"a looping motion needs at least {LOOP_MIN_FRAMES} frames, got {self.num_frames}")
            self.register_buffer("loop_projection", periodic_projection(self.num_frames, config.loop_harmonics).float(), persistent=False)
        self.num_points = sketch.num_points
        self.config = config
        self.unit = sketch.canvas_size / REFERENCE_CANVAS
        rest = sketch.points.clone()
        self.register_buffer("rest", rest, persistent=False)
        self.register_buffer("centre", rest.mean(0), persistent=False)
        # one global path per object (the local path is shared); one object = LiveSketch's network
        self.num_objects = int(sketch.num_objects)
        point_object = sketch.point_object.clone().long()
        self.register_buffer("point_object", point_object, persistent=False)
        counts = torch.bincount(point_object, minlength=self.num_objects).clamp(min=1).to(rest.dtype)
        centres = torch.zeros(self.num_objects, 2, dtype=rest.dtype, device=rest.device).index_add_(0, point_object, rest) / counts[:, None]
        self.register_buffer("object_centres", centres, persistent=False)
        if config.local_space == "nonaffine":
            design, solve = _affine_basis(rest, point_object, self.num_objects)
            self.register_buffer("affine_design", design, persistent=False)
            self.register_buffer("affine_solve", solve, persistent=False)
        self.local_modules = nn.ModuleList()
        self.global_modules = nn.ModuleList()

    @abc.abstractmethod
    def forward(self) -> MotionOutput:
        """The control points of every frame; each network defines how (abstract: not instantiable)."""

    def _output(self, local_ref: torch.Tensor, affines: torch.Tensor) -> MotionOutput:
        """Assemble the output from local offsets in reference px ``(F, P, 2)`` and the objects'
        ``affines (F, O, 2, 3)`` in canvas px (each about its object's centre)."""
        if self.config.local_space == "nonaffine":  # less each frame's least-squares affine part per object
            coefficients = torch.einsum("kp,fpc->fkc", self.affine_solve.to(local_ref), local_ref)  # (F, 3·O, 2)
            local_ref = local_ref - torch.einsum("pk,fkc->fpc", self.affine_design.to(local_ref), coefficients)
        local_offsets = local_ref * self.unit
        if self.num_objects == 1:
            affine = affines[:, 0]
            global_points = apply_affine(self.rest, affine, self.centre)
            return MotionOutput(global_points + local_offsets, local_offsets, global_points, affine, affines)
        per_point = affines[:, self.point_object]  # (F, P, 2, 3): every point moves with its object
        centres = self.object_centres[self.point_object]  # (P, 2)
        rel = self.rest - centres
        global_points = centres + torch.einsum("fpij,pj->fpi", per_point[..., :2], rel) + per_point[..., 2]
        return MotionOutput(global_points + local_offsets, local_offsets, global_points, None, affines)

    def _looped(self, values: torch.Tensor) -> torch.Tensor:
        """``values: (F, ...)`` per-frame outputs, projected onto the periodic motions when the model
        is periodic (:func:`~sketchmotion.geometry.timing.periodic_projection`); unchanged otherwise."""
        if not self.periodic:
            return values
        flat = values.reshape(self.num_frames, -1)
        return (self.loop_projection.to(flat) @ flat).view_as(values)

    def similarity_raw(self, angle: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, centre: torch.Tensor) -> dict[str, torch.Tensor]:
        """The raw global-head outputs whose affines are the given whole-drawing similarities.

        Args:
            angle: ``(F,)`` radians (+ = clockwise on screen); scale: ``(F,)``; shift: ``(F, 2)`` canvas px;
            centre: ``(2,)`` canvas px: ``x′ = c + s R(θ)(x − c) + t`` for every point of every object.

        Returns:
            ``{"translation": (F, O, 2), "rotation": (F, O), "shear": (F, O, 2), "scale": (F, O, 2)}``,
            the head outputs before the config's weights (``t = raw · translation_weight · unit``,
            ``θ = raw · rotation_weight``, ``sh = raw · shear_weight``, ``s = 1 + raw · scale_weight``).
            Each object's affine acts about its own centre ``c_o``, so its shift is
            ``t + (I − s R)(c − c_o)``. A component whose weight is 0 cannot move: its raw value is 0.
        """
        cfg = self.config
        dtype, device = self.rest.dtype, self.rest.device
        angle, scale = angle.to(device, dtype), scale.to(device, dtype)
        shift, centre = shift.to(device, dtype), centre.to(device, dtype)
        linear = rotation_matrices(angle) * scale[:, None, None]  # (F, 2, 2)
        offset = centre - self.object_centres  # (O, 2)
        moved = offset[None] - torch.einsum("fij,oj->foi", linear, offset)  # (F, O, 2): (I − sR)(c − c_o)
        translation = shift[:, None, :] + moved

        def raw(value: torch.Tensor, weight: float) -> torch.Tensor:
            return value / weight if weight != 0 else torch.zeros_like(value)

        objects = self.num_objects
        return {
            "translation": raw(translation, cfg.translation_weight * self.unit),
            "rotation": raw(angle[:, None].expand(-1, objects), cfg.rotation_weight),
            "shear": torch.zeros(self.num_frames, objects, 2, dtype=dtype, device=device),
            "scale": raw((scale - 1.0)[:, None, None].expand(-1, objects, 2), cfg.scale_weight),
        }

    @abc.abstractmethod
    def set_global_motion(self, angle: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, centre: torch.Tensor) -> None:
        """Start the global path at a whole-drawing similarity per frame (:meth:`similarity_raw`'s arguments).

        Each network retargets the last layer of its global heads by the least change of weights and
        bias that makes its outputs the raw values of :meth:`similarity_raw` (:func:`retarget_linear`);
        everything before that layer and the whole local path are untouched, so the network goes on
        learning from there. ``model().affine`` then equals the similarity up to rounding. Abstract:
        every network defines it for its own heads (as it defines :meth:`forward`).
        """

    def centred_input(self) -> torch.Tensor:
        """``(P, 2)`` network input: rest points minus the centre, in 256-px units (or / canvas, see config)."""
        rel = (self.rest - self.centre) / self.unit
        if self.config.input_normalisation == "canvas":
            rel = rel / REFERENCE_CANVAS
        return rel

    # ------------------------------------------------------------------ parameters
    def local_parameters(self) -> list[nn.Parameter]:
        """Parameters of the local path and the shared backbone (disjoint from :meth:`global_parameters`)."""
        return list(self.local_modules.parameters())

    def global_parameters(self) -> list[nn.Parameter]:
        """Parameters of the global path (the per-frame affine heads) only."""
        return list(self.global_modules.parameters())

    def parameter_groups(self, lr_local: float, lr_global: float) -> list[dict]:
        """Optimiser groups ``[{"name": "local", ...}, {"name": "global", ...}]`` with their learning rates.

        Pass both to ONE optimiser (``zero_grad`` then clears both paths), or build one optimiser
        per path with :class:`~sketchmotion.motion.PathOptimizers` — whichever is used, both paths'
        gradients must be zeroed before every backward pass (LiveSketch never zeroes its global one).
        """
        return [
            {"params": self.local_parameters(), "lr": lr_local, "name": "local"},
            {"params": self.global_parameters(), "lr": lr_global, "name": "global"},
        ]

    @property
    def num_parameters(self) -> int:
        """Trainable parameter count (local + global)."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def extra_repr(self) -> str:
        loop = ", periodic" if self.periodic else ""
        return f"kind={self.kind}, frames={self.num_frames}{loop}, points={self.num_points}, parameters={self.num_parameters:,}"
