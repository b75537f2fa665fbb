"""Helpers for the web-output tests: a sample animation, ink IoU, and headless Chromium.

Chromium is driven by Playwright's Python package with the system's browser, never Playwright's own
browser download: the executable is Debian's ``chromium`` (or another Chromium/Chrome found on the
machine), started with a fresh profile and without any background networking. The library never
imports this; only tests do.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable (``$SKETCHMOTION_CHROMIUM`` first), or ``None``."""
    override = os.environ.get("SKETCHMOTION_CHROMIUM")
    for candidate in ((override,) if override else ()) + CHROMIUM_CANDIDATES:
        found = candidate if os.path.isabs(candidate) and os.access(candidate, os.X_OK) else shutil.which(candidate)
        if found:
            return found
    return None


def skip_reason() -> str | None:
    """Why browser tests cannot run here, or ``None`` when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed (pip install playwright; its browser download is not needed)"
    if find_chromium() is None:
        return "no Chromium executable found (" + ", ".join(CHROMIUM_CANDIDATES) + "); e.g. apt-get install chromium"
    return None


@contextlib.contextmanager
def playwright_driver() -> Iterator[object]:
    """Playwright's driver (``sync_playwright()``); one per process at a time, contexts come from it."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        yield playwright


@contextlib.contextmanager
def chromium_context(playwright: object | None = None, viewport: tuple[int, int] = (1200, 900), bypass_csp: bool = False) -> Iterator[object]:
    """A Playwright browser context of the system's headless Chromium with a fresh, temporary profile.

    ``playwright``: a driver from :func:`playwright_driver` (default: a new one for this context;
    the sync API allows only one at a time, so open several contexts from one driver).
    ``bypass_csp`` ignores pages' Content-Security-Policy, so that a reference the policy would
    block still shows up as a request. Pages prefer reduced motion and are offline.
    """
    executable = find_chromium()
    if executable is None:  # callers skip first; this is a guard
        raise RuntimeError("no Chromium executable found")
    with contextlib.ExitStack() as stack:
        driver = playwright if playwright is not None else stack.enter_context(playwright_driver())
        profile = tempfile.mkdtemp(prefix="sketchmotion-chromium-")
        stack.callback(shutil.rmtree, profile, ignore_errors=True)
        context = driver.chromium.launch_persistent_context(  # type: ignore[attr-defined]
            profile,
            executable_path=executable,
            headless=True,
            args=list(CHROMIUM_ARGS),
            viewport={"width": viewport[0], "height": viewport[1]},
            device_scale_factor=1,
            reduced_motion="reduce",
            offline=True,
            bypass_csp=bypass_csp,
        )
        stack.callback(context.close)
        yield context


def screenshot_rgb(locator: object) -> np.ndarray:
    """Screenshot of one element as ``(H, W, 3)`` uint8 RGB (CSS px = device px: scale factor 1)."""
    import io

    from PIL import Image

    png = locator.screenshot(animations="allow", caret="hide")  # type: ignore[attr-defined]
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def ink_mask(rgb: np.ndarray, threshold: float = 0.25) -> np.ndarray:
    """``(H, W)`` bool: pixels at least ``threshold`` darker than white (mean over RGB)."""
    ink = 1.0 - rgb.astype(np.float32).mean(axis=-1) / 255.0
    return ink >= threshold


def ink_iou(first: np.ndarray, second: np.ndarray, threshold: float = 0.25) -> float:
    """Intersection over union of the ink of two same-sized RGB images (1.0 when both are blank)."""
    if first.shape != second.shape:
        raise ValueError(f"images differ in size: {first.shape} vs {second.shape}")
    a, b = ink_mask(first, threshold), ink_mask(second, threshold)
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def file_url(path: Path) -> str:
    """``file://`` URL of a local file."""
    return Path(path).resolve().as_uri()


# ---------------------------------------------------------------- a sample animation
SAMPLE_FRAMES = 6
SAMPLE_FPS = 12.0
SAMPLE_PROMPT = 'a <b>bold</b> "wave" & a <script>alert(1)</script>'


def sample_animation(num_frames: int = SAMPLE_FRAMES, fps: float = SAMPLE_FPS, metadata: dict | None = None):
    """A 3-stroke animation in a non-square source viewBox with an offset origin ``(10, 20, 200, 100)``.

    Strokes: an open black one (width 5 source units), a closed red one (width 7, butt caps,
    miter joins) and an open blue one at opacity 0.6 with two segments; the whole drawing sways
    (rotation up to 12 degrees about its centre, a quarter period ahead of a sideways shift up to
    18 px), so no two frames are alike.
    """
    from dataclasses import replace

    from sketchmotion import Animation
    from sketchmotion.svg.sketch import CanvasMapping, Sketch

    base = Sketch.from_strokes(
        [
            [[40, 90], [80, 80], [120, 120], [160, 96]],
            [[60, 150], [90, 120], [130, 180], [160, 150], [190, 120], [220, 180], [60, 150]],
            [[180, 90], [200, 110], [210, 130], [200, 150], [190, 170], [170, 175], [150, 170]],
        ],
        widths=[6.0, 8.4, 4.8],
        closed=[False, True, False],
        colors=["#000000", "#d02020", "#102080"],
    )
    # canvas = source * 1.2 + offset: the 200 x 100 viewBox from (10, 20) covers canvas x 10..250, y 70..190
    mapping = CanvasMapping(scale=1.2, offset_x=-2.0, offset_y=46.0, view_box=(10.0, 20.0, 200.0, 100.0), width="200", height="100")
    styles = [
        replace(base.strokes[0].style, source_width=5.0),
        replace(base.strokes[1].style, source_width=7.0, linecap="butt", linejoin="miter"),
        replace(base.strokes[2].style, source_width=4.0, opacity=0.6),
    ]
    strokes = [replace(stroke, style=style) for stroke, style in zip(base.strokes, styles)]
    sketch = Sketch(base.points, base.segments, strokes, base.canvas_size, mapping)
    phase = torch.linspace(0.0, 2.0 * torch.pi, num_frames + 1)[:-1]
    angle = torch.deg2rad(torch.tensor(12.0)) * torch.cos(phase)
    cos, sin = torch.cos(angle)[:, None], torch.sin(angle)[:, None]
    centre = sketch.points.mean(dim=0)
    rel = sketch.points - centre
    rotated = torch.stack([cos * rel[:, 0] - sin * rel[:, 1], sin * rel[:, 0] + cos * rel[:, 1]], dim=-1)
    shift = torch.stack([18.0 * torch.sin(phase), torch.zeros_like(phase)], dim=-1)[:, None]
    points = centre + rotated + shift
    meta = {"prompt": SAMPLE_PROMPT} if metadata is None else metadata
    return Animation(sketch, points, fps=fps, metadata=meta)
