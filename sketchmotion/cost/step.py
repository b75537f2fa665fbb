"""The step sum: one optimisation step's FLOPs by part, from the counted parts, for each way of passing.

Per step, by ``config.optim.passes`` (``chunked``: a no-grad encode of all frames, then chunks
re-encoded with gradient: one extra encoder forward per guidance call; ``vae_vjp`` = the encoder's
forward+backward − its forward):

* ``two``: 2 x (unet_call + vae_fwd + vae_vjp [+ vae_fwd]) + 2 x (render, motion, regs fwd + bwd);
* ``single``: 1 x the same;
* ``fused``: unet_call + vae_fwd + 2 vae_vjp [+ vae_fwd] + render fwd + 2 render bwd + motion fwd +
  2 motion bwd + regs fwd + 2 regs bwd (one render and UNet call, two vector-Jacobian products);
* the ``paper`` regulariser schedule moves LA + ARAP out of the passes into the refinement stage:
  ``refine_steps`` x (regs fwd + bwd) plus one motion forward per step (the refinement MLP itself,
  a few thousand FLOPs, is not counted).
"""

from __future__ import annotations

from ..errors import ConfigError
from .counting import PriorCounts, SketchCounts

__all__ = ["PASS_KINDS", "SKETCH_PARTS", "step_flops"]

PASS_KINDS = ("two", "single", "fused")
"""The values of ``optim.passes`` the estimate knows how to compose (see the module docstring)."""

SKETCH_PARTS = ("render", "motion", "regularizers")
"""The parts of a step that run in float32 on the sketch (the rest are the prior's)."""


def step_flops(prior: PriorCounts, sketch: SketchCounts, passes: str, chunked: bool, *,
              paper_schedule: bool = False, refine_steps: int = 1) -> dict[str, int]:
    """FLOPs of one step by part (``unet``, ``vae_encode``, ``vae_backward``, ``render``, ``motion``,
    ``regularizers``, ``total``) for ``passes`` in :data:`PASS_KINDS` (see the module docstring)."""
    if passes not in PASS_KINDS:
        raise ConfigError(f"passes must be one of {', '.join(PASS_KINDS)}, got {passes!r}")
    vjp = prior.vae_forward_backward - prior.vae_forward
    regs_forward = 0 if paper_schedule else sketch.regularizers_forward
    regs_backward = 0 if paper_schedule else sketch.regularizers_backward
    if passes == "fused":
        calls, vjps, backwards = 1, 2, 2
        forwards = 1
    else:
        calls = vjps = backwards = forwards = 2 if passes == "two" else 1
    parts = {
        "unet": calls * prior.unet_call,
        "vae_encode": calls * prior.vae_forward * (2 if chunked else 1),
        "vae_backward": vjps * vjp,
        "render": forwards * sketch.render_forward + backwards * sketch.render_backward,
        "motion": forwards * sketch.motion_forward + backwards * sketch.motion_backward,
        "regularizers": forwards * regs_forward + backwards * regs_backward,
    }
    if paper_schedule and sketch.regularizers:
        # the refinement stage: one no-grad network forward, then refine_steps x (regs fwd + bwd)
        parts["motion"] += sketch.motion_forward
        parts["regularizers"] = refine_steps * (sketch.regularizers_forward + sketch.regularizers_backward)
    parts["total"] = sum(parts.values())
    return parts
