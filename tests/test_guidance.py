"""Guidance: the pretrained loading (``sketchmotion.pretrained``: folders, hub cache, offline errors),
devices and dtypes, the tiny-model factories and SDS.

Everything runs on tiny random models written by ``sketchmotion.testing`` and loaded back through
``sketchmotion.pretrained``, the path a user's model takes. The network is never used: every hub test sets
``HF_HUB_OFFLINE=1`` or ``local_files_only=True`` and points ``HF_HOME`` at a temporary folder.
"""

from __future__ import annotations

import gc
import json
import math
import os
import shutil
import subprocess
import sys
import time
import weakref
from pathlib import Path

import pytest
import torch

from sketchmotion.errors import ConfigError, InputError, ModelNotFoundError
from sketchmotion.guidance import GuidanceConfig, SDSGuidance, load_text_to_video
from sketchmotion import pretrained
from sketchmotion.device import default_dtype, resolve_device, resolve_dtype
from sketchmotion.guidance.sds import (
    add_noise,
    augment_frames,
    classifier_free_guidance,
    epsilon_from_prediction,
    frames_to_video_latents,
    latent_surrogate,
    sample_augmentation,
    sds_weight,
    video_latents_to_frames,
)
from sketchmotion import testing as tiny_models
from sketchmotion.testing import TINY_FRAME_SIZE, make_tiny_clip, make_tiny_xclip

