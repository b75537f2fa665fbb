"""Counting floating-point operations, and turning them into seconds on named GPUs.

:func:`count_flops` runs a function under :class:`torch.utils.flop_counter.FlopCounterMode`,
torch's own counter: matrix products, convolutions and attention, forward and backward, by their
analytic formulas (``2 m n k`` for a matmul). It works on the meta device, so a model built there
from its config is counted without weights or memory. That standard count is what the UNet and
VAE numbers of ``../shared/FACTS.md`` use. ``elementwise=True`` also counts every other compute op
at ONE FLOP per output element: the rasterizer, the motion network's activations and the
regularisers are mostly elementwise work that the standard counter would score as ~0.

:data:`GPUS` holds vendor peak throughputs; :func:`seconds` divides a count by
``peak x utilisation``. Peaks are dense (no 2:4 sparsity); 40 % of peak is a typical sustained
share for convolution-heavy diffusion models in half precision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import FlopCounterMode, flop_registry

from ..errors import ConfigError

__all__ = [
    "CPU_MEASURED_FLOPS_PER_SECOND",
    "DEFAULT_UTILISATION",
    "GPU",
    "GPUS",
    "count_flops",
    "seconds",
    "tensor_core_dtype",
]

DEFAULT_UTILISATION = 0.4
"""Share of a GPU's peak throughput a run is assumed to sustain (see :func:`seconds`)."""

CPU_MEASURED_FLOPS_PER_SECOND = 14.67e12 / 339.0
"""Measured on the project's shared 2-core CPU (FACTS.md): one guided ModelScope UNet call,
14.67 TFLOP by :func:`count_flops`, took 339 s in float32, i.e. ~43 GFLOP/s sustained. Used only
to warn that a real-size run on a CPU takes days."""


@dataclass(frozen=True)
class GPU:
    """A GPU's peak throughputs (dense TFLOP/s) and memory (GiB), with where the numbers come from."""

    name: str
    tensor_tflops: float
    """Dense bfloat16 / float16 tensor-core peak, TFLOP/s (float32 accumulation)."""
    fp32_tflops: float
    """Plain float32 (non-tensor-core) peak, TFLOP/s."""
    memory_gib: float
    source: str

    @property
    def memory_bytes(self) -> int:
        return int(self.memory_gib * 2**30)

    def peak_flops(self, dtype: torch.dtype | str) -> float:
        """Peak FLOP/s for work in ``dtype`` (float16/bfloat16: tensor cores; float32: plain)."""
        return (self.tensor_tflops if tensor_core_dtype(dtype) else self.fp32_tflops) * 1e12


GPUS: Mapping[str, GPU] = {
    "H100": GPU("H100", 989.0, 67.0, 80.0, "H100 SXM5 80 GB, vendor dense peak (NVIDIA H100 datasheet)"),
    "A100": GPU("A100", 312.0, 19.5, 80.0, "A100 SXM4 80 GB, vendor dense peak (NVIDIA A100 datasheet)"),
    "L4": GPU("L4", 121.0, 30.0, 24.0, "L4 24 GB, vendor dense peak (NVIDIA L4 datasheet)"),
    "RTX 4090": GPU("RTX 4090", 165.0, 82.6, 24.0, "GeForce RTX 4090 24 GB, vendor dense peak, fp32 accumulate (Ada whitepaper)"),
}
"""Named GPUs, fastest first."""

_DTYPE_NAMES = {
    "float16": torch.float16, "fp16": torch.float16, "half": torch.float16,
    "bfloat16": torch.bfloat16, "bf16": torch.bfloat16,
    "float32": torch.float32, "fp32": torch.float32, "float": torch.float32,
}


def tensor_core_dtype(dtype: torch.dtype | str) -> bool:
    """Whether work in ``dtype`` runs at the tensor-core rate (float16, bfloat16) rather than float32's.

    Raises:
        ConfigError: a dtype other than float16, bfloat16 or float32 (or their short names).
    """
    if isinstance(dtype, str):
        if dtype.strip().lower() not in _DTYPE_NAMES:
            raise ConfigError(f"unknown dtype {dtype!r}: use float16, bfloat16 or float32")
        dtype = _DTYPE_NAMES[dtype.strip().lower()]
    if dtype not in (torch.float16, torch.bfloat16, torch.float32):
        raise ConfigError(f"unsupported dtype {dtype}: use float16, bfloat16 or float32")
    return dtype in (torch.float16, torch.bfloat16)


