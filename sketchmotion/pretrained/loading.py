"""Reading one part of a resolved model folder: the only place of sketchmotion that calls ``from_pretrained``.

diffusers and transformers are imported here, on first use, never when sketchmotion is imported.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import torch

from ..errors import MissingDependencyError, ModelNotFoundError
from .environment import PICKLE_WEIGHTS_VARIABLE, pickle_weights_allowed, quiet_progress_bars
from .source import ModelSource


def require(module: str) -> Any:
    """Import ``module`` (diffusers, transformers), or say that sketchmotion must be reinstalled."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{module} is not installed (needed to load pretrained models); reinstall sketchmotion (pip install -e .)"
        ) from exc


def diffusers_kwargs() -> dict[str, Any]:
    """Extra ``from_pretrained`` arguments of the diffusers models."""
    # Without accelerate diffusers warns and falls back to low_cpu_mem_usage=False; say it up front.
    return {} if importlib.util.find_spec("accelerate") is not None else {"low_cpu_mem_usage": False}


def weights_format(source: ModelSource, part: str, variant: str | None) -> str:
    """``"safetensors"`` or ``"bin"``: the weights of ``part`` (of ``variant``) that :func:`load_part` reads.

    Safetensors whenever the folder has them (a plain tensor format: nothing in it can run). A part
    with only ``.bin`` weights (pickles) is read only when the user opts in with
    :data:`~.environment.PICKLE_WEIGHTS_VARIABLE` ``=1`` -- and then through torch's weights-only
    unpickler (diffusers and transformers load ``.bin`` files with ``weights_only=True``).

    Raises:
        ModelNotFoundError: only pickle weights and no opt-in (the message says how to convert or opt in).
    """
    formats = {weights.format for weights in source.weights.get(part, ()) if weights.variant == variant}
    if "safetensors" in formats or not formats:
        return "safetensors"
    if not pickle_weights_allowed():
        label = source.layout.part(part).label
        raise ModelNotFoundError(
            f"{part} of {source.layout.kind} {source.model_id} ({label} in {source.path}) has only pickle weights (.bin), "
            f"which sketchmotion does not unpickle unless asked: convert them to safetensors, or set "
            f"{PICKLE_WEIGHTS_VARIABLE}=1 to load them (with torch's weights-only unpickler)"
        )
    return "bin"


def load_part(source: ModelSource, part: str, loader: Any, **kwargs: Any) -> Any:
    """``loader.from_pretrained`` on one part of a resolved folder, never touching the network; a part
    with weights reads its safetensors only (see :func:`weights_format` for ``.bin``-only parts)."""
    spec = source.layout.part(part)
    subfolder = spec.subfolder
    if subfolder:
        kwargs["subfolder"] = subfolder
    if spec.weights:
        kwargs["use_safetensors"] = weights_format(source, part, kwargs.get("variant")) == "safetensors"
    try:
        with quiet_progress_bars():
            return loader.from_pretrained(str(source.path), local_files_only=True, **kwargs)
    except (OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelNotFoundError(
            f"could not load {part} of {source.layout.kind} {source.model_id} from {source.path}: {first}"
        ) from exc


def freeze(module: Any, device: torch.device) -> Any:
    """``module`` without gradients, in eval mode, on ``device``."""
    module.requires_grad_(False)
    module.eval()
    return module.to(device)
