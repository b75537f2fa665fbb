"""A toy-prior training run's state on disk, so that a stopped run continues exactly (``--resume``).

Beside the model folder ``OUT`` a run keeps ``OUT.state/`` (:func:`state_dir`):

* ``data.pt``: the encoded training and held-out clips (posterior means and stds, labels), the
  VAE's weights when the run trained it, and the generator's state after the data stage;
* ``checkpoint.pt``: the step, the UNet's and text encoder's weights, the optimiser's state, the
  generator's and torch's RNG states, the config and the last report.

Both are plain dicts of tensors, numbers and strings written by ``torch.save`` through a temporary
file and a rename, and read back with ``weights_only=True`` (nothing is unpickled).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from ..errors import InputError
from ..io import atomic_path

MAX_STATE_BYTES = 1 << 30
"""Largest state file read back (1 GiB): a bigger one is not a toy run's."""


def state_dir(out: str | Path) -> Path:
    """The state folder of the run writing model folder ``out``: ``out`` with ``.state`` appended."""
    out = Path(out)
    return out.with_name(out.name + ".state")


def save_state(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (tensors, numbers, strings, containers of them) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_state(path: Path) -> dict[str, Any]:
    """Read a :func:`save_state` file (``weights_only=True``; size checked first).

    Raises:
        InputError: the file is too large or not a state file.
    """
    size = path.stat().st_size
    if size > MAX_STATE_BYTES:
        raise InputError(f"{path} is {size} bytes, more than a toy run's state ({MAX_STATE_BYTES}); not resuming")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError ... for foreign files
        raise InputError(f"cannot read {path} as a toy run's state: {exc}") from None
    if not isinstance(payload, dict):
        raise InputError(f"{path} is not a toy run's state")
    return payload


def config_json(config: Any) -> str:
    """A dataclass config as sorted JSON (what a checkpoint records and compares)."""
    from dataclasses import asdict

    return json.dumps(asdict(config), sort_keys=True)


def extend_token_embeddings(text_encoder: Any, vocab_size: int) -> int:
    """Grow ``text_encoder``'s token embeddings to ``vocab_size`` rows (the existing rows kept, the
    new ones drawn from the global torch RNG with std 1.0, as a fresh toy encoder's are: CLIP's
    0.02 leaves short prompts indistinguishable, FACTS). Returns how many rows were added."""
    old = text_encoder.get_input_embeddings().weight.shape[0]
    if vocab_size < old:
        raise InputError(f"the text encoder has {old} tokens, more than the vocabulary's {vocab_size}")
    if vocab_size > old:
        text_encoder.resize_token_embeddings(vocab_size, mean_resizing=False)
        with torch.no_grad():
            text_encoder.get_input_embeddings().weight[old:].normal_(0.0, 1.0)
    return vocab_size - old
