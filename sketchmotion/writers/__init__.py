"""Output writers, chosen by the ``-o`` extension; several outputs are written in one call.

=================  ==========================================================================
``.svg``           animated SVG: one ``<path>`` per stroke, SMIL ``<animate attributeName="d">``,
                   the input's own viewBox and coordinates and styles
``.gif``           GIF looping forever, global palette without dithering, delays in centiseconds
``.mp4``           H.264 yuv420p video at the exact frame rate (imageio-ffmpeg's ffmpeg)
``.png``           filmstrip: up to ``filmstrip_frames`` evenly spaced frames side by side
folder             ``frame_0000.svg`` + ``frame_0000.png`` per frame and ``frames.json``
                   (a path ending in ``/``, an existing folder, or a name without suffix)
``.html``          self-contained preview page: animation, input sketch, play/pause, frame
                   slider, fps, prompt and metrics; references nothing outside itself
``.lottie.json``   Lottie: one shape layer per stroke, one path keyframe per frame
``.lottie``        the same as a zipped dotLottie
=================  ==========================================================================

Raster frames come from resvg applied to the per-frame SVG (:func:`render_frames`), so they look
exactly like the SVG in a browser. Every output is written to a temporary name and renamed.
New formats are new modules registered in :mod:`sketchmotion.writers.registry`.
"""

from .frames import MAX_RASTER_PIXELS, FrameCache, check_raster_size, frame_svg, raster_size, render_frames
from .options import ExportOptions, playback_order
from .registry import (
    BUILTIN_WRITERS,
    WriterSpec,
    check_outputs,
    check_raster_outputs,
    register_writer,
    supported_extensions,
    write_outputs,
    writer_for,
)

__all__ = [
    "BUILTIN_WRITERS",
    "MAX_RASTER_PIXELS",
    "ExportOptions",
    "FrameCache",
    "WriterSpec",
    "check_outputs",
    "check_raster_outputs",
    "check_raster_size",
    "frame_svg",
    "playback_order",
    "raster_size",
    "register_writer",
    "render_frames",
    "supported_extensions",
    "write_outputs",
    "writer_for",
]
