"""Peak memory of a computation, simulated on the meta device, and the VAE-chunk plan it informs.

:class:`LiveBytesMode` is a ``TorchDispatchMode`` that keeps a running total of the bytes of every
tensor storage created inside it: an op's output that is not a view and not written in place adds
its storage's ``nbytes`` when it appears, and ``weakref.finalize`` subtracts them when the storage
dies (so activations kept by an autograd graph stay counted until the graph is freed, exactly as
an allocator would see them). It records the peak. On the meta device nothing is computed or
allocated, so the activation memory of a full-size model is known in about a second, without
weights. Tensors that exist before the mode is entered (weights, inputs) are not counted: the
numbers are what a computation adds on top of them. Allocator overheads (rounding, fragmentation,
workspaces) are not modelled.

:func:`encoder_graph_bytes` is the number the SDS guidance needs for ``vae_chunk="auto"``; with
:func:`available_memory` and :func:`choose_vae_chunk` it decides between ONE encoder graph (no
separate no-grad encode) and re-encoding chunks of frames with gradient.
"""

from __future__ import annotations

import contextlib
import json
import weakref
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import torch
from torch.utils._python_dispatch import TorchDispatchMode

from ..errors import ConfigError, MissingDependencyError
from .attention import fused_attention

__all__ = [
    "EncoderMemory",
    "LiveBytesMode",
    "MemoryCount",
    "MemoryTracker",
    "available_memory",
    "choose_vae_chunk",
    "encoder_graph_bytes",
    "encoder_memory",
    "measure_memory",
    "meta_vae",
    "track_memory",
]


class LiveBytesMode(TorchDispatchMode):
    """Simulated allocator: ``live`` and ``peak`` bytes of the storages created inside the mode.

    Storages are told apart by identity (a view shares its base's storage and adds nothing; an
    in-place op writes into an existing one). Works on every device; meant for ``meta``.
    """

    def __init__(self) -> None:
        super().__init__()
        self.live = 0
        self.peak = 0
        self._sizes: dict[int, int] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        if not getattr(func, "is_view", False) and not func._schema.is_mutable:
            # an output on an input's storage (an op returning its argument) is not a new allocation
            inputs = {id(tensor.untyped_storage()) for tensor in _tensors(list(args) + list(kwargs.values()))}
            for tensor in _tensors(out):
                self._track(tensor, inputs)
        return out

    def _track(self, tensor: torch.Tensor, inputs: set[int]) -> None:
        storage = tensor.untyped_storage()
        key = id(storage)
        if key in self._sizes or key in inputs:
            return
        size = int(storage.nbytes())
        self._sizes[key] = size
        self.live += size
        self.peak = max(self.peak, self.live)
        weakref.finalize(storage, self._release, key)

    def _release(self, key: int) -> None:
        self.live -= self._sizes.pop(key, 0)


def _tensors(out: Any) -> list[torch.Tensor]:
    if isinstance(out, torch.Tensor):
        return [out]
    if isinstance(out, (list, tuple)):
        return [tensor for item in out for tensor in _tensors(item)]
    return []


@dataclass(frozen=True)
class MemoryCount:
    """What a computation added to memory, bytes: ``peak`` (most at once), ``end`` (still held when
    it returned: its outputs and any graph they keep) and ``saved`` (distinct storages an autograd
    graph saved for backward)."""

    peak: int
    end: int
    saved: int


class MemoryTracker:
    """The live view of :func:`track_memory`: ``live`` and ``peak`` bytes so far, ``saved`` for backward."""

    def __init__(self) -> None:
        self.mode = LiveBytesMode()
        self._saved: dict[int, int] = {}

    @property
    def live(self) -> int:
        return self.mode.live

    @property
    def peak(self) -> int:
        return self.mode.peak

    @property
    def saved(self) -> int:
        return sum(self._saved.values())

    def pack(self, tensor: torch.Tensor) -> torch.Tensor:
        storage = tensor.untyped_storage()
        self._saved.setdefault(id(storage), int(storage.nbytes()))
        # detached: no reference cycle through an output's grad_fn, so the graph is freed as usual
        return tensor.detach()


@contextlib.contextmanager
def track_memory() -> Iterator[MemoryTracker]:
    """Simulate the memory of the block: a :class:`MemoryTracker` under :class:`LiveBytesMode`, with
    saved-for-backward bytes counted by ``saved_tensors_hooks`` and attention run as the fused
    kernel (:func:`~sketchmotion.cost.attention.fused_attention`), as on a GPU."""
    tracker = MemoryTracker()
    with fused_attention(), torch.autograd.graph.saved_tensors_hooks(tracker.pack, lambda tensor: tensor), tracker.mode:
        yield tracker


