"""What the toy prior can be asked: its motions, their prompts and its word-level tokenizer.

The toy prior knows eight whole-drawing motions (moving, spinning, growing, shrinking) and, since
its second edition, four local ones defined over the drawing's box (swaying, waving, flapping,
bouncing: :mod:`sketchmotion.geometry.deformations`). Each motion is one prompt of one or two
words; the tokenizer turns each known word into ONE token (CLIP's BPE format, with merges that build whole
words), so the text encoder sees ``<bos> moving left <eos> <pad> ...`` instead of a dozen
byte tokens: the conditioning a 1 M-parameter UNet can learn on a CPU (see FACTS: byte-level
tokens with CLIP's small embedding init left tiny prompts indistinguishable).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MAX_TOKENS = 8
"""``model_max_length`` of the toy tokenizer: ``<bos>``, up to 6 words, ``<eos>``."""


@dataclass(frozen=True)
class Motion:
    """One motion of the vocabulary.

    ``kind``: ``translate`` (``direction`` a unit (x, y) vector, y down), ``rotate`` (``sign`` +1 =
    clockwise on screen, since y points down), ``scale`` (``sign`` +1 = growing), or one of the
    local kinds ``sway``, ``wave``, ``flap``, ``bounce`` (:data:`~sketchmotion.geometry.deformations.LOCAL_KINDS`).
    """

    prompt: str
    kind: str
    direction: tuple[float, float] = (0.0, 0.0)
    sign: int = 0


MOTIONS: tuple[Motion, ...] = (
    Motion("moving left", "translate", direction=(-1.0, 0.0)),
    Motion("moving right", "translate", direction=(1.0, 0.0)),
    Motion("moving up", "translate", direction=(0.0, -1.0)),
    Motion("moving down", "translate", direction=(0.0, 1.0)),
    Motion("spinning clockwise", "rotate", sign=1),
    Motion("spinning counterclockwise", "rotate", sign=-1),
    Motion("growing", "scale", sign=1),
    Motion("shrinking", "scale", sign=-1),
    Motion("swaying", "sway"),
    Motion("waving", "wave"),
    Motion("flapping", "flap"),
    Motion("bouncing", "bounce"),
)
"""The toy prior's vocabulary, in class order (index = class id in training and checks): the first
edition's eight whole-drawing motions keep their ids 0-7."""

PROMPTS: tuple[str, ...] = tuple(motion.prompt for motion in MOTIONS)
FIRST_EDITION_PROMPTS: tuple[str, ...] = PROMPTS[:8]
"""The prompts of the first toy prior (whole-drawing motions only)."""
LOCAL_PROMPTS: tuple[str, ...] = PROMPTS[8:]
"""The prompts of the local motions."""


def _words(prompts) -> tuple[str, ...]:
    return tuple(dict.fromkeys(word for prompt in prompts for word in prompt.split()))


WORDS: tuple[str, ...] = _words(PROMPTS)
"""Every word the toy prior was trained on."""
_WORD_GROUPS = (_words(FIRST_EDITION_PROMPTS), tuple(w for w in WORDS if w not in _words(FIRST_EDITION_PROMPTS)))
"""Words in the order their tokens were added: the first edition's keep their ids (so its trained
embeddings stay valid), the second edition's follow."""

_SPECIAL = ("<|startoftext|>", "<|endoftext|>")
_ALPHABET = "abcdefghijklmnopqrstuvwxyz"


def motion_of(prompt: str) -> Motion | None:
    """The vocabulary motion a prompt names (case and spacing ignored), or None."""
    normal = " ".join(words_of(prompt))
    return next((motion for motion in MOTIONS if motion.prompt == normal), None)


def words_of(prompt: str) -> list[str]:
    """Lower-case words of a prompt (letters only; punctuation and digits split words)."""
    return re.findall(r"[a-z]+", prompt.lower())


def unknown_words(prompt: str) -> list[str]:
    """The words of ``prompt`` the toy prior never saw (in order, without repeats)."""
    return list(dict.fromkeys(word for word in words_of(prompt) if word not in WORDS))


def word_level_vocab() -> tuple[dict[str, int], list[tuple[str, str]]]:
    """CLIP-format ``vocab`` and ``merges`` in which every word of :data:`WORDS` is one token.

    Single letters (with and without CLIP's ``</w>`` end-of-word mark) keep any other word
    tokenizable; each known word gets the chain of merges that builds it from its first letter
    on. Words come in the groups of :data:`_WORD_GROUPS` (the first edition's first, so that its
    token ids do not move); within a group longer words' chains rank first so that a word
    containing another (``counterclockwise`` / ``clockwise``, ``swaying`` / ``waving``) is never
    cut by the shorter one's merges (checked by :func:`build_tokenizer`).
    """
    vocab: dict[str, int] = {token: index for index, token in enumerate(_SPECIAL)}
    for letter in _ALPHABET:
        vocab.setdefault(letter, len(vocab))
    for letter in _ALPHABET:
        vocab.setdefault(letter + "</w>", len(vocab))
    merges: list[tuple[str, str]] = []
    for word in [w for group in _WORD_GROUPS for w in sorted(group, key=len, reverse=True)]:
        symbols = list(word[:-1]) + [word[-1] + "</w>"]
        built = symbols[0]
        for symbol in symbols[1:]:
            pair = (built, symbol)
            built = built + symbol
            if pair not in merges:
                merges.append(pair)
            vocab.setdefault(built, len(vocab))
    return vocab, merges


def build_tokenizer() -> Any:
    """The toy prior's ``CLIPTokenizer`` (built offline; every known word -> one token)."""
    from transformers import CLIPTokenizer

    vocab, merges = word_level_vocab()
    tokenizer = CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=MAX_TOKENS)
    for word in WORDS:
        ids = tokenizer(word, add_special_tokens=False).input_ids
        if len(ids) != 1:  # a vocabulary change that breaks whole-word tokens must fail loudly
            raise AssertionError(f"toy tokenizer splits {word!r} into {len(ids)} tokens")
    return tokenizer


def save_tokenizer(folder: Path) -> None:
    """Write the tokenizer as the ModelScope repository ships one: ``vocab.json`` + ``merges.txt``."""
    vocab, merges = word_level_vocab()
    folder.mkdir(parents=True, exist_ok=True)
    tokenizer = build_tokenizer()
    tokenizer.save_pretrained(folder)
    (folder / "vocab.json").write_text(json.dumps(vocab, ensure_ascii=False))
    (folder / "merges.txt").write_text("#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges))
    with_json = folder / "tokenizer.json"
    if with_json.exists():
        with_json.unlink()
