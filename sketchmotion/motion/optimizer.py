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


class PathOptimizers:
    """Adam for the local path (with the shared backbone) and Adam for the global path.

    Args:
        model: the motion model.
        lr_local, lr_global: base learning rates (LiveSketch: 0.005 and 1e-4).
        betas, eps: Adam settings shared by both (LiveSketch: (0.9, 0.9), 1e-6).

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
    ) -> None:
        self.local = torch.optim.Adam(model.local_parameters(), lr=lr_local, betas=betas, eps=eps)
        self.global_ = torch.optim.Adam(model.global_parameters(), lr=lr_global, betas=betas, eps=eps)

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
