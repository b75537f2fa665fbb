"""SVG path data (the ``d`` attribute) -> subpaths of exact cubic Béziers and elliptical arcs.

We scan the path grammar ourselves rather than use ``svgpathtools.parse_path``: that returns one
``Path`` for the whole attribute, so the boundaries between subpaths (``M`` after ``M``) and which
of them were closed with ``Z`` are lost, and both are needed here (one stroke per subpath; closed
strokes stay closed). Coordinates stay in the element's own user space; the reader applies the
transforms.

Like browsers, malformed data is drawn up to the first error (the error is reported). NaN or
infinite numbers are refused with :class:`~sketchmotion.errors.SVGError`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from ..errors import SVGError
from .curves import EllipticalArc, arc_from_endpoints, line_to_cubic, quadratic_to_cubic, quarter_pieces

Primitive = Union[np.ndarray, EllipticalArc]
"""A ``(4, 2)`` float64 cubic or an :class:`EllipticalArc`, in local user units."""

_COMMANDS = "MmZzLlHhVvCcSsQqTtAa"
_ARG_COUNTS = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7, "Z": 0}
_NUMBER_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_SEPARATOR_RE = re.compile(r"[\s,]*")
_SEPARATED_NUMBER_RE = re.compile(r"[\s,]*(" + _NUMBER_RE.pattern + ")")
_SPACE_RE = re.compile(r"\s*")
_NON_FINITE_RE = re.compile(r"nan|inf", re.IGNORECASE)


@dataclass
class Subpath:
    """One subpath: segments chained end to start, beginning at ``start`` (local user units)."""

    start: np.ndarray
    segments: list[Primitive] = field(default_factory=list)
    closed: bool = False


class PathDataError(ValueError):
    """Malformed path data; carries the subpaths parsed before the error."""

    def __init__(self, message: str, subpaths: list[Subpath]) -> None:
        super().__init__(message)
        self.subpaths = subpaths


def _same_point(a: np.ndarray, b: np.ndarray) -> bool:
    # Relative commands accumulate rounding; a closing segment shorter than this is no segment.
    return bool(np.all(np.abs(a - b) <= 1e-9 * max(1.0, float(np.abs(a).max()), float(np.abs(b).max()))))


class _Scanner:
    def __init__(self, text: str) -> None:
        self.text = text
        self.pos = 0

    def skip(self, pattern: re.Pattern = _SEPARATOR_RE) -> None:
        self.pos = pattern.match(self.text, self.pos).end()

    def at_end(self) -> bool:
        return self.pos >= len(self.text)

    def peek(self) -> str:
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def number(self) -> float:
        match = _SEPARATED_NUMBER_RE.match(self.text, self.pos)  # separators and the number in one match
        if match is None:
            self.skip()
            raise ValueError(f"expected a number at character {self.pos}")
        self.pos = match.end()
        value = float(match.group(1))
        if not math.isfinite(value):
            raise SVGError(f"path data has a number too large to represent ({match.group(1)}: infinite)")
        return value

    def flag(self) -> bool:
        self.skip()
        char = self.peek()
        if char not in ("0", "1"):
            raise ValueError(f"expected an arc flag (0 or 1) at character {self.pos}")
        self.pos += 1
        return char == "1"

    def arguments(self, command: str) -> list[float]:
        if command == "A":
            rx, ry, rotation = self.number(), self.number(), self.number()
            large, sweep = self.flag(), self.flag()
            return [rx, ry, rotation, float(large), float(sweep), self.number(), self.number()]
        return [self.number() for _ in range(_ARG_COUNTS[command])]


def parse_path_data(data: str, max_segments: int | None = None) -> list[Subpath]:
    """Parse a ``d`` attribute into subpaths (lines and quadratics already exact cubics).

    Raises:
        SVGError: NaN/infinite numbers, also where finite ones overflow (a relative move or a
            reflected handle beyond the float range), or more than ``max_segments`` segments (an
            arc counts as the cubics it needs at least, one per started quarter turn), as soon as
            it is exceeded.
        PathDataError: malformed data; ``.subpaths`` holds what was parsed before the error.
    """
    with np.errstate(all="ignore"):  # coordinates that overflow are refused by _check_finite, not warned about
        return _parse_path_data(data, max_segments)


def _parse_path_data(data: str, max_segments: int | None) -> list[Subpath]:
    if _NON_FINITE_RE.search(data):
        raise SVGError("path data contains NaN or infinite coordinates")
    scanner = _Scanner(data)
    subpaths: list[Subpath] = []
    current: Subpath | None = None
    pos = np.zeros(2)
    subpath_start = np.zeros(2)
    command: str | None = None
    last_cubic_handle: np.ndarray | None = None  # for S: the previous segment's second handle
    last_quad_handle: np.ndarray | None = None  # for T
    count = 0

    def finish() -> None:
        nonlocal current
        if current is not None and current.segments:
            subpaths.append(current)
        current = None

    def add(segment: Primitive) -> None:
        nonlocal current, count
        if current is None:  # drawing after Z starts a new subpath at the closed one's start
            current = Subpath(pos.copy())
        current.segments.append(segment)
        # an arc becomes at least one cubic per started quarter turn: counted now, so that the
        # limit refuses a huge path while it is read rather than after all of it is split
        count += quarter_pieces(segment.delta) if isinstance(segment, EllipticalArc) else 1
        if max_segments is not None and count > max_segments:
            raise SVGError(f"path data has more than {max_segments} segments")

    try:
        scanner.skip(_SPACE_RE)
        if scanner.at_end():
            return []
        if scanner.peek() not in "Mm":
            raise ValueError("path data must start with M or m")
        while True:
            scanner.skip()
            if scanner.at_end():
                break
            char = scanner.peek()
            if char.isalpha():
                if char not in _COMMANDS:
                    raise ValueError(f"unknown path command {char!r} at character {scanner.pos}")
                command = char
                scanner.pos += 1
            elif command is None or command in "Zz":
                raise ValueError(f"expected a path command at character {scanner.pos}")
            upper = command.upper()
            relative = command.islower()
            if upper == "Z":
                if current is not None and current.segments:
                    if not _same_point(pos, current.start):
                        current.segments.append(line_to_cubic(pos, current.start))
                        count += 1
                    else:
                        _snap_end(current)
                    current.closed = True
                finish()
                pos = subpath_start.copy()
                last_cubic_handle = last_quad_handle = None
                continue
            args = scanner.arguments(upper)
            base = pos if relative else np.zeros(2)
            if upper == "M":
                finish()
                pos = base + np.array(args)
                subpath_start = pos.copy()
                current = Subpath(pos.copy())
                command = "l" if relative else "L"  # further pairs are implicit line-tos
                last_cubic_handle = last_quad_handle = None
                continue
            if upper == "L":
                end = base + np.array(args)
                add(line_to_cubic(pos, end))
            elif upper == "H":
                end = np.array([args[0] + (pos[0] if relative else 0.0), pos[1]])
                add(line_to_cubic(pos, end))
            elif upper == "V":
                end = np.array([pos[0], args[0] + (pos[1] if relative else 0.0)])
                add(line_to_cubic(pos, end))
            elif upper in ("C", "S"):
                if upper == "C":
                    handle1 = base + np.array(args[0:2])
                    rest = args[2:]
                else:
                    handle1 = 2.0 * pos - last_cubic_handle if last_cubic_handle is not None else pos.copy()
                    rest = args
                handle2 = base + np.array(rest[0:2])
                end = base + np.array(rest[2:4])
                add(np.stack([pos, handle1, handle2, end]))
                last_cubic_handle = handle2
                last_quad_handle = None
                pos = end
                continue
            elif upper in ("Q", "T"):
                if upper == "Q":
                    control = base + np.array(args[0:2])
                    end = base + np.array(args[2:4])
                else:
                    control = 2.0 * pos - last_quad_handle if last_quad_handle is not None else pos.copy()
                    end = base + np.array(args[0:2])
                add(quadratic_to_cubic(pos, control, end))
                last_quad_handle = control
                last_cubic_handle = None
                pos = end
                continue
            elif upper == "A":
                rx, ry, rotation, large, sweep = args[:5]
                end = base + np.array(args[5:7])
                # an arc, or its chord for zero or degenerate radii (SVG F.6.2, F.6.6); None: start == end
                segment = arc_from_endpoints(pos, end, rx, ry, rotation, bool(large), bool(sweep))
                if segment is not None:
                    add(segment)
                elif current is None:
                    current = Subpath(pos.copy())
            last_cubic_handle = last_quad_handle = None
            pos = end
    except ValueError as exc:
        finish()
        _check_finite(subpaths)
        raise PathDataError(str(exc), subpaths) from None
    finish()
    _check_finite(subpaths)
    return subpaths


def _snap_end(subpath: Subpath) -> None:
    """Make a closed subpath's last segment end exactly on its start point."""
    last = subpath.segments[-1]
    start = subpath.start
    if isinstance(last, EllipticalArc):
        subpath.segments[-1] = EllipticalArc(
            last.center, last.radii, last.rotation, last.theta1, last.delta, last.start, (float(start[0]), float(start[1]))
        )
    else:
        last = last.copy()
        last[3] = start
        subpath.segments[-1] = last


def _check_finite(subpaths: list[Subpath]) -> None:
    for subpath in subpaths:
        for segment in subpath.segments:
            values = (
                np.array([*segment.center, *segment.radii, segment.theta1, segment.delta])
                if isinstance(segment, EllipticalArc)
                else segment
            )
            if not np.all(np.isfinite(values)):
                raise SVGError("path data has coordinates too large to represent (infinite)")


def parse_points(text: str) -> np.ndarray:
    """The ``points`` attribute of ``<polyline>``/``<polygon>`` -> ``(N, 2)`` float64.

    An odd count of numbers drops the last one (as browsers do). NaN/inf -> :class:`SVGError`.
    """
    if _NON_FINITE_RE.search(text):
        raise SVGError("points contain NaN or infinite coordinates")
    values = [float(v) for v in _NUMBER_RE.findall(text)]
    if any(not math.isfinite(v) for v in values):
        raise SVGError("points have coordinates too large to represent (infinite)")
    usable = len(values) // 2 * 2
    return np.array(values[:usable], dtype=float).reshape(-1, 2)