def seconds(flops: float, gpu: GPU | str, dtype: torch.dtype | str, utilisation: float = DEFAULT_UTILISATION) -> float:
    """Seconds for ``flops`` on ``gpu`` (a :data:`GPUS` name or a :class:`GPU`) at ``utilisation`` of its peak.

    Raises:
        ConfigError: an unknown GPU name or dtype, ``utilisation`` outside (0, 1], negative ``flops``.
    """
    if isinstance(gpu, str):
        if gpu not in GPUS:
            raise ConfigError(f"unknown GPU {gpu!r}; known: {', '.join(GPUS)}")
        gpu = GPUS[gpu]
    if not 0 < utilisation <= 1:
        raise ConfigError(f"utilisation must be in (0, 1], got {utilisation}")
    if flops < 0:
        raise ConfigError(f"flops must be >= 0, got {flops}")
    return float(flops) / (gpu.peak_flops(dtype) * utilisation)


# Ops that only allocate, copy or move data: no arithmetic, so not counted by elementwise counting.
_DATA_MOVEMENT = frozenset({
    "_to_copy", "copy", "copy_", "clone", "detach", "alias", "lift_fresh", "lift_fresh_copy", "_unsafe_view",
    "empty_like", "zeros_like", "ones_like", "full_like", "new_empty", "new_empty_strided", "new_zeros", "new_ones",
    "new_full", "fill", "fill_", "zero", "zero_", "empty", "empty_strided", "zeros", "ones", "full", "scalar_tensor",
    "cat", "stack", "_local_scalar_dense", "set_", "resize_", "as_strided_", "_unsafe_index_put",
})


def _has_tensor(values: Any) -> bool:
    if isinstance(values, torch.Tensor):
        return True
    if isinstance(values, (list, tuple)):
        return any(_has_tensor(value) for value in values)
    if isinstance(values, dict):
        return any(_has_tensor(value) for value in values.values())
    return False


def _output_elements(out: Any) -> int:
    if isinstance(out, torch.Tensor):
        return out.numel() if out.is_floating_point() or out.is_complex() else 0
    if isinstance(out, (list, tuple)):
        return sum(_output_elements(item) for item in out)
    return 0


class _ElementwiseCounter(TorchDispatchMode):
    """One FLOP per floating-point output element of every compute op that torch's counter does not
    score (views, allocations, copies and integer outputs excluded)."""

    def __init__(self) -> None:
        super().__init__()
        self.flops = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        packet = getattr(func, "overloadpacket", None)
        name = getattr(packet, "__name__", "")
        if (
            packet not in flop_registry
            and not getattr(func, "is_view", False)
            and name not in _DATA_MOVEMENT
            and (_has_tensor(args) or _has_tensor(kwargs))
        ):
            self.flops += _output_elements(out)
        return out


def count_flops(fn: Callable[..., Any], *args: Any, elementwise: bool = False, **kwargs: Any) -> tuple[Any, int]:
    """``(fn(*args, **kwargs), FLOPs)`` counted by :class:`~torch.utils.flop_counter.FlopCounterMode`.

    Every op that runs inside ``fn`` is counted, a backward pass included (call ``.backward()``
    inside ``fn`` to count it). Works on any device; on ``meta`` nothing is computed or allocated.
    ``elementwise=True`` adds one FLOP per floating-point output element of every other compute op
    (not views, copies, allocations); leave it off for models dominated by matmuls and
    convolutions, so the counts stay comparable with torch's standard ones.
    """
    counter = FlopCounterMode(display=False)
    elementwise_counter = _ElementwiseCounter() if elementwise else None
    with counter:
        if elementwise_counter is None:
            result = fn(*args, **kwargs)
        else:
            with elementwise_counter:
                result = fn(*args, **kwargs)
    extra = elementwise_counter.flops if elementwise_counter is not None else 0
    return result, int(counter.get_total_flops()) + int(extra)