PROMPT = "a galloping horse"
COMMIT = "0123456789abcdef0123456789abcdef01234567"


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory) -> Path:
    """The tiny text-to-video model, written by the documented command line."""
    folder = tmp_path_factory.mktemp("models") / "tiny-t2v"
    done = subprocess.run(
        [sys.executable, "-m", "sketchmotion.testing", "tiny-model", str(folder)],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(folder)
    return folder


@pytest.fixture
def offline_env(monkeypatch, tmp_path) -> Path:
    """Offline mode on and an empty Hugging Face home; returns the hub cache folder."""
    home = tmp_path / "hf-home"
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.delenv("HF_HUB_CACHE", raising=False)
    monkeypatch.delenv("HUGGINGFACE_HUB_CACHE", raising=False)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    return home / "hub"


def make_guidance(folder: Path, **config) -> SDSGuidance:
    return SDSGuidance.from_pretrained(folder, PROMPT, device="cpu", config=GuidanceConfig(**config))


def random_frames(count: int = 8, size: int = TINY_FRAME_SIZE, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.rand(count, 3, size, size, generator=generator).requires_grad_(True)


# ---------------------------------------------------------------------------------------------
# Tiny-model factory


def test_tiny_model_has_the_real_layout(tiny_dir):
    index = json.loads((tiny_dir / "model_index.json").read_text())
    assert index["unet"] == ["diffusers", "UNet3DConditionModel"]
    assert index["vae"] == ["diffusers", "AutoencoderKL"]
    assert index["text_encoder"] == ["transformers", "CLIPTextModel"]
    assert index["tokenizer"] == ["transformers", "CLIPTokenizer"]
    for part in ("unet", "vae"):
        assert (tiny_dir / part / "config.json").is_file()
        assert (tiny_dir / part / "diffusion_pytorch_model.safetensors").is_file()
        assert (tiny_dir / part / "diffusion_pytorch_model.fp16.safetensors").is_file()
    assert (tiny_dir / "text_encoder" / "model.fp16.safetensors").is_file()
    assert {p.name for p in (tiny_dir / "tokenizer").iterdir()} >= {"vocab.json", "merges.txt", "tokenizer_config.json"}
    scheduler = json.loads((tiny_dir / "scheduler" / "scheduler_config.json").read_text())
    assert scheduler["beta_schedule"] == "scaled_linear"
    assert (scheduler["beta_start"], scheduler["beta_end"]) == (0.00085, 0.012)
    assert scheduler["num_train_timesteps"] == 1000 and scheduler["prediction_type"] == "epsilon"
    assert pretrained.check_folder(tiny_dir, pretrained.TEXT_TO_VIDEO_LAYOUT) == []


def test_factory_refuses_to_replace_an_unrelated_folder(tmp_path):
    folder = tmp_path / "precious"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="not an empty folder"):
        make_tiny_clip(folder)
    assert (folder / "notes.txt").read_text() == "keep me"
    again = tmp_path / "clip"
    make_tiny_clip(again, seed=1)
    first = (again / "model.safetensors").read_bytes()
    make_tiny_clip(again, seed=2)  # a previous model folder is replaced
    assert (again / "model.safetensors").read_bytes() != first and not (again / "notes.txt").exists()


# ---------------------------------------------------------------------------------------------
# Loader: folders


def test_loader_loads_the_tiny_folder(tiny_dir):
    components = load_text_to_video(tiny_dir, "cpu")
    assert type(components.unet).__name__ == "UNet3DConditionModel"
    assert type(components.vae).__name__ == "AutoencoderKL"
    assert type(components.text_encoder).__name__ == "CLIPTextModel"
    assert type(components.scheduler).__name__ == "DDPMScheduler"
    assert components.dtype == torch.float32 and components.unet.dtype == torch.float32
    assert components.variants == {"unet": None, "vae": None, "text_encoder": None}
    assert not components.unet.training and not any(p.requires_grad for p in components.unet.parameters())
    ids = components.tokenizer("a horse", padding="max_length", max_length=77, return_tensors="pt").input_ids
    assert ids.shape == (1, 77) and ids[0, 0] == components.tokenizer.bos_token_id
    described = components.describe()
    assert described["model"] == str(tiny_dir) and described["revision"] is None
    assert described["versions"]["diffusers"] and described["versions"]["transformers"]
    assert 50_000 < described["parameters"]["unet"] < 300_000


def test_fp16_dtype_uses_the_fp16_variant(tiny_dir):
    components = load_text_to_video(tiny_dir, "cpu", dtype="fp16")
    assert components.variants == {"unet": "fp16", "vae": "fp16", "text_encoder": "fp16"}
    assert components.unet.dtype == torch.float16 and components.text_encoder.dtype == torch.float16
    with pytest.raises(ConfigError, match="variant 'bf16'"):
        load_text_to_video(tiny_dir, "cpu", variant="bf16")


def _copy(tiny_dir: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(tiny_dir, target)
    return target


def test_incomplete_folder_names_the_missing_parts_fast(tiny_dir, tmp_path):
    folder = _copy(tiny_dir, tmp_path)
    for weights in (folder / "vae").glob("*.safetensors"):
        weights.unlink()
    shutil.rmtree(folder / "tokenizer")
    started = time.perf_counter()
    with pytest.raises(ModelNotFoundError) as caught:
        load_text_to_video(folder, "cpu")
    assert time.perf_counter() - started < 2.0
    message = str(caught.value)
    assert "incomplete" in message and str(folder) in message
    assert "vae/ has no weights" in message and "tokenizer/ is missing" in message
    assert "unet/" not in message and "huggingface-cli download" in message


def test_missing_folder_and_wrong_kind_of_model(tiny_dir, tmp_path):
    with pytest.raises(ModelNotFoundError, match="does not exist"):
        pretrained.resolve_model_source(str(tmp_path / "nowhere"))
    with pytest.raises(ConfigError, match="revision"):
        pretrained.resolve_model_source(tiny_dir, revision="main")
    folder = _copy(tiny_dir, tmp_path)
    index = json.loads((folder / "model_index.json").read_text())
    index["unet"] = ["diffusers", "UNet2DConditionModel"]
    (folder / "model_index.json").write_text(json.dumps(index))
    with pytest.raises(InputError, match="UNet2DConditionModel"):
        pretrained.resolve_model_source(folder)


def test_sharded_weights_need_all_their_shards(tmp_path):
    folder = tmp_path / "unet"
    folder.mkdir()
    shards = ["diffusion_pytorch_model-00001-of-00002.safetensors", "diffusion_pytorch_model-00002-of-00002.safetensors"]
    index = {"weight_map": {"a": shards[0], "b": shards[1]}}
    (folder / "diffusion_pytorch_model.safetensors.index.json").write_text(json.dumps(index))
    (folder / shards[0]).write_bytes(b"")
    assert pretrained.folder_weights(folder, "diffusers") == []
    (folder / shards[1]).write_bytes(b"")
    (complete,) = pretrained.folder_weights(folder, "diffusers")
    assert complete.variant is None and complete.format == "safetensors" and len(complete.files) == 3


def test_select_hub_files_downloads_one_weight_set_per_part():
    repo = [
        "README.md", "model_index.json", "scheduler/scheduler_config.json",
        "tokenizer/vocab.json", "tokenizer/merges.txt", "tokenizer/tokenizer_config.json",
        "tokenizer/special_tokens_map.json", "text_encoder/config.json", "text_encoder/pytorch_model.bin",
        "text_encoder/model.fp16.safetensors", "text_encoder/model.safetensors",
    ]
    for part in ("unet", "vae"):
        repo += [f"{part}/config.json"] + [
            f"{part}/diffusion_pytorch_model{variant}.{ext}" for variant in ("", ".fp16") for ext in ("bin", "safetensors")
        ]
    fp16 = pretrained.select_hub_files(repo, pretrained.TEXT_TO_VIDEO_LAYOUT, prefer_fp16=True)
    assert "unet/diffusion_pytorch_model.fp16.safetensors" in fp16 and "text_encoder/model.fp16.safetensors" in fp16
    assert not any(name.endswith(".bin") for name in fp16)
    assert "unet/diffusion_pytorch_model.safetensors" not in fp16 and "README.md" not in fp16
    assert {"model_index.json", "scheduler/scheduler_config.json", "tokenizer/merges.txt", "vae/config.json"} <= set(fp16)
    full = pretrained.select_hub_files(repo, pretrained.TEXT_TO_VIDEO_LAYOUT, prefer_fp16=False)
    assert "unet/diffusion_pytorch_model.safetensors" in full and "text_encoder/model.safetensors" in full
    assert not any(".fp16." in name or name.endswith(".bin") for name in full)
    clip_repo = ["README.md", "config.json", "pytorch_model.bin", "model.safetensors", "tf_model.h5",
                 "flax_model.msgpack", "vocab.json", "merges.txt", "tokenizer.json", "preprocessor_config.json"]
    assert set(pretrained.select_hub_files(clip_repo, pretrained.CLIP_LAYOUT, prefer_fp16=False)) == {
        "config.json", "model.safetensors", "vocab.json", "merges.txt", "tokenizer.json", "preprocessor_config.json"}


# ---------------------------------------------------------------------------------------------
# Loader: hub ids, cache and offline mode


def test_missing_hub_model_offline_fails_fast_with_instructions(offline_env):
    started = time.perf_counter()
    with pytest.raises(ModelNotFoundError) as caught:
        load_text_to_video("damo-vilab/text-to-video-ms-1.7b", "cpu")
    assert time.perf_counter() - started < 2.0
    message = str(caught.value)
    assert "huggingface-cli download ali-vilab/text-to-video-ms-1.7b" in message
    assert "HF_HOME" in message and "--model PATH" in message and str(offline_env) in message


def test_local_files_only_is_offline_without_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path))
    started = time.perf_counter()
    with pytest.raises(ModelNotFoundError, match="not available offline"):
        pretrained.resolve_model_source("someone/no-such-model", local_files_only=True)
    assert time.perf_counter() - started < 2.0


