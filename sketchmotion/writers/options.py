"""Export options shared by every writer, and the playback order of frames (loop or ping-pong)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..errors import ConfigError
from ..geometry.timing import INTERPOLATIONS, resampled_frame_count

Playback = Literal["loop", "pingpong"]
SvgInterpolation = Literal["discrete", "linear"]
Interpolation = Literal["cubic", "linear"]

MAX_SIZE = 8192
"""Largest accepted output width in px (a 24-frame GIF at this width is already ~1.6 GB of pixels)."""

from ..limits import MAX_FPS  # noqa: E402,F401  (highest output frame rate, --fps)

MAX_OUTPUT_FRAMES = 10_000
"""Most frames an export may resample to (a 128-frame clip at 8 fps is 3,840 frames at 240 fps)."""


@dataclass(frozen=True)
class ExportOptions:
    """How outputs are written.

    Attributes:
        size: output width in px of every raster frame; the height follows the sketch's own
            aspect (its viewBox). MP4 pads odd sizes by one background pixel to even dimensions.
        playback: ``"loop"`` plays frames ``0 … F-1`` and starts again; ``"pingpong"`` plays them
            forward then backward without repeating the end frames (``2F - 2`` frames per cycle).
            Affects the animated SVG, the GIF and the MP4; the frames folder and the filmstrip
            always hold the animation's own frames.
        background: colour (any CSS colour) raster frames are composited over. SVG outputs stay
            transparent so they load back as exactly the sketch's strokes; ``None`` means white
            for rasters.
        filmstrip_frames: at most this many evenly spaced frames side by side in a filmstrip PNG.
        svg_interpolation: ``"discrete"`` (default) holds each frame for ``1 / fps`` s in the
            animated SVG, exactly like the GIF and MP4; ``"linear"`` morphs between frames for
            smooth browser playback (the path command structure is identical in every frame).
        fps: frame rate of the outputs (at most :data:`MAX_FPS`): the animation's frames are
            keyframes and every output gets the frames of the same clip at this rate
            (:meth:`~sketchmotion.animation.Animation.resampled`), the duration kept. None: the
            animation's own frames at its own rate.
        interpolate: how the control points move between keyframes when resampling: ``"cubic"``
            (C1 Catmull-Rom through the keyframes) or ``"linear"``; periodic for a looping animation.
    """

    size: int = 512
    playback: Playback = "loop"
    background: str | None = "white"
    filmstrip_frames: int = 8
    svg_interpolation: SvgInterpolation = "discrete"
    fps: float | None = None
    interpolate: Interpolation = "cubic"

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or not 1 <= self.size <= MAX_SIZE:
            raise ConfigError(f"size must be a whole number of px between 1 and {MAX_SIZE}, got {self.size!r}")
        if self.playback not in ("loop", "pingpong"):
            raise ConfigError(f"playback must be 'loop' or 'pingpong', got {self.playback!r}")
        if isinstance(self.filmstrip_frames, bool) or not isinstance(self.filmstrip_frames, int) or self.filmstrip_frames < 1:
            raise ConfigError(f"filmstrip_frames must be a positive whole number, got {self.filmstrip_frames!r}")
        if self.svg_interpolation not in ("discrete", "linear"):
            raise ConfigError(f"svg_interpolation must be 'discrete' or 'linear', got {self.svg_interpolation!r}")
        if self.background is not None:
            _parse_color(self.background)
        if self.fps is not None and (isinstance(self.fps, bool) or not isinstance(self.fps, (int, float))
                                     or not (0 < self.fps <= MAX_FPS)):
            raise ConfigError(f"fps must be a number > 0 and at most {MAX_FPS:g}, got {self.fps!r}")
        if self.interpolate not in INTERPOLATIONS:
            raise ConfigError(f"interpolate must be one of {', '.join(INTERPOLATIONS)}, got {self.interpolate!r}")

    @property
    def raster_background(self) -> str:
        """The colour raster frames are composited over."""
        return self.background or "white"

    @property
    def background_rgb(self) -> tuple[int, int, int]:
        """:attr:`raster_background` as 0-255 RGB."""
        return _parse_color(self.raster_background)


def output_frame_count(num_frames: int, fps_in: float, fps_out: float) -> int:
    """Frames of ``num_frames`` frames at ``fps_in`` resampled to ``fps_out`` (same duration,
    :func:`~sketchmotion.geometry.timing.resample_times`); :class:`ConfigError` above :data:`MAX_OUTPUT_FRAMES`."""
    count = resampled_frame_count(num_frames, fps_in, fps_out)
    if count > MAX_OUTPUT_FRAMES:
        raise ConfigError(
            f"{num_frames} frames at {fps_in:g} fps resampled to {fps_out:g} fps would be {count:,} frames "
            f"(at most {MAX_OUTPUT_FRAMES:,}): ask for a lower --fps"
        )
    return count


def _parse_color(color: object) -> tuple[int, int, int]:
    from PIL import ImageColor

    try:
        return tuple(ImageColor.getrgb(color)[:3])  # type: ignore[arg-type,return-value]
    except (ValueError, AttributeError, TypeError):
        raise ConfigError(f"background must be a colour name or #rrggbb, got {color!r}") from None


def playback_order(num_frames: int, playback: Playback = "loop") -> list[int]:
    """Frame indices of one playback cycle.

    ``"loop"``: ``[0, 1, …, F-1]``. ``"pingpong"``: forward then backward without repeating the
    end frames, ``[0, …, F-1, F-2, …, 1]`` (``2F - 2`` frames; ``F`` frames when ``F <= 2``).
    """
    if num_frames < 1:
        raise ConfigError(f"an animation needs at least one frame, got {num_frames}")
    if playback not in ("loop", "pingpong"):
        raise ConfigError(f"playback must be 'loop' or 'pingpong', got {playback!r}")
    forward = list(range(num_frames))
    if playback == "loop":
        return forward
    return forward + list(range(num_frames - 2, 0, -1))