def measure_memory(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, MemoryCount]:
    """``(fn(*args, **kwargs), MemoryCount)`` simulated by :func:`track_memory`.

    ``end`` counts what ``fn`` returns (the caller holds it at return time).
    """
    with track_memory() as tracker:
        result = fn(*args, **kwargs)
        end = tracker.live
    return result, MemoryCount(peak=tracker.peak, end=end, saved=tracker.saved)


# ----------------------------------------------------------------------------------------------
# The VAE encoder


@dataclass(frozen=True)
class EncoderMemory:
    """Memory of encoding ``num_frames`` frames with the VAE encoder, bytes beyond weights and input.

    ``graph_peak``: peak of ONE forward kept with its graph for the gradient w.r.t. the frames,
    plus its backward (what :func:`encoder_graph_bytes` returns); ``graph_held``: what that graph
    holds between the forward and the backward (while the UNet runs); ``saved``: tensors saved for
    backward; ``no_grad_peak``: peak of a forward without gradient (the encode of the chunked mode).
    """

    graph_peak: int
    graph_held: int
    saved: int
    no_grad_peak: int


def _config_dict(vae: Any) -> dict[str, Any]:
    config = getattr(vae, "config", vae)
    if not isinstance(config, Mapping):
        raise ConfigError(f"expected an AutoencoderKL or its config, got {type(vae).__name__}")
    return {key: value for key, value in dict(config).items()}


@lru_cache(maxsize=8)
def _meta_vae(config_json: str, dtype: torch.dtype) -> Any:
    try:
        from diffusers import AutoencoderKL, AutoencoderKLWan
    except ImportError as exc:
        raise MissingDependencyError("diffusers is not installed; reinstall sketchmotion (pip install -e .)") from exc
    config = json.loads(config_json)
    with torch.device("meta"):
        vae = (AutoencoderKLWan if _is_video_vae(config) else AutoencoderKL).from_config(config)
    # nn.Module.to, not ModelMixin.to: the twin has no modules to keep in float32 and no weights to cast
    return torch.nn.Module.to(vae, dtype).eval().requires_grad_(False)


def _is_video_vae(config: dict) -> bool:
    """Whether a VAE config is Wan's causal video VAE (the clip at once) rather than a per-frame ``AutoencoderKL``."""
    return config.get("_class_name") == "AutoencoderKLWan" or ("z_dim" in config and "latent_channels" not in config)


def _dtype(dtype: torch.dtype | str) -> torch.dtype:
    if isinstance(dtype, torch.dtype):
        return dtype
    names = {"float16": torch.float16, "fp16": torch.float16, "bfloat16": torch.bfloat16, "bf16": torch.bfloat16,
             "float32": torch.float32, "fp32": torch.float32}
    if str(dtype).lower() not in names:
        raise ConfigError(f"unknown dtype {dtype!r}: use float16, bfloat16 or float32")
    return names[str(dtype).lower()]


def meta_vae(vae: Any, dtype: torch.dtype | str) -> Any:
    """A weightless twin of ``vae`` (an ``AutoencoderKL`` or its config) on the meta device in ``dtype``
    (cached per config; parameters do not require grad)."""
    return _meta_vae(_config_json(vae), _dtype(dtype))


def _config_json(vae: Any) -> str:
    return json.dumps(_config_dict(vae), sort_keys=True, default=str)


def _encode(vae: Any, pixels: torch.Tensor) -> torch.Tensor:
    """Latents as the SDS guidance forms them: a posterior draw ``mean + std * noise``, float32."""
    dist = vae.encode(pixels).latent_dist
    return dist.mean.float() + dist.std.float() * torch.empty_like(dist.mean, dtype=torch.float32)


def encoder_memory(vae: Any, num_frames: int, size: int | tuple[int, int], dtype: torch.dtype | str) -> EncoderMemory:
    """:class:`EncoderMemory` of the VAE encoder on ``num_frames`` frames of ``size`` x ``size`` px
    (or ``size = (height, width)``) in ``dtype``; Wan's causal VAE takes them as one clip.

    ``vae``: a loaded ``AutoencoderKL`` or its config (tiny and real alike); only its config is
    used, through a meta twin, so this takes well under a second and allocates nothing.
    """
    shape = (int(size), int(size)) if isinstance(size, (int, float)) else (int(size[0]), int(size[-1]))
    if num_frames < 1 or min(shape) < 1:
        raise ConfigError(f"need num_frames >= 1 and size >= 1, got {num_frames}, {size}")
    return _encoder_memory(_config_json(vae), int(num_frames), shape, _dtype(dtype))


