"""The toy judges' networks and the folders they ship in.

Both are the real transformers classes with tiny configs, so the evaluation loads them exactly as
it loads ``openai/clip-vit-base-patch32`` and ``microsoft/xclip-base-patch32``
(:func:`~sketchmotion.pretrained.load_eval_model`): one folder each with ``config.json``,
``model.safetensors``, the tokenizer (``vocab.json`` + ``merges.txt``: the toy prior's word-level
vocabulary with its two special tokens moved to the end, :func:`judge_vocab`), ``preprocessor_config.json``
and :data:`~sketchmotion.pretrained.toy.DEFAULTS_FILE` (what it knows and how it was trained).

Both look at :data:`JUDGE_SIZE` px frames (the toy prior's own size): the processors resize the
evaluation's 224 px pictures (shortest edge, then a centre crop of the square) to it, CLIP with
CLIP's mean/std and bicubic resampling, X-CLIP with ImageNet's and bilinear, as the real ones do.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from ..evaluation.clip_metrics import XCLIP_FRAMES
from ..io import atomic_dir
from ..pretrained.toy import DEFAULTS_FILE
from ..toy_prior.vocabulary import MAX_TOKENS, WORDS, word_level_vocab

JUDGE_SIZE = 64
"""Side (px) of the frames the toy judges see (their processors' resize and crop)."""

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
"""CLIP's normalisation (the toy CLIP's processor keeps the real one's)."""
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
"""ImageNet's normalisation, X-CLIP's (its processor is VideoMAE's)."""

NORMALISATION = {"clip": (CLIP_MEAN, CLIP_STD), "xclip": (IMAGENET_MEAN, IMAGENET_STD)}
"""``(mean, std)`` of each judge's processor, by kind."""


_SPECIAL = ("<|startoftext|>", "<|endoftext|>")


def judge_vocab() -> tuple[dict[str, int], list[tuple[str, str]]]:
    """The judges' tokenizer: the toy prior's word-level ``vocab`` and ``merges``
    (:func:`~sketchmotion.toy_prior.vocabulary.word_level_vocab`, every vocabulary word one token),
    with ``<|startoftext|>`` and ``<|endoftext|>`` moved to the last two ids, where CLIP's own
    vocabulary has them. Why: X-CLIP's text tower pools the position of the LARGEST token id
    (transformers keeps that legacy rule for X-CLIP), the end of text only when it is the largest;
    with the prior's order (end of text = 1) it pooled a word, and prompts sharing that word were
    one embedding."""
    vocab, merges = word_level_vocab()
    tokens = [token for token in sorted(vocab, key=vocab.__getitem__) if token not in _SPECIAL] + list(_SPECIAL)
    return {token: index for index, token in enumerate(tokens)}, merges


def build_judge_tokenizer() -> Any:
    """The judges' ``CLIPTokenizer`` (built offline from :func:`judge_vocab`; ``model_max_length`` 8)."""
    from transformers import CLIPTokenizer

    vocab, merges = judge_vocab()
    tokenizer = CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=MAX_TOKENS)
    for word in WORDS:
        if len(tokenizer(word, add_special_tokens=False).input_ids) != 1:
            raise AssertionError(f"the judges' tokenizer splits {word!r}")
    return tokenizer


