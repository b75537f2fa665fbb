"""The accelerator paths of the frozen prior that :class:`~.sds.SDSGuidance` applies: the UNet's
``torch.autocast`` dtype, PyTorch's fused SDPA attention, channels-last conv weights and
``torch.compile`` (each path also runs on a CPU).
"""

from __future__ import annotations

from typing import Any

import torch

from ..errors import ConfigError
from ..names import AUTOCASTS


def unet_autocast_dtype(setting: str, device: torch.device, weight_dtype: torch.dtype) -> torch.dtype | None:
    """The ``torch.autocast`` dtype of the UNet call for :attr:`~.sds.GuidanceConfig.unet_autocast` (None = no autocast).

    ``auto``: bfloat16 on CUDA devices that support it when the weights are float32 (half-precision
    weights already compute in half precision; autocasting them would copy every weight per call).
    """
    if setting == "off":
        return None
    if setting == "bfloat16":
        return torch.bfloat16
    if setting == "float16":
        return torch.float16
    if setting != "auto":
        raise ConfigError(f"guidance: unet_autocast must be one of {', '.join(AUTOCASTS)}")
    if device.type == "cuda" and weight_dtype == torch.float32 and torch.cuda.is_bf16_supported():
        return torch.bfloat16
    return None


def use_sdpa_attention(module: Any) -> int:
    """Give every attention layer of a diffusers ``module`` PyTorch's fused
    ``scaled_dot_product_attention`` (``AttnProcessor2_0``) where it has the plain processor.

    Returns how many layers were switched (0 when they already use SDPA, diffusers' default, or
    the module has no attention processors). Custom processors are left alone.
    """
    processors = getattr(module, "attn_processors", None)
    if not processors:
        return 0
    from diffusers.models.attention_processor import AttnProcessor, AttnProcessor2_0

    plain = {name for name, processor in processors.items() if type(processor) is AttnProcessor}
    if not plain:
        return 0
    module.set_attn_processor({name: AttnProcessor2_0() if name in plain else processor for name, processor in processors.items()})
    return len(plain)


def prepare_for_speed(
    unet: Any, vae: Any, *, channels_last: bool = False, compile: bool = False, compile_mode: str | None = None,
    compile_backend: str = "inductor",
) -> None:
    """The accelerator paths of the frozen prior, applied in place: SDPA attention, channels-last conv
    weights (only 4-D parameters are converted; the UNet's temporal Conv3d keep theirs) and
    ``nn.Module.compile`` of the UNet and the VAE encoder (the modules keep their structure and
    state-dict keys). Idempotent: components shared by several runs are prepared once."""
    for module in (unet, vae):
        use_sdpa_attention(module)
        if channels_last:  # Module.to(memory_format=...) refuses the UNet's 5-D temporal convolutions
            for param in module.parameters():
                if param.dim() == 4:
                    param.data = param.data.contiguous(memory_format=torch.channels_last)
    if compile:
        kwargs = {"backend": compile_backend, **({"mode": compile_mode} if compile_mode else {})}
        for module in (unet, vae.encoder):
            if getattr(module, "_compiled_call_impl", None) is None:
                module.compile(**kwargs)
