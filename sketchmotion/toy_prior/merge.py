"""Merge two toy priors of one lineage by averaging their weights: ``python -m sketchmotion.testing
merge-toy-priors OUT --from A --with B --weight W``.

``OUT = (1 − W) · A + W · B`` for every floating-point tensor of the UNet and the text encoder
(a "model soup"); the VAE, tokenizer, scheduler and run settings are A's and must be B's too. The
two folders must have the same architecture (the UNet's and the text encoder's ``config.json``),
the same tokenizer files (a token's embedding row means the same word in both), the same clip
(frames, size), vocabulary, held-out drawings and run settings: a one-line error names the first
difference. Averaging is only meaningful for weights that share an ancestor (a fine-tune of the
other, or two fine-tunes of one folder); it is what this command is for.

The merged folder's record keeps both training records (``training.merge``: ``weight``, ``a``,
``b``) and the held-out denoising-classification accuracy of the result on fresh clips of the
held-out drawings (:func:`.check.classify_by_prompt`), like a training run's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import torch

from ..errors import InputError
from .check import classify_by_prompt, encode_clips
from .data import load_shapes
from .train import _clips_on_one_thread, _log_default, _source_record, _write_derived

__all__ = ["average_state_dicts", "merge_toy_priors"]

_SAME_FILES = ("unet/config.json", "text_encoder/config.json", "vae/config.json", "tokenizer/vocab.json",
               "tokenizer/merges.txt", "tokenizer/tokenizer_config.json", "scheduler/scheduler_config.json")
"""Files that must be equal, byte for byte, in the two folders (the VAE's weights are compared too)."""
_MAX_SMALL_FILE = 1 << 20
"""Bytes a compared config or tokenizer file may have (it is read whole)."""
_MAX_VAE_FILE = 64 << 20
"""Bytes the compared VAE weights may have (a toy VAE is 1 MB)."""
_SAME_RECORD = ("num_frames", "size", "vocabulary", "held_out", "optim", "guidance", "motion", "loss_weight_scale")
"""Keys of the two records (``sketchmotion.json``) that must be equal."""


def average_state_dicts(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], weight: float) -> dict[str, torch.Tensor]:
    """``(1 − weight) · a + weight · b`` per floating-point tensor (computed in float32, stored in
    ``a``'s dtype); any other tensor (an integer buffer) must be equal and is kept. ``a`` and ``b``
    must have the same keys and shapes (:class:`InputError` naming the first that differs)."""
    if a.keys() != b.keys():
        raise InputError(f"the two models' weights differ in names: {sorted(a.keys() ^ b.keys())[0]!r}")
    out = {}
    for name, left in a.items():
        right = b[name]
        if left.shape != right.shape:
            raise InputError(f"the two models' {name!r} differ in shape: {tuple(left.shape)} and {tuple(right.shape)}")
        if left.is_floating_point():
            out[name] = torch.lerp(left.float(), right.float(), weight).to(left.dtype)
        elif torch.equal(left, right):
            out[name] = left.clone()
        else:
            raise InputError(f"the two models' {name!r} (not weights) differ; they cannot be averaged")
    return out


def _check_file(path: Path, limit: int) -> Path:
    """``path``, a regular file (not a link) of at most ``limit`` bytes; :class:`InputError` otherwise."""
    if path.is_symlink() or not path.is_file():
        raise InputError(f"{path} is missing or not a regular file")
    if path.stat().st_size > limit:
        raise InputError(f"{path} is {path.stat().st_size} bytes, more than a toy prior's {limit}")
    return path


