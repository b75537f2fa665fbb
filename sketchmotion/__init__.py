"""sketchmotion: bring a vector sketch to life from a text prompt.

Public entry points: :func:`load_sketch`, :class:`Sketch`, :class:`Animation`.
"""

from .errors import InputError, SketchMotionError, SVGError

__version__ = "0.1.0"

__all__ = ["Animation", "InputError", "SVGError", "Sketch", "SketchMotionError", "load_sketch", "__version__"]


def __getattr__(name: str):
    # Imported on first use (PEP 562): `import sketchmotion` and the CLI's --help stay free of torch.
    if name == "load_sketch":
        from .svg.reader import load_sketch

        return load_sketch
    if name == "Animation":
        from .animation import Animation

        return Animation
    if name == "Sketch":
        from .svg.sketch import Sketch

        return Sketch
    raise AttributeError(f"module 'sketchmotion' has no attribute {name!r}")
