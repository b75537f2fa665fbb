"""Learning-rate schedule of LiveSketch (from VectorFusion): sine warm-up, then log-linear decay."""

from __future__ import annotations

import math


def livesketch_lr_factor(
    step: int,
    total_steps: int,
    lr_init: float = 0.002,
    lr_final: float = 0.0008,
    delay_mult: float = 0.1,
    delay_steps: int = 100,
) -> float:
    """Multiplier of the base learning rate at ``step``.

    ``delay_mult + (1 - delay_mult) · sin(π/2 · clip(step / delay_steps))`` times
    ``exp(log(lr_init)(1 - s) + log(lr_final) s) / lr_init`` with ``s = clip(step / total_steps)``:
    it starts at ``delay_mult``, reaches 1 after ``delay_steps`` and ends at ``lr_final / lr_init``.
    """
    if delay_steps > 0:
        warm = min(max(step / delay_steps, 0.0), 1.0)
        delay = delay_mult + (1.0 - delay_mult) * math.sin(0.5 * math.pi * warm)
    else:
        delay = 1.0
    s = min(max(step / max(total_steps, 1), 0.0), 1.0)
    log_lerp = math.exp(math.log(lr_init) * (1.0 - s) + math.log(lr_final) * s)
    return delay * log_lerp / lr_init