def _no_proxies(monkeypatch) -> None:
    for name in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(name, raising=False)


def _closed_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_unreachable_hub_fails_fast_when_online(monkeypatch, tmp_path):
    """Offline mode off, nothing cached, no network: a 3-s probe, not huggingface_hub's retry loop."""
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path))
    monkeypatch.setenv("HF_ENDPOINT", f"http://127.0.0.1:{_closed_port()}")
    _no_proxies(monkeypatch)
    started = time.perf_counter()
    with pytest.raises(ModelNotFoundError) as caught:
        pretrained.resolve_model_source("ali-vilab/text-to-video-ms-1.7b")
    assert time.perf_counter() - started < 5.0
    message = str(caught.value)
    assert "unreachable" in message and "127.0.0.1" in message and "huggingface-cli download" in message


def test_probe_counts_any_http_answer_as_reachable(monkeypatch):
    import http.server
    import threading

    class NotFound(http.server.BaseHTTPRequestHandler):
        def do_HEAD(self):
            self.send_response(404)
            self.end_headers()

        def log_message(self, *args):
            pass

    _no_proxies(monkeypatch)
    server = http.server.HTTPServer(("127.0.0.1", 0), NotFound)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        assert pretrained.probe_hub(f"http://127.0.0.1:{server.server_port}", timeout=2.0) is None
    finally:
        server.shutdown()
    assert "unreachable" in pretrained.probe_hub(f"http://127.0.0.1:{_closed_port()}", timeout=2.0)


