"""Fused attention for counting: what a GPU (or torch's CPU flash kernel) runs, not the math fallback.

On the meta device ``torch.nn.functional.scaled_dot_product_attention`` decomposes into its math
path, which materialises the ``(B, heads, N, N)`` score matrix (and float32 copies of half inputs).
The kernels a real run uses (flash / memory-efficient attention on CUDA, flash on CPU) never hold
it. :func:`fused_attention` routes unmasked calls to ``aten._scaled_dot_product_efficient_attention``,
whose meta kernel has the fused kernel's outputs (``(B, heads, N, d)`` and a float32
log-sum-exp for the backward), so memory counts match a real run. FLOP counts are the same
either way (``4 B heads N M d``).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode

__all__ = ["fused_attention"]


class _FusedAttention(TorchFunctionMode):
    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func is F.scaled_dot_product_attention:
            fused = _efficient(*args, **kwargs)
            if fused is not None:
                return fused
        return func(*args, **kwargs)


def _efficient(query, key, value, attn_mask=None, dropout_p=0.0, is_causal=False, scale=None, enable_gqa=False):
    """The memory-efficient kernel's output, or None where it does not apply (masks, GQA, not 4-D, not meta)."""
    tensors = (query, key, value)
    if attn_mask is not None or enable_gqa or any(t.dim() != 4 or t.device.type != "meta" for t in tensors):
        return None
    needs_grad = torch.is_grad_enabled() and any(t.requires_grad for t in tensors)
    out = torch.ops.aten._scaled_dot_product_efficient_attention(
        query, key, value, None, needs_grad, float(dropout_p), bool(is_causal), scale=scale
    )
    return out[0]


@contextlib.contextmanager
def fused_attention() -> Iterator[None]:
    """Within the block, unmasked scaled-dot-product attention on meta tensors runs as the fused kernel."""
    with _FusedAttention():
        yield
