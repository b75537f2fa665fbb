"""Animated GIF: loops forever, one global palette, no dithering.

Timing. GIF stores each frame's delay in whole centiseconds. Delays are chosen so that frame ``f``
ends at ``100 (f + 1) / fps`` cs rounded half up: every delay is within 1 cs of ``100 / fps`` and a
cycle of ``N`` frames lasts ``100 N / fps`` cs rounded, so playback does not drift (24 fps -> 4, 4,
5, 4, 4, 4, … cs). Browsers slow down delays under 2 cs, so fps above 50 do not play at full speed
in a GIF; use the MP4 for that.

Palette. When all frames together hold at most 254 colours (a black sketch with anti-aliasing
usually does) the palette is exact and the GIF lossless; otherwise a median-cut palette of 253
colours is built from all frames, the background colour is added as an exact entry, and every
pixel takes its nearest entry, without dithering. So white stays exactly ``(255, 255, 255)``.
One more entry duplicates the background (see :func:`keep_repeated_frames`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..io import atomic_path
from .frames import FrameCache
from .options import ExportOptions, playback_order

MAX_COLORS = 254
"""Palette entries for image colours; one more holds a duplicate of the background (see below)."""


def frame_delays_cs(num_frames: int, fps: float) -> list[int]:
    """Per-frame GIF delays in centiseconds whose running sum tracks ``100 f / fps`` (at least 1 cs each)."""
    # halves round up (not to even), so the pattern is regular: 24 fps -> 4, 4, 5, 4, 4, 4, …
    ends = [math.floor(100.0 * (frame_idx + 1) / fps + 0.5) for frame_idx in range(num_frames)]
    delays = [end - start for start, end in zip([0] + ends[:-1], ends)]
    return [max(1, delay) for delay in delays]


def _pack(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.astype(np.uint32)
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]


def _unpack(packed: np.ndarray) -> np.ndarray:
    packed = packed.astype(np.uint32)
    return np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=-1).astype(np.uint8)


def _median_cut_palette(frames: np.ndarray, num_colors: int) -> np.ndarray:
    from PIL import Image

    # At most ~1 M pixels go into the palette search, taken evenly from all frames.
    step = max(1, int(np.ceil(frames.size / 3 / 1e6)))
    sample = np.ascontiguousarray(frames.reshape(-1, 3)[::step])
    quantized = Image.fromarray(sample.reshape(1, -1, 3)).quantize(colors=num_colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    entries = np.asarray(quantized.getpalette(), dtype=np.uint8).reshape(-1, 3)
    return entries[np.unique(np.asarray(quantized))]


def _nearest_indices(frames: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """``(N, H, W)`` uint8 index of the nearest ``palette`` entry of every pixel (Pillow, no dithering)."""
    from PIL import Image

    # Pillow's palette holds 256 entries: pad with copies of the last one and fold them back.
    padded = np.concatenate([palette, np.repeat(palette[-1:], 256 - len(palette), axis=0)])
    palette_image = Image.new("P", (1, 1))
    palette_image.putpalette(padded.reshape(-1).tolist())
    indices = np.stack([np.asarray(Image.fromarray(frame).quantize(palette=palette_image, dither=Image.Dither.NONE)) for frame in frames])
    return np.minimum(indices, len(palette) - 1).astype(np.uint8)


def quantize_frames(frames: np.ndarray, background: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Map RGB frames to one shared palette without dithering.

    Args:
        frames: ``(N, H, W, 3)`` uint8.
        background: the RGB colour that must stay exact.

    Returns:
        ``indices (N, H, W)`` uint8 and ``palette (C, 3)`` uint8, ``C <= MAX_COLORS``. The
        background is an exact entry that every background pixel uses; with at most
        ``MAX_COLORS`` distinct colours the frames are reproduced bit for bit.
    """
    packed = _pack(frames)
    bg_packed = int(_pack(np.asarray(background, dtype=np.uint8)))
    seen = np.zeros(1 << 24, dtype=bool)
    seen[packed] = True
    seen[bg_packed] = True
    colors = np.flatnonzero(seen)
    if len(colors) <= MAX_COLORS:
        lookup = np.zeros(1 << 24, dtype=np.uint8)
        lookup[colors] = np.arange(len(colors), dtype=np.uint8)
        return lookup[packed], _unpack(colors)
    palette = _median_cut_palette(frames, MAX_COLORS - 1)
    palette = np.concatenate([palette[_pack(palette) != bg_packed], np.asarray([background], dtype=np.uint8)])
    indices = _nearest_indices(frames, palette)
    # Pillow's colour search works on binned colours; the background must map to itself exactly.
    indices[packed == bg_packed] = len(palette) - 1
    return indices, palette


def keep_repeated_frames(indices: np.ndarray, palette: np.ndarray, background: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Make every frame distinct from the previous one without changing a single visible colour.

    Pillow merges identical consecutive frames into one with the summed delay; a GIF of ``N``
    frames should hold ``N`` frames. So the background entry gets a duplicate at the end of the
    palette, and one background pixel of a frame that repeats the previous one is switched to it:
    the same colour, but a distinct frame.

    Returns:
        ``indices (N, H, W)`` uint8 and ``palette (C + 1, 3)`` uint8.
    """
    bg_index = int(np.flatnonzero(_pack(palette) == int(_pack(np.asarray(background, dtype=np.uint8))))[0])
    palette = np.concatenate([palette, palette[bg_index : bg_index + 1]])
    dup_index = palette.shape[0] - 1
    out = indices.copy()
    for frame_idx in range(1, out.shape[0]):
        if np.array_equal(out[frame_idx], out[frame_idx - 1]):
            flat = out[frame_idx].reshape(-1)
            candidates = np.flatnonzero((flat == bg_index) | (flat == dup_index))
            if candidates.size:
                first = candidates[0]
                flat[first] = dup_index if flat[first] == bg_index else bg_index
    return out, palette


def _encode(indices: np.ndarray, palette: np.ndarray, delays_cs: list[int], path: Path) -> None:
    from PIL import Image

    flat_palette = palette.reshape(-1).tolist()
    images = []
    for frame in indices:
        image = Image.fromarray(frame, "P")
        image.putpalette(flat_palette)
        images.append(image)
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=[10 * delay for delay in delays_cs],
        loop=0,
        optimize=False,
        disposal=1,
    )


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the GIF (frames in playback order) to ``path`` atomically."""
    background = options.background_rgb
    order = playback_order(animation.num_frames, options.playback)
    rgb = frames.get(order)
    indices, palette = keep_repeated_frames(*quantize_frames(rgb, background), background)
    with atomic_path(path, suffix=".gif") as tmp:
        _encode(indices, palette, frame_delays_cs(len(order), animation.fps), tmp)
    return path