def test_offline_failure_imports_no_model_library(tmp_path):
    """In a fresh interpreter (hub libraries not imported yet) the failure comes before any model library loads."""
    code = (
        "import sys, time; t = time.perf_counter()\n"
        "from sketchmotion.pretrained import load_text_to_video\n"
        "from sketchmotion.errors import ModelNotFoundError\n"
        "try:\n    load_text_to_video('ali-vilab/text-to-video-ms-1.7b', 'cpu')\n"
        "except ModelNotFoundError as e:\n    print('ERR', e)\n"
        "print('SECONDS', time.perf_counter() - t)\n"
        "print('LOADED', [m for m in ('diffusers', 'transformers') if m in sys.modules])\n"
    )
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60).stdout
    assert "ERR" in out and "not in the Hugging Face cache" in out
    assert "LOADED []" in out  # (no wall-time bound here: timings belong to bench/, not to unit tests)


def _fake_cache(cache: Path, repo_id: str, source: Path) -> Path:
    storage = cache / ("models--" + repo_id.replace("/", "--"))
    (storage / "refs").mkdir(parents=True)
    (storage / "refs" / "main").write_text(COMMIT)
    snapshot = storage / "snapshots" / COMMIT
    shutil.copytree(source, snapshot)
    return snapshot


def test_cached_snapshot_is_found_offline_under_old_and_new_names(tiny_dir, offline_env):
    snapshot = _fake_cache(offline_env, "ali-vilab/text-to-video-ms-1.7b", tiny_dir)
    for name in ("ali-vilab/text-to-video-ms-1.7b", "damo-vilab/text-to-video-ms-1.7b"):
        source = pretrained.resolve_model_source(name)
        assert source.from_hub and source.path == snapshot
        assert source.model_id == "ali-vilab/text-to-video-ms-1.7b" and source.revision == COMMIT
    components = load_text_to_video("ali-vilab/text-to-video-ms-1.7b", "cpu")
    assert components.revision == COMMIT and components.describe()["model"] == "ali-vilab/text-to-video-ms-1.7b"


def test_incomplete_cached_snapshot_is_reported(tiny_dir, offline_env):
    snapshot = _fake_cache(offline_env, "ali-vilab/text-to-video-ms-1.7b", tiny_dir)
    shutil.rmtree(snapshot / "unet")
    with pytest.raises(ModelNotFoundError, match=r"incomplete \(unet/ is missing\)"):
        pretrained.resolve_model_source("ali-vilab/text-to-video-ms-1.7b")


def test_devices_and_dtypes():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type in ("cpu", "cuda", "mps")
    if not torch.cuda.is_available():
        assert resolve_device("auto").type != "cuda"
        with pytest.raises(ConfigError, match="CUDA is not available"):
            resolve_device("cuda")
    with pytest.raises(ConfigError):
        resolve_device("tpu")
    assert default_dtype("cpu") == torch.float32 and default_dtype("cuda") == torch.float16
    assert resolve_dtype("auto", "cpu") == torch.float32
    assert resolve_dtype("fp16", "cpu") == torch.float16 and resolve_dtype("bf16", "cpu") == torch.bfloat16
    with pytest.raises(ConfigError, match="unknown dtype"):
        resolve_dtype("int8", "cpu")


# ---------------------------------------------------------------------------------------------
# SDS: pure pieces


def test_latent_surrogate_gradient_is_exactly_the_given_gradient():
    generator = torch.Generator().manual_seed(1)
    latents = torch.randn(1, 4, 8, 8, 8, generator=generator, requires_grad=True)
    gradient = torch.randn(1, 4, 8, 8, 8, generator=generator) * 37.0
    latent_surrogate(latents, gradient).backward()
    assert torch.equal(latents.grad, gradient)


