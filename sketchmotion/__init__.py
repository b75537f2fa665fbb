"""sketchmotion: bring a vector sketch to life from a text prompt.

Public entry points: :func:`load_sketch`, :class:`Sketch`, :class:`Animation`.
"""

from .animation import Animation
from .errors import InputError, SketchMotionError, SVGError
from .svg.sketch import Sketch

__version__ = "0.1.0"

__all__ = ["Animation", "InputError", "SVGError", "Sketch", "SketchMotionError", "load_sketch", "__version__"]


def __getattr__(name: str):
    # load_sketch pulls in the SVG parser; imported on first use.
    if name == "load_sketch":
        from .svg.reader import load_sketch

        return load_sketch
    raise AttributeError(f"module 'sketchmotion' has no attribute {name!r}")
