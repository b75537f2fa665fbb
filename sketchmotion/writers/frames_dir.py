"""A frames folder: ``frame_0000.svg`` and ``frame_0000.png`` for every frame, plus ``frames.json``.

The SVGs are standalone documents in the sketch's source viewBox and coordinates (no background,
so each loads back as exactly the sketch's strokes); the PNGs are those SVGs rendered by resvg at
the export size over the background. ``frames.json`` records the frame rate and file names so the
folder can be turned back into a video. The folder holds the animation's own frames (playback
order does not apply) and is written as a whole: it appears complete or not at all. An existing
folder is replaced only when it holds nothing but files this writer makes (and ``.DS_Store``-like
file-browser litter): regular files of exactly those names. A subfolder, a symbolic link or a
FIFO, whatever its name, is not ours: the folder is then left as it is. Of the old folder only
those files are deleted, one by one.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from ..animation import Animation
from ..errors import InputError
from ..io import atomic_dir
from .frames import FrameCache, frame_svg
from .options import ExportOptions

MANIFEST = "frames.json"
_OWN_FILE = re.compile(r"frame_\d+\.(svg|png)")
_FILE_BROWSER_LITTER = {".DS_Store", "Thumbs.db", "desktop.ini"}


def frame_stem(frame_idx: int, num_frames: int) -> str:
    """``frame_0007`` (at least four digits, more when there are more frames)."""
    return f"frame_{frame_idx:0{max(4, len(str(num_frames - 1)))}d}"


def _replaceable(entry: os.DirEntry) -> bool:
    """Whether ``entry`` of an existing frames folder is one this writer made: a regular file (not
    followed through a link) named like one."""
    name = entry.name
    ours = name == MANIFEST or name in _FILE_BROWSER_LITTER or _OWN_FILE.fullmatch(name) is not None
    return ours and entry.is_file(follow_symlinks=False)


def check(path: Path) -> None:
    """Refuse to replace an existing file or a folder holding anything this writer did not make."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{path} exists and is not a folder")
    if path.is_dir():
        foreign = [entry.name for entry in os.scandir(path) if not _replaceable(entry)]
        if foreign:
            raise InputError(
                f"{path} is a folder with other files in it (e.g. {sorted(foreign)[0]}); "
                "frames are written only to a new, empty or earlier frames folder"
            )


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the frames folder at ``path`` (replacing an earlier frames folder there)."""
    from PIL import Image

    check(path)
    rgb = frames.get()
    entries = []
    # resolved, so that "." or "frames/" name the folder itself for the rename
    with atomic_dir(path.resolve(), replaceable=_replaceable) as tmp:
        for frame_idx in range(animation.num_frames):
            stem = frame_stem(frame_idx, animation.num_frames)
            (tmp / f"{stem}.svg").write_text(frame_svg(animation, frame_idx), encoding="utf-8")
            Image.fromarray(rgb[frame_idx]).save(tmp / f"{stem}.png", format="PNG")
            entries.append({"svg": f"{stem}.svg", "png": f"{stem}.png"})
        manifest = {
            "format": "sketchmotion.frames",
            "num_frames": animation.num_frames,
            "fps": animation.fps,
            "width": int(rgb.shape[2]),
            "height": int(rgb.shape[1]),
            "frames": entries,
        }
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return path
