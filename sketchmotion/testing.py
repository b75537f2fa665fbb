"""Tiny randomly initialised models in the real folder layouts, for tests and demos without weights.

Like diffusers' ``get_dummy_components``, but written to disk with ``save_pretrained`` so that
tests load them through :mod:`sketchmotion.pretrained`, the path a user's model takes::

    python -m sketchmotion.testing tiny-model DIR [--family modelscope|animatediff|wan]   # text-to-video (64 px frames)
    python -m sketchmotion.testing tiny-clip DIR     # CLIP (224 px input, CLIP normalisation)
    python -m sketchmotion.testing tiny-xclip DIR    # X-CLIP (8 frames, ImageNet normalisation)

and the training commands of the shipped toy models (``train-toy-prior``, ``refine-toy-decoder``,
``finetune-toy-prior``; the toy judges' ``train-toy-clip`` and ``train-toy-xclip``).

The tokenizers are built in memory from a byte-level vocabulary (every byte, with and without
CLIP's ``</w>`` end-of-word mark, no merges; for Wan's UMT5 a fast tokenizer of the same bytes),
so nothing is downloaded. Outputs are random: these
models test plumbing, shapes, gradients and determinism, never quality.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import torch

from .errors import InputError
from .io import atomic_dir

TINY_FRAME_SIZE = 64
"""Native frame side (px) of the tiny text-to-video model: UNet sample_size 8 x VAE factor 8."""

_TOKENIZER_MAX_LENGTH = 77
_TEXT_WIDTH = 32
_README = (
    "# Tiny random {kind}\n\nWritten by `python -m sketchmotion.testing {command}` (seed {seed}) for tests.\n"
    "Randomly initialised: it exercises loading, shapes and gradients, not quality.\n"
)


def byte_level_vocab() -> dict[str, int]:
    """CLIP-style byte-level vocabulary: 2 special tokens, then the 256 byte symbols, then each with ``</w>``.

    The byte symbols are GPT-2's printable stand-ins (printable Latin-1 bytes map to themselves,
    the others to code points from 256 up), so any UTF-8 text tokenizes without unknown tokens.
    """
    printable = set(range(ord("!"), ord("~") + 1)) | set(range(ord("¡"), ord("¬") + 1)) | set(range(ord("®"), ord("ÿ") + 1))
    symbols, extra = [], 0
    for byte in range(256):
        if byte in printable:
            symbols.append(chr(byte))
        else:
            symbols.append(chr(256 + extra))
            extra += 1
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for symbol in symbols + [symbol + "</w>" for symbol in symbols]:
        vocab[symbol] = len(vocab)
    return vocab


def tiny_tokenizer() -> Any:
    """A working ``CLIPTokenizer`` (514 tokens, ``model_max_length`` 77) built offline."""
    from transformers import CLIPTokenizer

    return CLIPTokenizer(vocab=byte_level_vocab(), merges=[], model_max_length=_TOKENIZER_MAX_LENGTH)


def _text_config() -> dict[str, Any]:
    return dict(
        vocab_size=len(byte_level_vocab()), hidden_size=_TEXT_WIDTH, intermediate_size=64, num_hidden_layers=2,
        num_attention_heads=4, max_position_embeddings=_TOKENIZER_MAX_LENGTH, bos_token_id=0, eos_token_id=1,
        pad_token_id=1,
    )


def _save_tokenizer(tokenizer: Any, folder: Path, *, vocab_files_only: bool = False) -> None:
    """``save_pretrained`` plus ``vocab.json`` / ``merges.txt`` as the real CLIP repositories ship them."""
    tokenizer.save_pretrained(folder)
    (folder / "vocab.json").write_text(json.dumps(tokenizer.get_vocab(), ensure_ascii=False))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    if vocab_files_only:  # the ModelScope repository's tokenizer/ has no tokenizer.json
        (folder / "tokenizer.json").unlink()


def _save_fp16_variant(model: torch.nn.Module, path: Path) -> None:
    """The ``variant="fp16"`` weights file of ``model`` (what ``save_pretrained(variant="fp16")`` writes
    for a half-precision model, without casting the model itself)."""
    from safetensors.torch import save_file

    state = {name: tensor.detach().to(torch.float16).contiguous() for name, tensor in model.state_dict().items()}
    save_file(state, str(path), metadata={"format": "pt"})


def _check_target(directory: Path, marker: str) -> None:
    """Refuse to replace a non-empty folder that is not a previous model of this kind."""
    if directory.exists() and (not directory.is_dir() or (any(directory.iterdir()) and not (directory / marker).is_file())):
        raise InputError(f"{directory} exists and is not an empty folder or a model folder; choose another path")


def _write_readme(folder: Path, kind: str, command: str, seed: int) -> None:
    (folder / "README.md").write_text(_README.format(kind=kind, command=command, seed=seed))


def make_tiny_text_to_video(directory: str | Path, seed: int = 0) -> Path:
    """Write a tiny ModelScope-style text-to-video model (~0.1 M UNet3D, ~25 k VAE) to ``directory``.

    Layout as ``ali-vilab/text-to-video-ms-1.7b``: ``model_index.json``, ``unet/``, ``vae/``,
    ``text_encoder/`` (each ``config.json`` + safetensors, plus ``.fp16`` variants), ``tokenizer/``
    (``vocab.json`` + ``merges.txt``), ``scheduler/`` (ModelScope's DDIM config: scaled-linear betas
    0.00085-0.012, 1000 steps, epsilon prediction). The VAE has 4 blocks (frames / 8, like the real
    one) and the UNet's ``sample_size`` is 8, so its native frames are :data:`TINY_FRAME_SIZE` px.
    The global torch RNG is left untouched. Returns the folder.
    """
    from diffusers import DDIMScheduler, UNet3DConditionModel
    from diffusers import __version__ as diffusers_version
    from transformers import CLIPTextConfig, CLIPTextModel

    from .pretrained import quiet_progress_bars

    directory = Path(directory)
    _check_target(directory, "model_index.json")
    with torch.random.fork_rng(devices=[]), quiet_progress_bars(), atomic_dir(directory) as tmp:
        torch.manual_seed(seed)
        unet = UNet3DConditionModel(
            sample_size=TINY_FRAME_SIZE // 8, in_channels=4, out_channels=4,
            down_block_types=("CrossAttnDownBlock3D", "DownBlock3D"), up_block_types=("UpBlock3D", "CrossAttnUpBlock3D"),
            block_out_channels=(8, 16), layers_per_block=1, norm_num_groups=4,
            cross_attention_dim=_TEXT_WIDTH, attention_head_dim=4,
        )
        vae = _tiny_vae()
        text_encoder = CLIPTextModel(CLIPTextConfig(**_text_config()))
        for name, model, weights in (
            ("unet", unet, "diffusion_pytorch_model"), ("vae", vae, "diffusion_pytorch_model"),
            ("text_encoder", text_encoder, "model"),
        ):
            model.save_pretrained(tmp / name)
            _save_fp16_variant(model, tmp / name / f"{weights}.fp16.safetensors")
        _save_tokenizer(tiny_tokenizer(), tmp / "tokenizer", vocab_files_only=True)
        DDIMScheduler(**_DDIM_CONFIG).save_pretrained(tmp / "scheduler")
        index = {
            "_class_name": "TextToVideoSDPipeline",
            "_diffusers_version": diffusers_version,
            "scheduler": ["diffusers", "DDIMScheduler"],
            "text_encoder": ["transformers", "CLIPTextModel"],
            "tokenizer": ["transformers", "CLIPTokenizer"],
            "unet": ["diffusers", "UNet3DConditionModel"],
            "vae": ["diffusers", "AutoencoderKL"],
        }
        (tmp / "model_index.json").write_text(json.dumps(index, indent=2) + "\n")
        _write_readme(tmp, "text-to-video model", "tiny-model", seed)
    return directory


_DDIM_CONFIG = dict(
    num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
    clip_sample=False, set_alpha_to_one=False, steps_offset=1, prediction_type="epsilon",
)


def _write_index(folder: Path, pipeline: str, parts: dict[str, tuple[str, str]]) -> None:
    from diffusers import __version__ as diffusers_version

    index = {"_class_name": pipeline, "_diffusers_version": diffusers_version, **{k: list(v) for k, v in sorted(parts.items())}}
    (folder / "model_index.json").write_text(json.dumps(index, indent=2) + "\n")


def make_tiny_animatediff(directory: str | Path, seed: int = 0) -> Path:
    """Write a tiny AnimateDiff model (SD-1.5-style UNet2D + a motion adapter, ~0.2 M) to ``directory``.

    Layout of ``AnimateDiffPipeline.save_pretrained``: ``model_index.json``, ``unet/`` (the combined
    ``UNetMotionModel``), ``motion_adapter/``, ``vae/`` (4 blocks: frames / 8), ``text_encoder/``
    (CLIP), ``tokenizer/``, ``scheduler/`` (DDIM, epsilon). Motion modules take up to 32 frames;
    native frames :data:`TINY_FRAME_SIZE` px. The global torch RNG is left untouched.
    """
    from diffusers import DDIMScheduler, MotionAdapter, UNet2DConditionModel, UNetMotionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    from .pretrained import quiet_progress_bars

    directory = Path(directory)
    _check_target(directory, "model_index.json")
    with torch.random.fork_rng(devices=[]), quiet_progress_bars(), atomic_dir(directory) as tmp:
        torch.manual_seed(seed)
        unet2d = UNet2DConditionModel(
            sample_size=TINY_FRAME_SIZE // 8, in_channels=4, out_channels=4,
            down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"), up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
            block_out_channels=(8, 16), layers_per_block=1, norm_num_groups=4, cross_attention_dim=_TEXT_WIDTH,
            attention_head_dim=4,
        )
        adapter = MotionAdapter(
            block_out_channels=(8, 16), motion_layers_per_block=1, motion_num_attention_heads=2,
            motion_norm_num_groups=4, motion_max_seq_length=32, use_motion_mid_block=False,
        )
        unet = UNetMotionModel.from_unet2d(unet2d, adapter)
        vae = _tiny_vae()
        text_encoder = CLIPTextModel(CLIPTextConfig(**_text_config()))
        for name, model in (("unet", unet), ("motion_adapter", adapter), ("vae", vae), ("text_encoder", text_encoder)):
            model.save_pretrained(tmp / name)
        _save_tokenizer(tiny_tokenizer(), tmp / "tokenizer", vocab_files_only=True)
        DDIMScheduler(**_DDIM_CONFIG).save_pretrained(tmp / "scheduler")
        _write_index(tmp, "AnimateDiffPipeline", {
            "scheduler": ("diffusers", "DDIMScheduler"), "text_encoder": ("transformers", "CLIPTextModel"),
            "tokenizer": ("transformers", "CLIPTokenizer"), "unet": ("diffusers", "UNetMotionModel"),
            "motion_adapter": ("diffusers", "MotionAdapter"), "vae": ("diffusers", "AutoencoderKL"),
        })
        _write_readme(tmp, "AnimateDiff text-to-video model", "tiny-model --family animatediff", seed)
    return directory


def tiny_t5_tokenizer() -> Any:
    """A working fast tokenizer for the tiny UMT5 encoder (byte-level, 258 tokens, ``model_max_length``
    512, pad 0 / eos 1 as T5's), built offline with the ``tokenizers`` library."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    vocab = {"<pad>": 0, "</s>": 1}
    for symbol in byte_level_vocab():
        if not symbol.startswith("<|") and not symbol.endswith("</w>"):
            vocab[symbol] = len(vocab)
    backend = Tokenizer(models.BPE(vocab=vocab, merges=[], unk_token=None))
    backend.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    backend.decoder = decoders.ByteLevel()
    return PreTrainedTokenizerFast(
        tokenizer_object=backend, pad_token="<pad>", eos_token="</s>", model_max_length=512, padding_side="right"
    )


def make_tiny_wan(directory: str | Path, seed: int = 0) -> Path:
    """Write a tiny Wan 2.1-style model (``WanTransformer3DModel`` ~30 k, causal 3-D VAE, UMT5) to ``directory``.

    Layout of ``Wan-AI/Wan2.1-T2V-1.3B-Diffusers``: ``model_index.json`` (``WanPipeline``),
    ``transformer/``, ``vae/`` (``AutoencoderKLWan``: 8x spatial, 4x temporal compression, 16
    latent channels with per-channel ``latents_mean`` / ``latents_std``), ``text_encoder/``
    (``UMT5EncoderModel``), ``tokenizer/`` (a fast tokenizer), ``scheduler/`` (UniPC with flow
    sigmas, flow prediction, shift 3, as Wan ships). Frames: ``4k + 1``; native clip 9 frames of
    32 px (recorded in ``sketchmotion.json``: the causal VAE's 3-D convolutions are the slowest
    part of a CPU step, so the tiny one works on the smallest frames that still give 2 x 2 tokens).
    """
    from diffusers import AutoencoderKLWan, UniPCMultistepScheduler, WanTransformer3DModel
    from transformers import UMT5Config, UMT5EncoderModel

    from .pretrained import DEFAULTS_FILE, quiet_progress_bars

    directory = Path(directory)
    _check_target(directory, "model_index.json")
    with torch.random.fork_rng(devices=[]), quiet_progress_bars(), atomic_dir(directory) as tmp:
        torch.manual_seed(seed)
        transformer = WanTransformer3DModel(
            patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=8, in_channels=16, out_channels=16,
            text_dim=_TEXT_WIDTH, freq_dim=32, ffn_dim=32, num_layers=2, cross_attn_norm=True,
            qk_norm="rms_norm_across_heads", rope_max_seq_len=32,
        )
        vae = AutoencoderKLWan(base_dim=4, z_dim=16, dim_mult=[1, 1, 1, 1], num_res_blocks=1,
                               temperal_downsample=[False, True, True])
        tokenizer = tiny_t5_tokenizer()
        text_encoder = UMT5EncoderModel(UMT5Config(
            vocab_size=len(tokenizer), d_model=_TEXT_WIDTH, d_kv=8, d_ff=64, num_layers=2, num_heads=4,
            relative_attention_num_buckets=8, pad_token_id=0, eos_token_id=1, decoder_start_token_id=0,
        ))
        for name, model in (("transformer", transformer), ("vae", vae), ("text_encoder", text_encoder)):
            model.save_pretrained(tmp / name)
        tokenizer.save_pretrained(tmp / "tokenizer")
        UniPCMultistepScheduler(
            num_train_timesteps=1000, prediction_type="flow_prediction", use_flow_sigmas=True, flow_shift=3.0,
        ).save_pretrained(tmp / "scheduler")
        _write_index(tmp, "WanPipeline", {
            "scheduler": ("diffusers", "UniPCMultistepScheduler"), "text_encoder": ("transformers", "UMT5EncoderModel"),
            "tokenizer": ("transformers", "PreTrainedTokenizerFast"), "transformer": ("diffusers", "WanTransformer3DModel"),
            "vae": ("diffusers", "AutoencoderKLWan"),
        })
        (tmp / DEFAULTS_FILE).write_text(json.dumps({"num_frames": 9, "size": TINY_FRAME_SIZE // 2}, indent=2) + "\n")
        _write_readme(tmp, "Wan text-to-video model", "tiny-model --family wan", seed)
    return directory


def _tiny_vae() -> Any:
    from diffusers import AutoencoderKL

    return AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=4, sample_size=TINY_FRAME_SIZE,
        down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4,
        block_out_channels=(8, 8, 8, 8), layers_per_block=1, norm_num_groups=4,
    )


TINY_FAMILIES = ("modelscope", "animatediff", "wan")
"""Families :func:`make_tiny_model` writes (``tiny-model --family``)."""


def make_tiny_model(directory: str | Path, seed: int = 0, family: str = "modelscope") -> Path:
    """A tiny random text-to-video model of ``family`` in its real folder layout (see the makers)."""
    makers = {"modelscope": make_tiny_text_to_video, "animatediff": make_tiny_animatediff, "wan": make_tiny_wan}
    if family not in makers:
        raise InputError(f"unknown family {family!r}; choose one of {', '.join(TINY_FAMILIES)}")
    return makers[family](directory, seed=seed)


def _vision_config(**extra: Any) -> dict[str, Any]:
    return dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=4,
                image_size=224, patch_size=32, **extra)


def make_tiny_clip(directory: str | Path, seed: int = 0) -> Path:
    """Write a tiny CLIP model (~0.16 M parameters) with tokenizer and image processor to ``directory``.

    Real layout of ``openai/clip-vit-base-patch32``: ``config.json``, ``model.safetensors``,
    tokenizer files and ``preprocessor_config.json`` (224 px, CLIP mean/std), so
    ``CLIPProcessor.from_pretrained(directory)`` and :func:`~sketchmotion.pretrained.load_clip`
    work offline. Returns the folder.
    """
    from transformers import CLIPConfig, CLIPModel

    from .pretrained import quiet_progress_bars

    directory = Path(directory)
    _check_target(directory, "config.json")
    with torch.random.fork_rng(devices=[]), quiet_progress_bars(), atomic_dir(directory) as tmp:
        torch.manual_seed(seed)
        config = CLIPConfig(text_config=_text_config(), vision_config=_vision_config(), projection_dim=32)
        CLIPModel(config).save_pretrained(tmp)
        _save_tokenizer(tiny_tokenizer(), tmp)
        _image_processor("CLIPImageProcessorPil", "CLIPImageProcessor")(
            size={"shortest_edge": 224}, crop_size={"height": 224, "width": 224},
            image_mean=[0.48145466, 0.4578275, 0.40821073], image_std=[0.26862954, 0.26130258, 0.27577711],
        ).save_pretrained(tmp)
        _write_readme(tmp, "CLIP model", "tiny-clip", seed)
    return directory


def make_tiny_xclip(directory: str | Path, seed: int = 0) -> Path:
    """Write a tiny X-CLIP model (~0.19 M parameters, 8 frames) with its processor to ``directory``.

    Real layout of ``microsoft/xclip-base-patch32``; the image processor is VideoMAE's at 224 px
    with ImageNet mean/std (X-CLIP's own normalisation). ``mit_hidden_size == projection_dim`` as
    X-CLIP requires. Returns the folder.
    """
    from transformers import XCLIPConfig, XCLIPModel

    from .pretrained import quiet_progress_bars

    directory = Path(directory)
    _check_target(directory, "config.json")
    with torch.random.fork_rng(devices=[]), quiet_progress_bars(), atomic_dir(directory) as tmp:
        torch.manual_seed(seed)
        config = XCLIPConfig(
            text_config=_text_config(),
            vision_config=_vision_config(num_frames=8, mit_hidden_size=32, mit_intermediate_size=64,
                                         mit_num_hidden_layers=1, mit_num_attention_heads=4),
            projection_dim=32, prompt_layers=1, prompt_num_attention_heads=4,
        )
        XCLIPModel(config).save_pretrained(tmp)
        _save_tokenizer(tiny_tokenizer(), tmp)
        _image_processor("VideoMAEImageProcessorPil", "VideoMAEImageProcessor")(
            size={"shortest_edge": 224}, crop_size={"height": 224, "width": 224},
            image_mean=[0.485, 0.456, 0.406], image_std=[0.229, 0.224, 0.225],
        ).save_pretrained(tmp)
        _write_readme(tmp, "X-CLIP model", "tiny-xclip", seed)
    return directory


def _image_processor(pil_name: str, fallback: str) -> Any:
    import transformers

    return getattr(transformers, pil_name, None) or getattr(transformers, fallback)


_FACTORIES = {
    "tiny-model": (make_tiny_model, "a tiny text-to-video model (--family modelscope|animatediff|wan)"),
    "tiny-clip": (make_tiny_clip, "a tiny CLIP model with its processor"),
    "tiny-xclip": (make_tiny_xclip, "a tiny X-CLIP model with its processor"),
}


def toy_model_path() -> Path:
    """The folder of the shipped toy prior (what ``--model toy`` loads): a learned, not random,
    ModelScope-layout text-to-video model that knows :data:`sketchmotion.toy_prior.vocabulary.PROMPTS`."""
    from .pretrained.toy import TOY_MODEL_DIR

    return TOY_MODEL_DIR


def _train_config(args: argparse.Namespace, **defaults: Any):
    """The run's :class:`~.toy_prior.train.TrainConfig`: ``defaults`` under the options given; with
    ``--resume``, the stopped run's own config under the options given (``--minutes`` may change;
    another difference is refused by the run)."""
    from dataclasses import replace

    from .toy_prior.train import TrainConfig, saved_config

    if args.threads:
        torch.set_num_threads(args.threads)
    given = {name: getattr(args, name) for name in ("steps", "lr", "warmup", "local_weight", "local_amplitude_floor", "shadow_fraction", "eval_every", "eval_clips", "batch", "checkpoint_every") if getattr(args, name) is not None}
    if args.clips is not None:
        given["train_clips"] = args.clips
    if args.sources:
        given["sources"] = list(args.sources)
    if args.resume:
        return replace(saved_config(args.directory), minutes=args.minutes, **given)
    sources = [str(folder) for folder in _default_toy_sources()]  # unless --sources names others (in given)
    return TrainConfig(seed=args.seed, minutes=args.minutes, **{"sources": sources, **defaults, **given})


def _train_toy_prior(args: argparse.Namespace) -> Path:
    from .toy_prior.train import train_toy_prior

    init = {} if args.init is None or args.resume else {"init": str(_toy_folder(args.init))}
    return train_toy_prior(args.directory, _train_config(args, **init), resume=args.resume, until_step=args.until_step)


def _refine_toy_decoder(args: argparse.Namespace) -> Path:
    from .toy_prior.train import refine_toy_decoder

    sources = args.sources or [str(folder) for folder in _default_toy_sources()]
    if args.threads:
        torch.set_num_threads(args.threads)
    source = _toy_folder(args.source)
    return refine_toy_decoder(source, args.directory, sources=sources, steps=args.steps, clips=args.clips, seed=args.seed)


def _finetune_toy_prior(args: argparse.Namespace) -> Path:
    from .toy_prior.train import train_toy_prior

    init = {} if args.resume else {"init": str(_toy_folder(args.source))}
    config = _train_config(args, **init, **FINETUNE_DEFAULTS)
    return train_toy_prior(args.directory, config, resume=args.resume, until_step=args.until_step)


FINETUNE_DEFAULTS = {"steps": 2000, "lr": 1e-3, "warmup": 50, "train_clips": 10000}
"""``finetune-toy-prior``'s settings where the user gave none (``train-toy-prior --init`` with these)."""


def _merge_toy_priors(args: argparse.Namespace) -> Path:
    from .toy_prior.merge import merge_toy_priors
    from .toy_prior.train import portable_path

    if args.threads:
        torch.set_num_threads(args.threads)
    sources = args.sources or [str(folder) for folder in _default_toy_sources()]
    a, b = _toy_folder(args.source), _toy_folder(args.other)
    command = (f"python -m sketchmotion.testing merge-toy-priors OUT --from {portable_path(str(a))} "
               f"--with {portable_path(str(b))} --weight {args.weight:g}")
    return merge_toy_priors(a, b, args.directory, weight=args.weight, sources=sources, eval_clips=args.eval_clips,
                            seed=args.seed, command=command)


def _train_toy_judge(args: argparse.Namespace) -> Path | None:
    from .toy_judges.train import clip_config, train_judge, xclip_config

    sources = args.sources or [str(folder) for folder in _default_toy_sources()]
    make = clip_config if args.command == "train-toy-clip" else xclip_config
    given = {key: value for key, value in (("steps", args.steps), ("train_clips", args.clips)) if value is not None}
    config = make(seed=args.seed, minutes=args.minutes, sources=sources, **given)
    if args.threads:
        torch.set_num_threads(args.threads)
    return train_judge(args.directory, config, resume=args.resume, until_step=args.until_step)


def _toy_folder(name: str) -> Path:
    """``--from``: ``toy`` (the shipped prior) or a trained toy-layout folder; a one-line error otherwise."""
    source = toy_model_path() if str(name) == "toy" else Path(name)
    if not (source / "sketchmotion.json").is_file() or not (source / "vae").is_dir():
        raise InputError(f"{source} is not a toy-prior folder (it needs vae/ and sketchmotion.json)")
    return source


def _default_toy_sources() -> list[Path]:
    """``examples/`` of this checkout, and the shared corpus beside it when present (LiveSketch's
    sketches and the two icon sets: outline and filled)."""
    root = Path(__file__).resolve().parent.parent
    corpus = root.parent / "shared" / "sketches"
    folders = (root / "examples", corpus / "livesketch", corpus / "heroicons-outline", corpus / "bootstrap-icons")
    return [folder for folder in folders if folder.is_dir()]


def _toy_command(commands, name: str, help_text: str, description: str, *, seed: int, derived: bool) -> argparse.ArgumentParser:
    """A toy-prior subcommand with the options every one has: DIR, ``--seed``, ``--threads``,
    ``--sources`` and, for one that starts from a trained folder (``derived``), ``--from``."""
    command = commands.add_parser(name, help=help_text, description=description)
    command.add_argument("directory", metavar="DIR", type=Path,
                         help="output folder (created or replaced" + ("; may be --from)" if derived else ")"))
    if derived:
        command.add_argument("--from", dest="source", default="toy", help="the trained toy-layout folder (default: the shipped toy)")
    command.add_argument("--seed", type=int, default=seed, help=f"seed of data, initialisation and noise (default {seed})")
    command.add_argument("--threads", type=int, default=1, help="torch threads (default 1; 0 = torch's default)")
    command.add_argument("--sources", nargs="*", default=None,
                         help="folders of training drawings (default: examples/ and ../shared/sketches/{livesketch,heroicons-outline,bootstrap-icons})")
    return command


def _training_options(command: argparse.ArgumentParser, *, steps: int, lr: float = 2e-3) -> None:
    command.add_argument("--steps", type=int, default=None, help=f"steps of the UNet stage, the schedule's length (default {steps})")
    command.add_argument("--minutes", type=float, default=None, help="stop after this many minutes, resumable (default: no limit)")
    command.add_argument("--until-step", type=int, default=None, help="stop after this step, resumable")
    command.add_argument("--resume", action="store_true",
                         help="continue the stopped run of DIR exactly, with its own settings (only --minutes may change)")
    command.add_argument("--clips", type=int, default=None, help="training clips (default 10000)")
    command.add_argument("--lr", type=float, default=None, help=f"peak learning rate (default {lr:g})")
    command.add_argument("--warmup", type=int, default=None, help="warm-up steps")
    command.add_argument("--local-weight", type=float, default=None, help="weight of each local motion in the clip mix (default 2)")
    command.add_argument("--local-amplitude-floor", type=float, default=None,
                         help="local motions' magnitudes times U[FLOOR, 1]: clips from barely moving to full (default 1: full only)")
    command.add_argument("--shadow-fraction", type=float, default=None,
                         help="fraction of clips that are a sway/wave/flap's rigid part alone, under the empty prompt (default 0)")
    command.add_argument("--eval-every", type=int, default=None, help="steps between held-out checks (default 300)")
    command.add_argument("--eval-clips", type=int, default=None, help="held-out clips of the check (default 96)")
    command.add_argument("--batch", type=int, default=None, help="clips per step (default 24)")
    command.add_argument("--checkpoint-every", type=int, default=None, help="steps between saved states (default 50)")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sketchmotion.testing {tiny-model,tiny-clip,tiny-xclip} DIR [--seed N]``, or
    ``python -m sketchmotion.testing train-toy-prior DIR [--minutes N] [--steps N] [--seed S]``, then
    ``refine-toy-decoder`` / ``finetune-toy-prior DIR [--from FOLDER]`` / ``merge-toy-priors DIR --from A
    --with B [--weight W]``, and the toy judges'
    ``train-toy-clip`` / ``train-toy-xclip DIR [--steps N] [--minutes N] [--resume]`` (each ``--help``)."""
    parser = argparse.ArgumentParser(prog="python -m sketchmotion.testing", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name, (_, help_text) in _FACTORIES.items():
        command = commands.add_parser(name, help=f"write {help_text} to DIR", description=f"Write {help_text} to DIR.")
        command.add_argument("directory", metavar="DIR", type=Path, help="output folder (created or replaced)")
        command.add_argument("--seed", type=int, default=0, help="seed of the random weights (default 0)")
        if name == "tiny-model":
            command.add_argument("--family", choices=TINY_FAMILIES, default="modelscope",
                                 help="prior family and folder layout (default modelscope)")
    train = _toy_command(commands, "train-toy-prior", "train the toy text-to-video prior into DIR",
                         "Train the toy text-to-video prior (the one shipped in sketchmotion/pretrained/toy_model) into DIR; "
                         "the run's state goes to DIR.state/ (--resume continues it exactly).", seed=0, derived=False)
    train.add_argument("--init", default=None, help="start from this trained toy folder ('toy': the shipped one): "
                                                    "fine-tune its UNet and text encoder, keep its VAE")
    _training_options(train, steps=2400)
    refine = _toy_command(commands, "refine-toy-decoder", "refine the decoder of a trained toy prior into DIR",
                          "Train the VAE decoder of a toy prior alone (encoder, UNet and text encoder unchanged) into DIR.",
                          seed=1, derived=True)
    refine.add_argument("--steps", type=int, default=3000, help="decoder steps (default 3000)")
    refine.add_argument("--clips", type=int, default=2000, help="fresh training clips (default 2000)")
    finetune = _toy_command(commands, "finetune-toy-prior", "fine-tune a trained toy prior's UNet and text encoder into DIR",
                            "Fine-tune a trained toy prior's UNet and text encoder on fresh clips of the whole vocabulary, "
                            "local motions over-sampled, its tokenizer grown by new words (VAE unchanged), into DIR: "
                            "train-toy-prior --init with fine-tuning settings.", seed=7, derived=True)
    _training_options(finetune, steps=FINETUNE_DEFAULTS["steps"], lr=FINETUNE_DEFAULTS["lr"])
    merge = _toy_command(commands, "merge-toy-priors", "average two toy priors' weights into DIR",
                         "Write (1 - W) x FROM + W x WITH, the UNet's and text encoder's weights averaged (two priors of one "
                         "lineage, same architecture, tokenizer, VAE and run settings), into DIR, with its held-out check.",
                         seed=0, derived=True)
    merge.add_argument("--with", dest="other", required=True, help="the second trained toy-layout folder ('toy': the shipped one)")
    merge.add_argument("--weight", type=float, default=0.5, help="W, the share of --with in [0, 1] (default 0.5)")
    merge.add_argument("--eval-clips", type=int, default=48, help="held-out clips of the merged prior's check (default 48)")
    for name, kind, seed in (("train-toy-clip", "CLIP", 11), ("train-toy-xclip", "X-CLIP", 12)):
        judge = _toy_command(commands, name, f"train the toy {kind} judge into DIR",
                             f"Train the toy {kind} (the one shipped in sketchmotion/pretrained/toy_{kind.lower().replace('-', '')}) "
                             "into DIR; its checkpoint goes to DIR.state/.", seed=seed, derived=False)
        judge.add_argument("--steps", type=int, default=None, help="steps of the run (default 1500 for CLIP, 4800 for X-CLIP)")
        judge.add_argument("--clips", type=int, default=None, help="training clips (default 16000 for X-CLIP, 4000 for CLIP)")
        judge.add_argument("--minutes", type=float, default=None,
                           help="stop this sitting at a checkpoint after N minutes (continue with --resume)")
        judge.add_argument("--until-step", type=int, default=None, help="stop this sitting at a checkpoint after step N")
        judge.add_argument("--resume", action="store_true", help="continue the run from DIR.state/checkpoint.pt exactly")
    args = parser.parse_args(argv)
    try:
        if args.command in ("train-toy-clip", "train-toy-xclip"):
            path = _train_toy_judge(args)
            if path is None:
                sys.stdout.write("stopped at a checkpoint; run the same command with --resume to continue\n")
                return 0
        elif args.command == "train-toy-prior":
            path = _train_toy_prior(args)
        elif args.command == "refine-toy-decoder":
            path = _refine_toy_decoder(args)
        elif args.command == "finetune-toy-prior":
            path = _finetune_toy_prior(args)
        elif args.command == "merge-toy-priors":
            path = _merge_toy_priors(args)
        else:
            extra = {"family": args.family} if args.command == "tiny-model" else {}
            path = _FACTORIES[args.command][0](args.directory, seed=args.seed, **extra)
    except InputError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    sys.stdout.write(f"{path}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
