"""The paper's two model-based scores: sketch-to-video consistency (CLIP) and text-to-video alignment (X-CLIP).

Both are **cosine similarities in [−1, 1]** (not CLIP's ×100 logits), the scale of the paper's
Tables 1 and 2 (e.g. 0.8561 and 0.1893):

* :func:`sketch_to_video_consistency` — CLIP (``openai/clip-vit-base-patch32`` by default). The
  image embedding of a picture is ``model.get_image_features(pixel_values).pooler_output``: the
  vision transformer's pooled class token through CLIP's visual projection. The score is the mean
  over all ``N`` frames of ``cos(e_sketch, e_frame)``, each embedding L2-normalised (in float64).
* :func:`text_to_video_alignment` — X-CLIP (``microsoft/xclip-base-patch32`` by default) on
  ``num_frames`` (8) frames sampled uniformly (:func:`sample_frame_indices`). X-CLIP's forward pass
  gives the video embedding (per-frame CLIP embeddings → multi-frame integration transformer,
  averaged over time) and the text embedding *conditioned on that video* (the text projection plus
  X-CLIP's video-specific prompt generator). The score is ``cos(video_embed, text_embed)`` — exactly
  ``outputs.logits_per_video / model.logit_scale.exp()`` for one video and one prompt.

Pictures go through the model's own processor: CLIP's resize / centre crop to 224 px and CLIP
mean/std for CLIP, X-CLIP's (VideoMAE) processor with ImageNet mean/std for X-CLIP. Inputs are
RGB frames composited over white; :func:`eval_frames` brings any frames to the 224 × 224 white
square both models see, so every method is scored on the same pixels.

Frame order: the consistency is a mean over frames, so it does not depend on their order; the
alignment does in general — X-CLIP's temporal transformer adds a learned position embedding per
frame slot before attending across frames.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from ..errors import ConfigError, InputError

EVAL_SIZE = 224
"""Side in px of the square frames given to CLIP and X-CLIP (their native input size)."""

XCLIP_FRAMES = 8
"""Frames X-CLIP sees per video (``microsoft/xclip-base-patch32`` is trained on 8)."""

_BATCH = 32


def sample_frame_indices(num_frames: int, count: int = XCLIP_FRAMES) -> list[int]:
    """``count`` frame indices spread uniformly over ``num_frames`` frames: the middle of ``count`` equal segments.

    Index ``j`` is ``floor((j + 0.5) · num_frames / count)`` (X-CLIP's test-time segment sampling):
    24 frames -> 1, 4, 7, 10, 13, 16, 19, 22; fewer frames than ``count`` repeat frames in order
    (4 -> 0, 0, 1, 1, 2, 2, 3, 3). Symmetric: a reversed video gives the reversed sample whenever
    ``count`` divides ``num_frames``.
    """
    if num_frames < 1 or count < 1:
        raise InputError(f"cannot sample {count} frames from a video of {num_frames} frames")
    return [min(num_frames - 1, math.floor((j + 0.5) * num_frames / count)) for j in range(count)]


def as_uint8_frames(frames: Any) -> np.ndarray:
    """Frames as ``(N, H, W, 3)`` uint8 RGB.

    Accepts ``(N, H, W, 3)`` / ``(H, W, 3)`` uint8 arrays (what
    :func:`~sketchmotion.writers.frames.render_frames` gives), a list of such, or float arrays /
    tensors in [0, 1] shaped ``(N, 3, H, W)`` or ``(N, H, W, 3)`` (the project's image convention),
    rounded to uint8. Raises :class:`InputError` for anything else.
    """
    if isinstance(frames, (list, tuple)):
        if not frames:
            raise InputError("no frames to evaluate")
        frames = np.stack([as_uint8_frames(frame)[0] for frame in frames])
    if isinstance(frames, torch.Tensor):
        frames = frames.detach().to("cpu").numpy()
    array = np.asarray(frames)
    if array.ndim == 3:
        array = array[None]
    if array.ndim != 4:
        raise InputError(f"frames must be (N, H, W, 3) or (N, 3, H, W), got shape {array.shape}")
    if array.shape[-1] != 3 and array.shape[1] == 3:
        array = array.transpose(0, 2, 3, 1)
    if array.shape[-1] != 3 or array.shape[0] == 0:
        raise InputError(f"frames must be RGB (N, H, W, 3) with N >= 1, got shape {array.shape}")
    if array.dtype == np.uint8:
        return np.ascontiguousarray(array)
    if not np.issubdtype(array.dtype, np.floating):
        raise InputError(f"frames must be uint8 or float in [0, 1], got {array.dtype}")
    if not np.isfinite(array).all():
        raise InputError("frames contain NaN or infinite values")
    return np.ascontiguousarray((np.clip(array, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8))


def eval_frames(frames: Any, size: int = EVAL_SIZE) -> np.ndarray:
    """Fit frames into ``size`` × ``size`` white squares: ``(N, H, W, 3)`` -> ``(N, size, size, 3)`` uint8.

    The longer side is scaled to ``size`` (PIL Lanczos; frames already ``size`` × ``size`` are
    returned unchanged) and the shorter one is padded with white, centred, so nothing is cropped
    by the models' centre crop.
    """
    from PIL import Image

    array = as_uint8_frames(frames)
    height, width = array.shape[1:3]
    if height == size and width == size:
        return array
    scale = size / max(height, width)
    new_w, new_h = max(1, round(width * scale)), max(1, round(height * scale))
    left, top = (size - new_w) // 2, (size - new_h) // 2
    out = np.full((array.shape[0], size, size, 3), 255, dtype=np.uint8)
    for frame_idx, frame in enumerate(array):  # once per evaluation, not per optimisation step
        image = Image.fromarray(frame)
        if (new_w, new_h) != (width, height):
            image = image.resize((new_w, new_h), Image.Resampling.LANCZOS)
        out[frame_idx, top : top + new_h, left : left + new_w] = np.asarray(image)
    return out


def _model_device_dtype(model: Any) -> tuple[torch.device, torch.dtype]:
    parameter = next(model.parameters())
    return parameter.device, parameter.dtype


def clip_image_embeddings(model: Any, processor: Any, images: Any, batch_size: int = _BATCH) -> torch.Tensor:
    """CLIP image embeddings ``(N, D)`` float64, L2-normalised, of ``(N, H, W, 3)`` RGB images.

    ``get_image_features(...).pooler_output`` (transformers 5 returns an output object; older
    versions a tensor, both are read) after the processor's own preprocessing.
    """
    array = as_uint8_frames(images)
    device, dtype = _model_device_dtype(model)
    chunks = []
    with torch.no_grad():
        for start in range(0, array.shape[0], batch_size):
            batch = processor(images=list(array[start : start + batch_size]), return_tensors="pt")
            pixels = batch["pixel_values"].to(device, dtype)
            output = model.get_image_features(pixel_values=pixels)
            features = output if isinstance(output, torch.Tensor) else output.pooler_output
            chunks.append(features.to(torch.float64).cpu())
    embeddings = torch.cat(chunks)
    return embeddings / embeddings.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def sketch_to_video_consistency(model: Any, processor: Any, sketch_image: Any, frames: Any) -> float:
    """Mean cosine similarity between the CLIP embedding of the input sketch and of each frame.

    Args:
        model: a ``CLIPModel`` (e.g. from :func:`~sketchmotion.pretrained.load_clip`).
        processor: its ``CLIPProcessor``.
        sketch_image: ``(H, W, 3)`` uint8 RGB render of the input sketch over white.
        frames: ``(N, H, W, 3)`` uint8 RGB frames of the animation (see :func:`as_uint8_frames`),
            rendered like ``sketch_image`` (:func:`eval_frames`).

    Returns:
        ``mean_f cos(e_sketch, e_f)`` in [−1, 1]; 1 when every frame is the sketch. Independent of
        the frame order.
    """
    sketch = as_uint8_frames(sketch_image)
    if sketch.shape[0] != 1:
        raise InputError(f"sketch_image must be one image, got {sketch.shape[0]}")
    video = as_uint8_frames(frames)
    embeddings = clip_image_embeddings(model, processor, np.concatenate([sketch, video]))
    cosines = embeddings[1:] @ embeddings[0]
    return float(cosines.mean().clamp(-1.0, 1.0))


def text_to_video_alignment(model: Any, processor: Any, prompt: str, frames: Any, num_frames: int = XCLIP_FRAMES) -> float:
    """X-CLIP cosine similarity between ``prompt`` and the video of ``frames``.

    Args:
        model: an ``XCLIPModel`` (e.g. from :func:`~sketchmotion.pretrained.load_xclip`).
        processor: its ``XCLIPProcessor`` (X-CLIP's ImageNet normalisation).
        prompt: the text.
        frames: ``(N, H, W, 3)`` uint8 RGB frames; ``num_frames`` of them are sampled with
            :func:`sample_frame_indices`.
        num_frames: frames given to X-CLIP; must equal the model's ``vision_config.num_frames``
            (its temporal position embedding has that many slots).

    Returns:
        ``cos(video_embed, text_embed)`` in [−1, 1], the text embedding being X-CLIP's
        video-conditioned one (= ``logits_per_video / logit_scale.exp()``). Depends on the frame
        order (X-CLIP's temporal position embedding).
    """
    return text_to_video_alignments(model, processor, [prompt], frames, num_frames)[0]


def text_to_video_alignments(model: Any, processor: Any, prompts: list[str], frames: Any, num_frames: int = XCLIP_FRAMES) -> list[float]:
    """:func:`text_to_video_alignment` of one video with each of ``prompts``, in one forward pass.

    Each prompt's text embedding is conditioned on the video alone (X-CLIP's prompt generator
    attends to the video's frames, not to the other prompts), so every value equals the one-prompt
    score; the list ranks the prompts for the video (zero-shot classification).
    """
    if not prompts or not all(isinstance(prompt, str) and prompt.strip() for prompt in prompts):
        raise InputError("text-to-video alignment needs a non-empty prompt")
    slots = getattr(getattr(getattr(model, "config", None), "vision_config", None), "num_frames", num_frames)
    if num_frames != slots:
        raise ConfigError(f"this X-CLIP model takes {slots} frames per video, not {num_frames}")
    video = as_uint8_frames(frames)
    sampled = video[sample_frame_indices(video.shape[0], num_frames)]
    device, dtype = _model_device_dtype(model)
    inputs = processor(text=list(prompts), videos=[list(sampled)], return_tensors="pt", padding=True, truncation=True)
    with torch.no_grad():
        output = model(
            input_ids=inputs["input_ids"].to(device),
            attention_mask=inputs["attention_mask"].to(device),
            pixel_values=inputs["pixel_values"].to(device, dtype),
        )
    video_embed = output.video_embeds[0].to(torch.float64)  # (D,)
    text_embeds = output.text_embeds[0].to(torch.float64)  # (len(prompts), D): video 0's prompts
    cosines = text_embeds @ video_embed / (text_embeds.norm(dim=-1) * video_embed.norm()).clamp_min(1e-12)
    return [float(value) for value in cosines.clamp(-1.0, 1.0)]
