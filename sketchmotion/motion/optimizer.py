"""One optimiser per motion path, zeroed together; and a tensor-wise Adam.

LiveSketch steps the local and the global path with separate optimisers (different learning
rates, and a local and a global guidance pass per step) but only ever zeroes the local one, so the
global path's gradient keeps accumulating over passes and steps. :class:`PathOptimizers` keeps the
two optimisers and always zeroes both.

Adam divides every element's gradient by its own running RMS, so each weight moves by about ``lr``
per step whatever the size of its gradient. The LiveSketch network decodes one code into every
offset through a last layer with one row per output coordinate: under Adam every output therefore
moves at about the same speed, and a weak pull (a still stroke drawn toward a neighbour's ink) is
followed as fast as the strong one that should win. :class:`TensorwiseAdam` keeps ONE second
moment per parameter tensor, so the gradients inside a tensor keep their relative sizes (the rule
Adam-mini, Zhang et al. 2024, applies to its default blocks; per-row blocks would normalise each
output coordinate separately again).
"""

from __future__ import annotations

from typing import Any

import torch

from .base import MotionModel


class TensorwiseAdam(torch.optim.Optimizer):
    """Adam with one second-moment estimate per parameter tensor.

    ``m ← β₁ m + (1 − β₁) g``; ``v ← β₂ v + (1 − β₂) mean(g²)`` (one number per tensor);
    ``p ← p − lr · m̂ / (√v̂ + eps)`` with Adam's bias corrections ``m̂ = m / (1 − β₁ᵗ)``,
    ``v̂ = v / (1 − β₂ᵗ)``. A tensor whose elements all have gradients of one size steps exactly as
    under Adam; elements with smaller gradients step proportionally less. Three passes over each
    tensor per step (0.048 s for the LiveSketch network's 27-M-weight input layer on one CPU
    thread, against 0.17 s for the plain elementwise form).

    Args:
        params: parameters or param groups.
        lr: learning rate.
        betas: ``(β₁, β₂)``.
        eps: added to ``√v̂``.
    """

    def __init__(self, params, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        if not (lr >= 0 and eps >= 0 and len(betas) == 2 and all(0.0 <= beta < 1.0 for beta in betas)):
            raise ValueError(f"invalid TensorwiseAdam settings: lr={lr}, betas={betas}, eps={eps}")
        super().__init__(params, {"lr": lr, "betas": tuple(betas), "eps": eps})

    @torch.no_grad()
    def step(self, closure=None):
        """One update of every parameter that has a gradient; returns ``closure()`` when given.

        Vectorised over a group's tensors (``torch._foreach_*``: one call per operation instead of
        ~10 Python-level calls per tensor). Measured on one CPU thread against the per-tensor loop
        it replaced: the field network of an 8-stroke sketch (43 tensors, 0.2 M weights) 1.57 ->
        1.03 ms a step, the LiveSketch network of that sketch (60 tensors, 8.6 M weights) 9.4-10.9
        -> 8.7-9.2 ms (the two flat layers' passes are the rest)."""
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            params = [param for param in group["params"] if param.grad is not None]
            if not params:
                continue
            grads, averages, squares, steps = [], [], [], []
            for param in params:
                state = self.state[param]
                if not state:
                    state["step"] = 0
                    state["exp_avg"] = torch.zeros_like(param, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros((), dtype=param.grad.dtype, device=param.grad.device)
                state["step"] += 1
                grads.append(param.grad)
                averages.append(state["exp_avg"])
                squares.append(state["exp_avg_sq"])
                steps.append(state["step"])
            torch._foreach_lerp_(averages, grads, 1.0 - beta1)
            norms = torch._foreach_norm(grads)  # mean(g²) = |g|² / n: one pass, no squared copy
            mean_squares = torch._foreach_mul(norms, norms)
            torch._foreach_div_(mean_squares, [float(grad.numel()) for grad in grads])
            torch._foreach_mul_(squares, beta2)
            torch._foreach_add_(squares, mean_squares, alpha=1.0 - beta2)
            denominators = torch._foreach_div(squares, [1.0 - beta2**step for step in steps])
            torch._foreach_sqrt_(denominators)
            torch._foreach_add_(denominators, group["eps"])
            # p ← p − (lr / (1 − β₁ᵗ)) · m / d: the 0-d factors broadcast over their tensors; no device sync
            factors = torch._foreach_reciprocal(denominators)
            torch._foreach_mul_(factors, [-group["lr"] / (1.0 - beta1**step) for step in steps])
            torch._foreach_addcmul_(params, averages, factors)
        return loss


FUSED_ADAM_DEVICES = ("cpu", "cuda", "mps", "xpu")
"""Device types with a fused Adam kernel in torch (one pass over each tensor instead of a dozen)."""


def adam(params, **settings) -> torch.optim.Adam:
    """``torch.optim.Adam(params, **settings)``, fused when every parameter allows it.

    The fused kernel reads and writes each parameter, gradient and moment once per step; the
    default single-tensor loop (torch's choice on a CPU) makes a pass per elementwise operation.
    On the LiveSketch network (two 128 x (P * 128) input layers, 27 M weights each at P = 1624)
    an Adam step takes 0.036 s fused against 0.19 s, one CPU thread; on a GPU fused is the fastest
    of torch's three implementations. Same update rule, same state dict (``fused`` travels in its
    param groups), so checkpoints resume either way. Parameters of other device types or dtypes
    get the default implementation.
    """
    params = list(params)
    tensors = [p for group in params for p in (group["params"] if isinstance(group, dict) else [group])]
    fusable = bool(tensors) and all(
        p.device.type in FUSED_ADAM_DEVICES and p.dtype in (torch.float16, torch.bfloat16, torch.float32, torch.float64)
        for p in tensors
    ) and len({p.device.type for p in tensors}) == 1
    if fusable and "fused" not in settings and "foreach" not in settings:
        try:
            return torch.optim.Adam(params, fused=True, **settings)
        except RuntimeError:  # a torch build without the kernel for this device
            pass
    return torch.optim.Adam(params, **settings)


class PathOptimizers:
    """An optimiser for the local path (with the shared backbone) and one for the global path.

    Args:
        model: the motion model.
        lr_local, lr_global: base learning rates (LiveSketch: 0.005 and 1e-4).
        betas, eps: settings shared by both (LiveSketch: (0.9, 0.9), 1e-6).
        tensorwise: use :class:`TensorwiseAdam` instead of Adam (LiveSketch: Adam).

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
        tensorwise: bool = False,
    ) -> None:
        kind = TensorwiseAdam if tensorwise else adam
        self.local = kind(model.local_parameters(), lr=lr_local, betas=betas, eps=eps)
        self.global_ = kind(model.global_parameters(), lr=lr_global, betas=betas, eps=eps)

    def set_lr(self, lr_local: float, lr_global: float) -> None:
        """Set the learning rate of each path (a schedule calls this every step)."""
        for optimizer, lr in ((self.local, lr_local), (self.global_, lr_global)):
            for group in optimizer.param_groups:
                group["lr"] = lr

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
