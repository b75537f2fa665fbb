"""SVG input and output: reading any real-world SVG into a :class:`Sketch`, writing frames back."""

from .sketch import CanvasMapping, Sketch, Stroke, StrokeStyle
from .writer import sketch_to_svg

__all__ = ["CanvasMapping", "Sketch", "Stroke", "StrokeStyle", "sketch_to_svg", "load_sketch"]


def __getattr__(name: str):
    if name == "load_sketch":
        from .reader import load_sketch

        return load_sketch
    raise AttributeError(name)
