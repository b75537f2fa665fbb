"""What a computation costs, counted without running it: FLOPs, peak memory, seconds on named GPUs.

A low-level package (torch and the standard library only; diffusers is imported lazily for the
VAE's meta twin). Models are built from their configs on the meta device, where every op runs
through its shape rules only: a 1.4 B-parameter UNet is counted in about a second, with no weights
and no allocation.

* :mod:`.flops`: :func:`count_flops` (torch's ``FlopCounterMode``, optionally plus one FLOP per
  output element of elementwise work), the :data:`GPUS` table and :func:`seconds`;
* :mod:`.memory`: :class:`LiveBytesMode` / :func:`track_memory` (simulated live and peak bytes),
  :func:`encoder_graph_bytes`, :func:`available_memory` and :func:`choose_vae_chunk`, the plan of
  ``vae_chunk="auto"``;
* :mod:`.attention`: :func:`fused_attention`, so the meta device counts the fused attention
  kernels a real run uses rather than the math fallback.

Above these primitives, the estimate of a whole run (imported through :mod:`sketchmotion.estimate`,
never by this ``__init__``: those modules read a :class:`~sketchmotion.optim.RunConfig` and build
the motion network, rasterizer and regularisers, while the guidance imports :mod:`.memory`):

* :mod:`.model_configs`: :func:`model_configs`, a text-to-video model's configs read without weights;
* :mod:`.counting`: :func:`count_prior` (the prior's parts on the meta device) and :func:`count_sketch`;
* :mod:`.step`: :func:`step_flops`, one step's FLOPs by part for each value of ``optim.passes``;
* :mod:`.run`: :func:`estimate_run`, FLOPs, memory and seconds on named GPUs of one run;
* :mod:`.report`: :class:`RunEstimate` and ``format_flops`` / ``format_bytes`` / ``format_seconds``.
"""

from .attention import fused_attention
from .flops import CPU_MEASURED_FLOPS_PER_SECOND, DEFAULT_UTILISATION, GPU, GPUS, count_flops, seconds, tensor_core_dtype
from .memory import (
    EncoderMemory,
    LiveBytesMode,
    MemoryCount,
    MemoryTracker,
    available_memory,
    choose_vae_chunk,
    encoder_graph_bytes,
    encoder_memory,
    measure_memory,
    meta_vae,
    track_memory,
)

__all__ = [
    "CPU_MEASURED_FLOPS_PER_SECOND",
    "DEFAULT_UTILISATION",
    "EncoderMemory",
    "GPU",
    "GPUS",
    "LiveBytesMode",
    "MemoryCount",
    "MemoryTracker",
    "available_memory",
    "choose_vae_chunk",
    "count_flops",
    "encoder_graph_bytes",
    "encoder_memory",
    "fused_attention",
    "measure_memory",
    "meta_vae",
    "seconds",
    "tensor_core_dtype",
    "track_memory",
]
