"""SVG input and output: reading any real-world SVG into a :class:`Sketch`, writing frames back."""

from .sketch import WHOLE_SKETCH_ID, CanvasMapping, Sketch, SketchObject, Stroke, StrokeStyle
from .writer import sketch_to_svg

__all__ = [
    "CanvasMapping", "OBJECT_MODES", "Sketch", "SketchObject", "Stroke", "StrokeStyle", "WHOLE_SKETCH_ID",
    "assign_objects", "load_sketch", "sketch_to_svg",
]


def __getattr__(name: str):
    if name == "load_sketch":
        from .reader import load_sketch

        return load_sketch
    if name in ("assign_objects", "OBJECT_MODES"):
        from . import objects

        return getattr(objects, name)
    raise AttributeError(name)