def test_weights_noise_and_prediction_types():
    alpha_bar = torch.tensor([0.9, 0.25])
    assert torch.allclose(sds_weight(alpha_bar), torch.tensor([0.1, 0.75]))
    assert torch.allclose(sds_weight(alpha_bar, "sqrt(1-alpha_bar)"), torch.tensor([0.1, 0.75]).sqrt())
    assert torch.equal(sds_weight(alpha_bar, "uniform"), torch.ones(2))
    with pytest.raises(ConfigError):
        sds_weight(alpha_bar, "snr")
    generator = torch.Generator().manual_seed(2)
    latents, noise = torch.randn(2, 4, 3, 3, generator=generator), torch.randn(2, 4, 3, 3, generator=generator)
    ab = alpha_bar.view(2, 1, 1, 1)
    noisy = add_noise(latents, noise, ab)
    velocity = ab.sqrt() * noise - (1 - ab).sqrt() * latents
    assert torch.allclose(epsilon_from_prediction(velocity, noisy, ab, "v_prediction"), noise, atol=1e-5)
    assert torch.allclose(epsilon_from_prediction(latents, noisy, ab, "sample"), noise, atol=1e-5)
    assert torch.equal(classifier_free_guidance(torch.zeros(2), torch.ones(2), 30.0), torch.full((2,), 30.0))
    video = frames_to_video_latents(latents)
    assert video.shape == (1, 4, 2, 3, 3) and torch.equal(video[0, :, 1], latents[1])
    assert torch.equal(video_latents_to_frames(video), latents)


def test_identity_augmentation_keeps_the_frames():
    frames = random_frames(2, 32).detach()
    matrix = sample_augmentation(32, 32, 32, perspective=0.0, crop_scale=(1.0, 1.0))
    assert torch.allclose(matrix, torch.eye(3), atol=1e-6)
    assert torch.allclose(augment_frames(frames, matrix, 32), frames, atol=1e-5)


def test_same_augmentation_for_all_frames_white_fill():
    generator = torch.Generator().manual_seed(3)
    matrix = sample_augmentation(64, 64, 64, perspective=0.5, crop_scale=(0.4, 1.0), generator=generator)
    pattern = random_frames(1, 64).detach()
    frames = torch.cat([pattern.expand(6, -1, -1, -1), random_frames(2, 64, seed=5).detach()])
    out = augment_frames(frames, matrix, 64)
    assert out.shape == (8, 3, 64, 64)
    assert all(torch.equal(out[0], out[index]) for index in range(1, 6))
    assert torch.equal(augment_frames(frames[6:7], matrix, 64), out[6:7])
    assert not torch.allclose(out[0], pattern[0], atol=1e-2)  # it did something
    white = augment_frames(torch.ones(2, 3, 64, 64), matrix, 64)
    assert torch.allclose(white, torch.ones_like(white), atol=1e-6)
    other = sample_augmentation(64, 64, 64, generator=torch.Generator().manual_seed(4))
    assert not torch.allclose(other, matrix)
    # Perspective alone (full crop) pulls the corners inward: white fill appears at the border only.
    squeeze = sample_augmentation(64, 64, 64, perspective=0.5, crop_scale=(1.0, 1.0), generator=torch.Generator().manual_seed(5))
    black = augment_frames(torch.zeros(1, 3, 64, 64), squeeze, 64)
    assert black[0, :, 28:36, 28:36].max() < 1e-6 and (black > 0.5).float().mean() > 0.02


def test_config_validation():
    with pytest.raises(ConfigError, match="t_min < t_max"):
        GuidanceConfig(t_min=900, t_max=100)
    with pytest.raises(ConfigError, match="weighting"):
        GuidanceConfig(weighting="snr")
    with pytest.raises(ConfigError, match="crop_scale"):
        GuidanceConfig(crop_scale=(0.0, 1.0))
    assert GuidanceConfig(crop_scale=[0.5, 1.0]).crop_scale == (0.5, 1.0)


# ---------------------------------------------------------------------------------------------
# SDS through the tiny model


def test_text_embeddings_once_then_text_encoder_released(tiny_dir):
    components = load_text_to_video(tiny_dir, "cpu")
    encoder = weakref.ref(components.text_encoder)
    guidance = SDSGuidance(components, PROMPT)
    gc.collect()
    assert components.text_encoder is None and encoder() is None
    assert guidance.text_embeddings.shape == (2, 77, 32)
    assert not torch.allclose(guidance.text_embeddings[0], guidance.text_embeddings[1])
    with pytest.raises(ConfigError, match="released"):
        SDSGuidance(components, "another prompt")
    kept = load_text_to_video(tiny_dir, "cpu")
    SDSGuidance(kept, PROMPT, config=GuidanceConfig(keep_text_encoder=True))
    assert kept.text_encoder is not None


