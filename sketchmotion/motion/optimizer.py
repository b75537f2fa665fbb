"""One Adam optimiser per motion path, zeroed together.

LiveSketch steps the local and the global path with separate optimisers (different learning
rates, and a local and a global guidance pass per step) but only ever zeroes the local one, so the
global path's gradient keeps accumulating over passes and steps. :class:`PathOptimizers` keeps the
two optimisers and always zeroes both.
"""

from __future__ import annotations

from typing import Any

import torch

from .base import MotionModel


def _groups(params: list[torch.nn.Parameter], lr: float, scales: dict[int, float]) -> list[dict]:
    """Param groups of one path: the unscaled parameters, then one group per distinct scale."""
    by_scale: dict[float, list[torch.nn.Parameter]] = {}
    for param in params:
        by_scale.setdefault(scales.get(id(param), 1.0), []).append(param)
    ordered = sorted(by_scale.items(), key=lambda item: item[0] != 1.0)
    return [{"params": group, "lr": lr * scale, "lr_scale": scale} for scale, group in ordered]


class PathOptimizers:
    """Adam for the local path (with the shared backbone) and Adam for the global path.

    Args:
        model: the motion model.
        lr_local, lr_global: base learning rates (LiveSketch: 0.005 and 1e-4).
        betas, eps: Adam settings shared by both (LiveSketch: (0.9, 0.9), 1e-6).
        flat_lr_scaling: multiply the learning rate of the network's flat layers by
            :meth:`~sketchmotion.motion.MotionModel.lr_scales` (``hidden / fan_in``); off in LiveSketch.

    Every param group carries ``"lr_scale"``; :meth:`set_lr` sets ``lr = base · lr_scale`` per group.

    Use: ``opt.zero_grad()`` before every backward pass, then ``opt.step()`` (both paths),
    ``opt.step(global_=False)`` (local pass) or ``opt.step(local=False)`` (global pass).
    """

    def __init__(
        self,
        model: MotionModel,
        lr_local: float = 0.005,
        lr_global: float = 1e-4,
        betas: tuple[float, float] = (0.9, 0.9),
        eps: float = 1e-6,
        flat_lr_scaling: bool = False,
    ) -> None:
        scales = model.lr_scales() if flat_lr_scaling else {}
        self.local = torch.optim.Adam(_groups(model.local_parameters(), lr_local, scales), betas=betas, eps=eps)
        self.global_ = torch.optim.Adam(_groups(model.global_parameters(), lr_global, scales), betas=betas, eps=eps)

    def set_lr(self, lr_local: float, lr_global: float) -> None:
        """Set the base learning rate of each path (each group gets ``base · lr_scale``)."""
        for optimizer, lr in ((self.local, lr_local), (self.global_, lr_global)):
            for group in optimizer.param_groups:
                group["lr"] = lr * group.get("lr_scale", 1.0)

    @property
    def optimizers(self) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        """``(local, global)`` for schedulers or gradient clipping."""
        return self.local, self.global_

    def zero_grad(self) -> None:
        """Clear the gradients of BOTH paths (set to None)."""
        self.local.zero_grad(set_to_none=True)
        self.global_.zero_grad(set_to_none=True)

    def step(self, *, local: bool = True, global_: bool = True) -> None:
        """Update the chosen paths from their current gradients."""
        if local:
            self.local.step()
        if global_:
            self.global_.step()

    def state_dict(self) -> dict[str, Any]:
        return {"local": self.local.state_dict(), "global": self.global_.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.local.load_state_dict(state["local"])
        self.global_.load_state_dict(state["global"])