def save_judge_tokenizer(folder: Path) -> None:
    """Write :func:`build_judge_tokenizer` as the real CLIP repositories ship one (``vocab.json`` + ``merges.txt``)."""
    vocab, merges = judge_vocab()
    build_judge_tokenizer().save_pretrained(folder)
    (folder / "vocab.json").write_text(json.dumps(vocab, ensure_ascii=False))
    (folder / "merges.txt").write_text("#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges))
    (folder / "tokenizer.json").unlink(missing_ok=True)


def _text_config(width: int, layers: int) -> dict[str, Any]:
    vocab, _ = judge_vocab()
    return dict(vocab_size=len(vocab), hidden_size=width, intermediate_size=2 * width, num_hidden_layers=layers,
                num_attention_heads=max(1, width // 16), max_position_embeddings=MAX_TOKENS,
                bos_token_id=vocab[_SPECIAL[0]], eos_token_id=vocab[_SPECIAL[1]], pad_token_id=vocab[_SPECIAL[1]])


def _vision_config(width: int, layers: int, patch: int, **extra: Any) -> dict[str, Any]:
    return dict(hidden_size=width, intermediate_size=2 * width, num_hidden_layers=layers,
                num_attention_heads=max(1, width // 16), image_size=JUDGE_SIZE, patch_size=patch, **extra)


def _strong_token_embeddings(text_model: Any) -> None:
    # CLIP's token-embedding init (std 0.02) makes the vocabulary's short prompts nearly identical (FACTS).
    torch.nn.init.normal_(text_model.get_input_embeddings().weight, std=1.0)


def build_toy_clip(*, width: int, layers: int, patch: int, projection: int, text_width: int = 16) -> Any:
    """A freshly initialised tiny ``CLIPModel`` at :data:`JUDGE_SIZE` px (seeded by the caller).

    The text tower is the smallest the layout allows (one layer of ``text_width``): sketch-to-video
    consistency compares pictures only, and the toy CLIP's text tower is never trained.
    """
    from transformers import CLIPConfig, CLIPModel

    config = CLIPConfig(text_config=_text_config(text_width, 1), vision_config=_vision_config(width, layers, patch),
                        projection_dim=projection)
    model = CLIPModel(config)
    _strong_token_embeddings(model.text_model)
    return model


def build_toy_xclip(*, width: int, layers: int, patch: int, projection: int, text_width: int, text_layers: int) -> Any:
    """A freshly initialised tiny ``XCLIPModel`` of :data:`XCLIP_FRAMES` frames at :data:`JUDGE_SIZE` px.

    ``mit_hidden_size == projection_dim`` (X-CLIP requires it); one multi-frame integration layer
    (with its learned frame-position embedding: the order of frames tells left from right), one
    prompt-generator layer. Two choices at initialisation make the video-text loss learnable from
    scratch in minutes (measured on the toy clips: with X-CLIP's defaults every clip's video
    embedding and all twelve prompts' text embeddings agreed to cos 0.99 at step 0, and the loss
    sat at ln 12 for hundreds of steps, the text tower collapsing first):

    * the start- and end-of-text token embeddings are zero, so the pooled end-of-text state is
      made of the prompt's words (the other tokens keep std-1 embeddings, :data:`FACTS`);
    * the prompt generator's ``alpha`` starts at 0 (X-CLIP's 0.1 added one video-dependent vector
      to every prompt, the quickest way to make all logits equal); it is learned once the text
      tower trains (:mod:`.train`).
    """
    from transformers import XCLIPConfig, XCLIPModel

    heads = max(1, projection // 16)
    config = XCLIPConfig(
        text_config=_text_config(text_width, text_layers),
        vision_config=_vision_config(width, layers, patch, num_frames=XCLIP_FRAMES, mit_hidden_size=projection,
                                     mit_intermediate_size=2 * projection, mit_num_hidden_layers=1,
                                     mit_num_attention_heads=heads),
        projection_dim=projection, prompt_layers=1, prompt_num_attention_heads=heads, prompt_alpha=0.0,
    )
    model = XCLIPModel(config)
    _strong_token_embeddings(model.text_model)
    vocab, _ = judge_vocab()
    with torch.no_grad():
        embeddings = model.text_model.get_input_embeddings().weight
        for token in _SPECIAL:
            embeddings[vocab[token]].zero_()
    return model


def image_processor(kind: str) -> Any:
    """The judge's image processor (the PIL one, as the evaluation loads it) at :data:`JUDGE_SIZE` px."""
    import transformers

    names = ("CLIPImageProcessorPil", "CLIPImageProcessor") if kind == "clip" else ("VideoMAEImageProcessorPil", "VideoMAEImageProcessor")
    cls = getattr(transformers, names[0], None) or getattr(transformers, names[1])
    mean, std = NORMALISATION[kind]
    return cls(size={"shortest_edge": JUDGE_SIZE}, crop_size={"height": JUDGE_SIZE, "width": JUDGE_SIZE},
               image_mean=list(mean), image_std=list(std))


def processor(kind: str) -> Any:
    """The judge's ``CLIPProcessor`` / ``XCLIPProcessor`` built in memory (what the folder holds)."""
    import transformers

    cls = transformers.CLIPProcessor if kind == "clip" else transformers.XCLIPProcessor
    return cls(image_processor=image_processor(kind), tokenizer=build_judge_tokenizer())


def save_judge(folder: str | Path, kind: str, model: Any, record: dict[str, Any]) -> Path:
    """Write a judge's folder atomically: weights and config (without the local ``_name_or_path``),
    tokenizer, image processor and ``record`` as :data:`DEFAULTS_FILE`. Returns the folder."""
    from ..pretrained import quiet_progress_bars

    folder = Path(folder)
    with quiet_progress_bars(), atomic_dir(folder) as tmp:
        model.save_pretrained(tmp)
        config_path = tmp / "config.json"
        config = json.loads(config_path.read_text())
        config.pop("_name_or_path", None)
        config_path.write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
        save_judge_tokenizer(tmp)
        image_processor(kind).save_pretrained(tmp)
        (tmp / DEFAULTS_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return folder