def test_t_max_beyond_the_schedule_is_refused(tiny_dir):
    with pytest.raises(ConfigError, match="training timesteps"):
        make_guidance(tiny_dir, t_max=1200)


def test_latent_gradient_is_weighted_guided_noise_residual(tiny_dir):
    guidance = make_guidance(tiny_dir)
    generator = torch.Generator().manual_seed(6)
    latents = torch.randn(1, 4, 8, 8, 8, generator=generator)
    noise = torch.randn(1, 4, 8, 8, 8, generator=generator)
    t = torch.tensor([400])
    gradient, _ = guidance.latent_gradient(latents, t, noise, 30.0)
    # Reference written out: separate UNet calls for the two branches (batch 1 vs 2 differs ~1e-6,
    # amplified by the guidance scale).
    ab = guidance.scheduler.alphas_cumprod[400].float()
    noisy = ab.sqrt() * latents + (1 - ab).sqrt() * noise
    uncond_emb, cond_emb = guidance.text_embeddings.chunk(2)
    with torch.no_grad():
        eps_u = guidance.unet(noisy, t, encoder_hidden_states=uncond_emb).sample
        eps_c = guidance.unet(noisy, t, encoder_hidden_states=cond_emb).sample
    expected = (1 - ab) * (eps_u + 30.0 * (eps_c - eps_u) - noise)
    assert torch.allclose(gradient, expected, atol=1e-4, rtol=1e-4)
    conditional, _ = guidance.latent_gradient(latents, t, noise, 1.0)
    assert torch.allclose(conditional, (1 - ab) * (eps_c - noise), atol=1e-5)
    swapped = (1 - ab) * (eps_u - noise)  # would match if the batch order [uncond, cond] were swapped
    assert not torch.allclose(conditional, swapped, atol=1e-3)


def _reference_frame_gradient(guidance: SDSGuidance, frames: torch.Tensor, draws) -> torch.Tensor:
    """Plain autograd through one graph: augment, encode all frames with gradient, surrogate."""
    frames = frames.detach().requires_grad_(True)
    augmented = guidance.prepare_frames(frames, draws)
    latents = guidance.encode(augmented, draws.posterior_noise)
    gradient, _ = guidance.latent_gradient(frames_to_video_latents(latents.detach()), draws.timestep, draws.noise, 30.0)
    latent_surrogate(latents, video_latents_to_frames(gradient)).backward()
    return frames.grad


def test_chunked_reencoding_gives_the_unchunked_gradient(tiny_dir):
    frames = random_frames(8)
    gradients = {}
    for chunk in (8, 3, 1):
        guidance = make_guidance(tiny_dir, vae_chunk=chunk)
        draws = guidance.sample_draws(frames, torch.Generator().manual_seed(7))
        frames.grad = None
        guidance.guide(frames, draws, 30.0).loss.backward()
        gradients[chunk] = frames.grad.clone()
    reference = _reference_frame_gradient(guidance, frames, draws)
    assert reference.abs().max() > 0
    for chunk, gradient in gradients.items():
        assert (gradient - reference).abs().max() < 1e-5, chunk


def test_step_gradient_reaches_frames_and_is_finite(tiny_dir):
    guidance = make_guidance(tiny_dir)
    frames = random_frames(8)
    result = guidance(frames, 0, generator=torch.Generator().manual_seed(8))
    result.loss.backward()
    assert set(result.terms) == {"sds", "t", "sds_grad"}
    assert 50 <= result.terms["t"] < 950 and result.terms["t"] == int(result.terms["t"])
    assert math.isclose(result.loss.item(), result.terms["sds"], rel_tol=1e-6)
    assert torch.isfinite(frames.grad).all() and frames.grad.abs().sum() > 0
    # Frames smaller than the model's size are resized to it (64 px) before encoding.
    small = random_frames(2, 32)
    guidance(small, 0, generator=torch.Generator().manual_seed(9)).loss.backward()
    assert small.grad.shape == small.shape and torch.isfinite(small.grad).all()


def test_guidance_scale_argument_changes_the_gradient(tiny_dir):
    guidance = make_guidance(tiny_dir, augment=False)
    frames = random_frames(4)
    grads = []
    for scale in (30.0, 40.0):
        frames.grad = None
        guidance(frames, 0, guidance_scale=scale, generator=torch.Generator().manual_seed(10)).loss.backward()
        grads.append(frames.grad.clone())
    assert not torch.allclose(grads[0], grads[1])


