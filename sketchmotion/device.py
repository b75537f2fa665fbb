"""Devices and dtypes: which torch device and float type a run (or an evaluation) uses.

``"auto"`` picks CUDA, then MPS, then the CPU; dtypes are named ``fp16``/``bf16``/``fp32`` (and
their long names) or ``auto`` (float16 on CUDA, float32 elsewhere). A device or dtype that cannot
be used is a :class:`~sketchmotion.errors.ConfigError`.
"""

from __future__ import annotations

import torch

from .errors import ConfigError


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"auto"`` -> CUDA if available, else MPS if available, else CPU; other names are checked.

    Raises :class:`ConfigError` when a requested accelerator is not available to this torch build.
    """
    if isinstance(device, torch.device):
        name = str(device)
    else:
        name = str(device).strip().lower()
    mps = getattr(torch.backends, "mps", None)
    mps_available = bool(mps is not None and mps.is_available())
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        return torch.device("mps") if mps_available else torch.device("cpu")
    try:
        resolved = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"unknown device {device!r}: use auto, cpu, cuda, cuda:N or mps") from exc
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(
                f"device {name!r} requested but CUDA is not available to this torch ({torch.__version__}); "
                "use --device cpu or install a CUDA build of torch"
            )
        if resolved.index is not None and resolved.index >= torch.cuda.device_count():
            raise ConfigError(f"device {name!r} requested but only {torch.cuda.device_count()} CUDA device(s) exist")
    elif resolved.type == "mps" and not mps_available:
        raise ConfigError(f"device {name!r} requested but MPS is not available; use --device cpu")
    elif resolved.type not in ("cpu", "cuda", "mps"):
        raise ConfigError(f"unsupported device {name!r}: use auto, cpu, cuda, cuda:N or mps")
    return resolved


def default_dtype(device: str | torch.device) -> torch.dtype:
    """float16 on CUDA (as LiveSketch runs the prior), float32 elsewhere (CPU and MPS)."""
    return torch.float16 if torch.device(device).type == "cuda" else torch.float32


_DTYPES = {
    "fp16": torch.float16, "float16": torch.float16, "half": torch.float16,
    "bf16": torch.bfloat16, "bfloat16": torch.bfloat16,
    "fp32": torch.float32, "float32": torch.float32, "float": torch.float32,
}


def resolve_dtype(dtype: str | torch.dtype | None, device: str | torch.device) -> torch.dtype:
    """A torch dtype from ``None``/``"auto"`` (:func:`default_dtype`), a name (fp16, bf16, fp32, ...) or a dtype."""
    if dtype is None or (isinstance(dtype, str) and dtype.strip().lower() == "auto"):
        return default_dtype(device)
    if isinstance(dtype, torch.dtype):
        if dtype not in (torch.float16, torch.bfloat16, torch.float32):
            raise ConfigError(f"unsupported dtype {dtype}: use fp16, bf16 or fp32")
        return dtype
    try:
        return _DTYPES[str(dtype).strip().lower()]
    except KeyError:
        raise ConfigError(f"unknown dtype {dtype!r}: use auto, fp16, bf16 or fp32") from None
