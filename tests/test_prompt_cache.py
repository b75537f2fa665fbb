"""Prompt embeddings kept on disk: a repeat of a prompt loads no text encoder and guides bit for bit
as the first run; a changed text encoder, a damaged entry or the cache turned off encodes again."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

from sketchmotion.guidance import GuidanceConfig, SDSGuidance
from sketchmotion.pretrained import text_to_video
from sketchmotion.testing import TINY_FRAME_SIZE

PROMPT = "a galloping horse"


@pytest.fixture
def model(shared_tiny_model, tmp_path):
    folder = tmp_path / "model"
    shutil.copytree(shared_tiny_model, folder)
    return folder


@pytest.fixture
def cache(monkeypatch, tmp_path):
    folder = tmp_path / "cache"
    monkeypatch.setenv("SKETCHMOTION_CACHE_DIR", str(folder))
    return folder


@pytest.fixture
def loaded_parts(monkeypatch):
    """The parts ``load_text_to_video`` reads, in order."""
    parts: list[str] = []
    original = text_to_video.load_part

    def counting(source, part, *args, **kwargs):
        parts.append(part)
        return original(source, part, *args, **kwargs)

    monkeypatch.setattr(text_to_video, "load_part", counting)
    return parts


def _guide(guidance: SDSGuidance) -> tuple[torch.Tensor, torch.Tensor]:
    frames = torch.rand(8, 3, TINY_FRAME_SIZE, TINY_FRAME_SIZE, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    result = guidance(frames, 0, generator=torch.Generator().manual_seed(1))
    result.loss.backward()
    return result.loss.detach(), frames.grad


def test_a_repeated_prompt_reads_no_text_encoder_and_guides_bit_for_bit(model, cache, loaded_parts):
    first = SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    assert "text_encoder" in loaded_parts and "tokenizer" in loaded_parts
    [entry] = list((cache / "prompts").iterdir())
    assert entry.suffix == ".safetensors" and entry.stat().st_size < 1 << 20
    loaded_parts.clear()
    again = SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    assert "text_encoder" not in loaded_parts and "tokenizer" not in loaded_parts and "unet" in loaded_parts
    assert torch.equal(first.text_embeddings, again.text_embeddings)
    (loss_a, grad_a), (loss_b, grad_b) = _guide(first), _guide(again)
    assert torch.equal(loss_a, loss_b) and torch.equal(grad_a, grad_b)
    loaded_parts.clear()
    SDSGuidance.from_pretrained(model, "another prompt", device="cpu")  # another prompt: another entry
    assert "text_encoder" in loaded_parts and len(list((cache / "prompts").iterdir())) == 2


def test_a_changed_text_encoder_or_a_damaged_entry_is_encoded_again(model, cache, loaded_parts):
    first = SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    [entry] = list((cache / "prompts").iterdir())
    weights = next((model / "text_encoder").glob("*.safetensors"))
    info = weights.stat()
    os.utime(weights, ns=(info.st_atime_ns, info.st_mtime_ns + 10**9))  # a replaced file: a new key
    loaded_parts.clear()
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    assert "text_encoder" in loaded_parts and len(list((cache / "prompts").iterdir())) == 2
    [newest] = [path for path in (cache / "prompts").iterdir() if path != entry]
    for damage in (b"not a safetensors file", None):
        if damage is None:  # a well-formed file of the wrong form: one prompt instead of two
            from safetensors.torch import save

            damage = save({"embeddings": first.text_embeddings[:1].contiguous()})
        newest.write_bytes(damage)
        loaded_parts.clear()
        again = SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
        assert "text_encoder" in loaded_parts and torch.equal(again.text_embeddings, first.text_embeddings)
    loaded_parts.clear()
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")  # the damaged entry was written anew
    assert "text_encoder" not in loaded_parts


def test_no_cache_when_it_is_off_or_the_text_encoder_is_kept(model, cache, loaded_parts, monkeypatch):
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu", config=GuidanceConfig(keep_text_encoder=True))
    assert not (cache / "prompts").exists()
    monkeypatch.setenv("SKETCHMOTION_CACHE_DIR", "off")
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    loaded_parts.clear()
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    assert "text_encoder" in loaded_parts and not cache.exists()


def test_a_cache_entry_behind_a_link_is_not_read(model, cache, loaded_parts, tmp_path):
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    [entry] = list((cache / "prompts").iterdir())
    elsewhere = tmp_path / "elsewhere.safetensors"
    shutil.move(entry, elsewhere)
    entry.symlink_to(elsewhere)
    loaded_parts.clear()
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")
    assert "text_encoder" in loaded_parts


def test_a_repeated_run_from_the_cli_reads_no_text_encoder(cache, loaded_parts, tmp_path):
    """`animate` goes through the cache: the second run of a prompt loads the UNet and VAE only,
    and makes the same frames."""
    from typer.testing import CliRunner

    from sketchmotion.animation import Animation
    from sketchmotion_cli.app import app

    wine = Path(__file__).resolve().parents[1] / "examples" / "wine_glass.svg"
    parts = []
    for run in ("first", "again"):
        loaded_parts.clear()
        result = CliRunner().invoke(app, ["animate", str(wine), "moving right", "--model", "toy", "--steps", "1", "--frames", "4",
                                          "--run-dir", str(tmp_path / run)])
        assert result.exit_code == 0, result.output
        parts.append(list(loaded_parts))
    assert "text_encoder" in parts[0] and "text_encoder" not in parts[1] and "unet" in parts[1]
    first, again = (Animation.load(tmp_path / run / "animation.npz").points for run in ("first", "again"))
    assert torch.equal(first, again)


def test_a_repeated_run_with_a_prompt_per_object_reads_no_text_encoder(model, cache, loaded_parts, tmp_path):
    """Compositional SDS (--object ID=PROMPT) keeps each prompt's embeddings too: once every prompt
    of the run was seen, no text encoder is read, and the frames are the same."""
    from typer.testing import CliRunner

    from sketchmotion.animation import Animation
    from sketchmotion_cli.app import app

    scene = Path(__file__).resolve().parents[1] / "examples" / "kite_and_ball.svg"
    parts = []
    for run in ("first", "again"):
        loaded_parts.clear()
        result = CliRunner().invoke(app, ["animate", str(scene), "--object", "kite=moving left", "--object", "ball=moving right",
                                          "--model", str(model), "--steps", "1", "--frames", "4", "--size", "64", "--motion", "field",
                                          "--device", "cpu", "--run-dir", str(tmp_path / run)])
        assert result.exit_code == 0, result.output
        parts.append(list(loaded_parts))
    assert parts[0].count("text_encoder") == 1 and "text_encoder" not in parts[1] and "unet" in parts[1]
    assert len(list((cache / "prompts").iterdir())) == 2  # one entry per prompt
    first, again = (Animation.load(tmp_path / run / "animation.npz").points for run in ("first", "again"))
    assert torch.equal(first, again)


def test_a_repeated_video_method_run_reads_no_text_encoder(model, cache, loaded_parts, tmp_path, monkeypatch):
    """--method video samples its clip with the same kept embeddings (one entry shared with SDS),
    and makes the frames a run without the cache makes."""
    from typer.testing import CliRunner

    from sketchmotion.animation import Animation
    from sketchmotion_cli.app import app

    wine = Path(__file__).resolve().parents[1] / "examples" / "wine_glass.svg"
    SDSGuidance.from_pretrained(model, PROMPT, device="cpu")  # the SDS entry of the same two prompts
    parts = []
    for run in ("first", "again", "uncached"):
        loaded_parts.clear()
        if run == "uncached":
            monkeypatch.setenv("SKETCHMOTION_CACHE_DIR", "off")
        result = CliRunner().invoke(app, ["animate", str(wine), PROMPT, "--method", "video", "--sample-steps", "2", "--model", str(model),
                                          "--steps", "1", "--frames", "4", "--size", "64", "--motion", "field", "--device", "cpu",
                                          "--run-dir", str(tmp_path / run)])
        assert result.exit_code == 0, result.output
        parts.append(list(loaded_parts))
    assert "text_encoder" not in parts[0] + parts[1] and "unet" in parts[1] and "text_encoder" in parts[2]
    assert len(list((cache / "prompts").iterdir())) == 1
    first, again, uncached = (Animation.load(tmp_path / run / "animation.npz").points for run in ("first", "again", "uncached"))
    assert torch.equal(first, again) and torch.equal(first, uncached)