def test_seeded_generator_makes_steps_reproducible(tiny_dir):
    guidance = make_guidance(tiny_dir)
    frames = random_frames(8)
    runs = []
    for seed in (11, 11, 12):
        frames.grad = None
        result = guidance(frames, 0, generator=torch.Generator().manual_seed(seed))
        result.loss.backward()
        runs.append((result.terms, frames.grad.clone()))
    assert runs[0][0] == runs[1][0] and torch.equal(runs[0][1], runs[1][1])
    assert not torch.equal(runs[0][1], runs[2][1])


def test_timesteps_cover_the_configured_range(tiny_dir):
    guidance = make_guidance(tiny_dir, augment=False, t_min=100, t_max=110)
    frames = torch.zeros(1, 3, 64, 64)
    generator = torch.Generator().manual_seed(13)
    drawn = {int(guidance.sample_draws(frames, generator).timestep) for _ in range(200)}
    assert drawn == set(range(100, 110))


def test_fp16_model_gives_float32_finite_frame_gradients(tiny_dir):
    guidance = SDSGuidance.from_pretrained(tiny_dir, PROMPT, device="cpu", dtype="fp16")
    assert guidance.dtype == torch.float16 and guidance.text_embeddings.dtype == torch.float16
    frames = random_frames(4)
    guidance(frames, 0, generator=torch.Generator().manual_seed(14)).loss.backward()
    assert frames.grad.dtype == torch.float32 and torch.isfinite(frames.grad).all() and frames.grad.abs().sum() > 0


# ---------------------------------------------------------------------------------------------
# Tiny CLIP / X-CLIP for the evaluation


def test_tiny_clip_loads_through_the_loader(tmp_path):
    folder = tmp_path / "clip"
    assert tiny_models.main(["tiny-clip", str(folder)]) == 0
    model, processor = pretrained.load_clip(folder, "cpu")
    assert type(model).__name__ == "CLIPModel" and type(processor).__name__ == "CLIPProcessor"
    assert list(processor.image_processor.image_mean) == pytest.approx([0.48145466, 0.4578275, 0.40821073])
    image = (torch.rand(100, 120, 3, generator=torch.Generator().manual_seed(15)) * 255).to(torch.uint8).numpy()
    inputs = processor(images=[image, image], return_tensors="pt")
    assert inputs["pixel_values"].shape == (2, 3, 224, 224)
    with torch.no_grad():
        features = model.get_image_features(pixel_values=inputs["pixel_values"])
    features = getattr(features, "pooler_output", features)
    assert torch.isfinite(features).all()
    assert torch.nn.functional.cosine_similarity(features[0], features[1], dim=0) > 0.9999
    assert pretrained.load_eval_model("clip", folder, "cpu").source.describe()["model"] == str(folder)


def test_tiny_xclip_loads_through_the_loader(tmp_path):
    folder = make_tiny_xclip(tmp_path / "xclip")
    model, processor = pretrained.load_xclip(folder, "cpu")
    assert type(model).__name__ == "XCLIPModel" and type(processor).__name__ == "XCLIPProcessor"
    assert list(processor.image_processor.image_mean) == pytest.approx([0.485, 0.456, 0.406])
    frames = [(torch.rand(64, 64, 3, generator=torch.Generator().manual_seed(k)) * 255).to(torch.uint8).numpy() for k in range(8)]
    inputs = processor(text=["a horse", "a dog"], videos=[frames], return_tensors="pt", padding="max_length")
    assert inputs["pixel_values"].shape == (1, 8, 3, 224, 224)
    with torch.no_grad():
        out = model(**inputs)
    assert out.logits_per_video.shape == (1, 2) and torch.isfinite(out.logits_per_video).all()
    from transformers import XCLIPProcessor  # the folder is standard: transformers reads it offline too

    assert XCLIPProcessor.from_pretrained(folder, local_files_only=True).tokenizer.model_max_length == 77


def test_missing_clip_offline_names_the_clip_option(offline_env):
    with pytest.raises(ModelNotFoundError, match="--clip-model PATH"):
        pretrained.load_clip(device="cpu")