@lru_cache(maxsize=32)
def _encoder_memory(config_json: str, num_frames: int, size: tuple[int, int], torch_dtype: torch.dtype) -> EncoderMemory:
    """Cached: a pure function of the config and the shapes (the guidance re-plans, ablate re-estimates)."""
    twin = _meta_vae(config_json, torch_dtype)
    channels = int(getattr(twin.config, "in_channels", 3))
    if _is_video_vae(json.loads(config_json)):
        shape = (1, channels, int(num_frames), int(size[0]), int(size[1]))
    else:
        shape = (int(num_frames), channels, int(size[0]), int(size[1]))

    pixels = torch.empty(shape, device="meta", dtype=torch_dtype, requires_grad=True)
    with track_memory() as graph:
        with torch.enable_grad():
            latents = _encode(twin, pixels)
        held = graph.live
        torch.autograd.grad(latents, pixels, grad_outputs=torch.empty_like(latents))
        del latents

    with track_memory() as plain, torch.no_grad():
        _encode(twin, torch.empty(shape, device="meta", dtype=torch_dtype))
    return EncoderMemory(graph_peak=graph.peak, graph_held=held, saved=graph.saved, no_grad_peak=plain.peak)


def encoder_graph_bytes(vae: Any, num_frames: int, size: int, dtype: torch.dtype | str) -> int:
    """Peak bytes of ONE VAE-encoder forward on ``num_frames`` frames of ``size``² px, kept with its
    graph for the gradient w.r.t. the frames, plus the backward's transient (weights and input excluded).

    ``vae``: a loaded ``AutoencoderKL`` or its config; counted on a meta twin (no allocation).
    The graph grows linearly with the frames: ``encoder_graph_bytes(vae, 1, ...)`` is the
    per-frame cost :func:`choose_vae_chunk` takes.
    """
    return encoder_memory(vae, num_frames, size, dtype).graph_peak


# ----------------------------------------------------------------------------------------------
# The device and the plan


def available_memory(device: torch.device | str) -> int | None:
    """Bytes free for new tensors on ``device``, or None when unknown.

    CUDA: ``torch.cuda.mem_get_info`` free bytes; MPS: ``torch.mps.recommended_max_memory()``
    minus what is allocated; CPU: ``MemAvailable`` of ``/proc/meminfo`` (Linux), else None.
    """
    device = torch.device(device)
    if device.type == "cuda":
        free, _total = torch.cuda.mem_get_info(device)
        return int(free)
    if device.type == "mps":
        mps = getattr(torch, "mps", None)
        recommended = getattr(mps, "recommended_max_memory", None)
        allocated = getattr(mps, "current_allocated_memory", None)
        if recommended is None or allocated is None:
            return None
        return max(0, int(recommended()) - int(allocated()))
    if device.type == "cpu":
        return _meminfo_available(Path("/proc/meminfo"))
    return None


def _meminfo_available(path: Path) -> int | None:
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        name, _, value = line.partition(":")
        if name.strip() == "MemAvailable":
            fields = value.split()
            if fields and fields[0].isdigit():
                return int(fields[0]) * (1024 if len(fields) < 2 or fields[1].lower() == "kb" else 1)
    return None


def choose_vae_chunk(
    num_frames: int, bytes_per_graph_of_one_frame: int, available: int | None, fraction: float = 0.8
) -> int | None:
    """How to hold the encoder graph of ``num_frames`` frames in ``fraction`` of ``available`` bytes.

    Returns None for ONE graph of all frames (no separate no-grad encode) when
    ``num_frames * bytes_per_graph_of_one_frame < fraction * available``; else the largest chunk
    ``k`` (frames re-encoded with gradient at once) with ``k * bytes_per_frame < fraction * available``,
    at least 1 and below ``num_frames``. ``available`` None (unknown) also gives None: there is
    nothing to plan against. Pure.

    Raises:
        ConfigError: ``num_frames < 1``, negative bytes, ``fraction`` outside (0, 1].
    """
    if isinstance(num_frames, bool) or int(num_frames) != num_frames or num_frames < 1:
        raise ConfigError(f"num_frames must be an integer >= 1, got {num_frames!r}")
    if bytes_per_graph_of_one_frame < 0 or (available is not None and available < 0):
        raise ConfigError("memory sizes must be >= 0 bytes")
    if not 0 < fraction <= 1:
        raise ConfigError(f"fraction must be in (0, 1], got {fraction}")
    if available is None or bytes_per_graph_of_one_frame == 0:
        return None
    budget = fraction * available
    if num_frames * bytes_per_graph_of_one_frame < budget:
        return None
    fitting = int(budget // bytes_per_graph_of_one_frame)
    if fitting * bytes_per_graph_of_one_frame >= budget:  # strictly below the budget, as for one graph
        fitting -= 1
    return max(1, min(int(num_frames) - 1, fitting))