def _check_same(a: Path, b: Path, record_a: dict, record_b: dict) -> None:
    """:class:`InputError` naming the first file or setting in which the two toy folders differ."""
    from safetensors.torch import load_file

    for name in _SAME_FILES:
        for folder in (a, b):
            _check_file(folder / name, _MAX_SMALL_FILE)
        if (a / name).read_bytes() != (b / name).read_bytes():
            raise InputError(f"{a} and {b} differ in {name}: only priors of one architecture and tokenizer can be merged")
    vae_a, vae_b = (load_file(_check_file(folder / "vae" / "diffusion_pytorch_model.safetensors", _MAX_VAE_FILE))
                    for folder in (a, b))
    if vae_a.keys() != vae_b.keys() or any(not torch.equal(vae_a[k], vae_b[k]) for k in vae_a):
        raise InputError(f"{a} and {b} have different VAEs: their latents differ, so their UNets cannot be averaged")
    for key in _SAME_RECORD:
        if record_a.get(key) != record_b.get(key):
            raise InputError(f"{a} and {b} differ in {key!r} of their sketchmotion.json")


def merge_toy_priors(a: str | Path, b: str | Path, out: str | Path, *, weight: float = 0.5, sources: list[str],
                     eval_clips: int = 48, seed: int = 0, command: str | None = None,
                     log: Callable[[str], None] = _log_default) -> Path:
    """Write ``out`` (atomically; may be ``a`` or ``b``): ``a``'s folder with its UNet and text
    encoder replaced by ``(1 − weight) · a + weight · b``; see the module docstring.

    ``sources``: folders of drawings (the held-out ones among them make the check's ``eval_clips``
    clips, drawn with ``seed``); ``command``: the command line, kept in the record.
    Raises :class:`InputError` when ``weight`` is outside [0, 1] or the two folders differ."""
    from diffusers import AutoencoderKL, DDPMScheduler, UNet3DConditionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    from ..pretrained import quiet_progress_bars

    if not 0.0 <= weight <= 1.0:
        raise InputError(f"--weight must be in [0, 1], got {weight:g}")
    a, b, out = Path(a), Path(b), Path(out)
    record_a, num_frames, size = _source_record(a)
    record_b, _, _ = _source_record(b)
    _check_same(a, b, record_a, record_b)
    with quiet_progress_bars():
        unet = UNet3DConditionModel.from_pretrained(a / "unet", use_safetensors=True)  # never a pickle
        text_encoder = CLIPTextModel.from_pretrained(a / "text_encoder", use_safetensors=True)
        unet_b = UNet3DConditionModel.from_pretrained(b / "unet", use_safetensors=True)
        text_b = CLIPTextModel.from_pretrained(b / "text_encoder", use_safetensors=True)
        vae = AutoencoderKL.from_pretrained(a / "vae", use_safetensors=True)
        tokenizer = CLIPTokenizer.from_pretrained(a / "tokenizer")
        scheduler = DDPMScheduler.from_pretrained(a / "scheduler")
    unet.load_state_dict(average_state_dicts(unet.state_dict(), unet_b.state_dict(), weight))
    text_encoder.load_state_dict(average_state_dicts(text_encoder.state_dict(), text_b.state_dict(), weight))
    unet.eval(), text_encoder.eval()
    folders = [Path(p) for p in sources]
    held_out = load_shapes(folders, held_out=True)
    if not held_out:
        raise InputError("no held-out drawing in --sources: the merged prior's check needs them (examples/ has three)")
    coverage, labels = _clips_on_one_thread(held_out, eval_clips, random_fraction=0.0, num_frames=num_frames, size=size,
                                            generator=torch.Generator().manual_seed(seed))
    latents = encode_clips(vae, coverage)[0] * vae.config.scaling_factor
    with torch.no_grad():
        accuracy, per_prompt = classify_by_prompt(unet, text_encoder, tokenizer, scheduler, latents, labels, seed=seed)
    log(f"merged {a} and {b} at weight {weight:g}: held-out denoising-classification accuracy {accuracy:.3f}")
    record = json.loads(json.dumps(record_a))
    record["training"] = {"merge": {"weight": weight, "a": record_a.get("training"), "b": record_b.get("training")},
                          "heldout_clips": eval_clips, "heldout_accuracy": accuracy, "heldout_accuracy_per_prompt": per_prompt}
    if command:
        record["training"]["command"] = command
    with quiet_progress_bars():
        return _write_derived(a, out, {"unet": unet, "text_encoder": text_encoder}, record)
