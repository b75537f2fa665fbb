"""The export renderer: a real SVG renderer (resvg, through the ``resvg-py`` wheel).

resvg is the reference here because it installs from PyPI with no system libraries and renders
strokes like a browser does. It is used for every exported raster frame and as the independent
reference the differentiable rasterizer is tested against.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from ..errors import ConfigError, WriterError

from ..limits import MAX_RASTER_PIXELS  # noqa: F401  (the budget lives with the others)


def check_raster_pixels(width: float, height: float, what: str, hint: str = "") -> None:
    """:class:`ConfigError` naming ``what`` (and ending in ``hint``) when a ``width`` x ``height``
    render exceeds :data:`MAX_RASTER_PIXELS`."""
    if not width * height <= MAX_RASTER_PIXELS:  # also refuses NaN
        raise ConfigError(
            f"{what} would be {width:.0f} x {height:.0f} px, over the limit of {MAX_RASTER_PIXELS:,} pixels "
            f"per render (MAX_RASTER_PIXELS){hint}"
        )


def render_svg(svg_text: str, size: int | None = None, background: str | None = "white") -> np.ndarray:
    """Render SVG text to an ``(H, W, 3)`` uint8 RGB array composited over ``background``.

    ``size`` sets the output width in px (height follows the document's aspect); ``None`` keeps the
    document's own size. ``dpi=96`` makes physical units (mm, in, pt) render at their CSS size.
    """
    try:
        import resvg_py
    except ImportError as exc:  # pragma: no cover - resvg-py is a hard dependency
        raise WriterError("resvg-py is not installed: pip install resvg-py") from exc
    kwargs = {"svg_string": svg_text, "dpi": 96.0, "skip_system_fonts": True}
    if size is not None:
        kwargs["width"] = int(size)
    if background is not None:
        kwargs["background"] = background
    try:
        png = bytes(resvg_py.svg_to_bytes(**kwargs))
    except Exception as exc:
        raise WriterError(f"SVG renderer failed: {exc}") from None
    image = Image.open(io.BytesIO(png)).convert("RGBA")
    rgba = np.asarray(image, dtype=np.float32) / 255.0
    if background is None:
        return (rgba * 255.0 + 0.5).astype(np.uint8)
    rgb, alpha = rgba[..., :3], rgba[..., 3:]
    bg = np.ones_like(rgb)
    out = rgb * alpha + bg * (1.0 - alpha)
    return (out * 255.0 + 0.5).astype(np.uint8)


def render_ink(svg_text: str, size: int) -> np.ndarray:
    """Ink coverage ``(H, W)`` float32 in [0, 1] (1 - luminance over white) of black-on-white SVG."""
    rgb = render_svg(svg_text, size=size, background="white").astype(np.float32) / 255.0
    return 1.0 - rgb.mean(axis=-1)
