"""Property-based fuzz of the data formats besides SVG (Hypothesis): animation ``.npz`` files (their JSON
header mutated field by field, their points of any dtype and frame count, their bytes flipped and
cut), GIFs (bytes flipped and cut) and ``config.json`` (fields replaced by any JSON value). The
property: the file is read into something valid (finite points, frames within the cap, a config
whose every setting is in range) or refused with a one-line error of the format's typed class;
nothing else escapes. Derandomized and bounded (40 examples each, a few seconds)."""

from __future__ import annotations

import json
import math

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sketchmotion import Animation
from sketchmotion.errors import AnimationFileError, ConfigError, InputError, SketchMotionError
from sketchmotion.evaluation.recovery import synthetic_sketch
from sketchmotion.limits import MAX_FRAMES, MAX_MOTION_HIDDEN, MAX_SEED
from sketchmotion.optim import RunConfig
from sketchmotion.video_io import read_video_frames

from hostile_files import gif, valid_header

FUZZ = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])
JSON_VALUES = st.one_of(
    st.none(), st.booleans(), st.sampled_from([0, -1, 1, 2**31, 2**64, -(2**80), 10**30]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.integers(-3, 3), max_size=5), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _leaf_paths(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaf_paths(value, (*prefix, key))
    elif isinstance(node, list) and node and len(node) <= 8:
        for index, value in enumerate(node):
            yield from _leaf_paths(value, (*prefix, index))
    if prefix:
        yield prefix


def _set(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _mutated(base, mutations):
    """A deep copy of the JSON value ``base`` with each ``(path, value)`` set (a path the earlier
    mutations made unreachable is skipped)."""
    data = json.loads(json.dumps(base))
    for path, value in mutations:
        try:
            _set(data, path, value)
        except (KeyError, IndexError, TypeError):
            continue
    return data


_SKETCH = synthetic_sketch()
_HEADER = json.loads(valid_header(_SKETCH))
_HEADER_PATHS = sorted({path for path in _leaf_paths(_HEADER) if "points" not in path or len(path) <= 3}, key=repr)


@FUZZ
@given(mutations=st.lists(st.tuples(st.sampled_from(_HEADER_PATHS), JSON_VALUES), min_size=1, max_size=3),
       frames=st.sampled_from([0, 1, 2, 129]), dtype=st.sampled_from(["<f4", "<f8", "<i4", "|u1", "<U3", "|b1", ">f4", "<c8"]))
def test_fuzz_animation_files_load_valid_or_refused(tmp_path_factory, mutations, frames, dtype):
    data = _mutated(_HEADER, mutations)
    file = tmp_path_factory.mktemp("fuzz") / "a.npz"
    np.savez(file, points=np.zeros((frames, _SKETCH.num_points, 2)).astype(dtype), header=np.array(json.dumps(data)))
    try:
        animation = Animation.load(file)
    except SketchMotionError as exc:
        assert isinstance(exc, AnimationFileError) and "\n" not in str(exc)
        return
    assert torch.isfinite(animation.points).all() and 1 <= animation.num_frames <= MAX_FRAMES
    assert math.isfinite(animation.sketch.mapping.scale) and animation.sketch.mapping.scale > 0


_VALID_NPZ: bytes | None = None


@FUZZ
@given(flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8),
       cut=st.one_of(st.none(), st.floats(0, 1)))
def test_fuzz_npz_bytes(tmp_path_factory, flips, cut):
    global _VALID_NPZ
    folder = tmp_path_factory.mktemp("npzbytes")
    if _VALID_NPZ is None:
        Animation(_SKETCH, _SKETCH.points[None].repeat(3, 1, 1)).save(folder / "valid.npz")
        _VALID_NPZ = (folder / "valid.npz").read_bytes()
    data = bytearray(_VALID_NPZ)
    for position, byte in flips:
        data[int(position * len(data))] = byte
    if cut is not None:
        data = data[: int(cut * len(data))]
    (folder / "m.npz").write_bytes(bytes(data))
    try:
        Animation.load(folder / "m.npz")
    except SketchMotionError as exc:
        assert isinstance(exc, AnimationFileError) and "\n" not in str(exc)


_VALID_GIF = gif((12, 10), (12, 10), frames=3)


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, len(_VALID_GIF) - 1), st.integers(0, 255)), min_size=1, max_size=6),
       cut=st.one_of(st.none(), st.integers(0, len(_VALID_GIF))))
def test_fuzz_gif_bytes(tmp_path_factory, flips, cut):
    data = bytearray(_VALID_GIF)
    for position, byte in flips:
        data[position] = byte
    file = tmp_path_factory.mktemp("gif") / "m.gif"
    file.write_bytes(bytes(data[:cut] if cut is not None else data))
    try:
        frames = read_video_frames(file)
    except SketchMotionError as exc:
        assert isinstance(exc, InputError) and "\n" not in str(exc)
        return
    assert frames.dtype == np.uint8 and frames.ndim == 4 and 1 <= frames.shape[0] <= MAX_FRAMES


_CONFIG = json.loads(json.dumps(RunConfig(sketch="a.svg", prompt="p").to_dict()))
_CONFIG_PATHS = sorted(set(_leaf_paths(_CONFIG)), key=repr)


@FUZZ
@given(mutations=st.lists(st.tuples(st.sampled_from(_CONFIG_PATHS), JSON_VALUES), min_size=1, max_size=4))
def test_fuzz_config_json_loads_checked_or_refused(tmp_path_factory, mutations):
    data = _mutated(_CONFIG, mutations)
    file = tmp_path_factory.mktemp("config") / "config.json"
    file.write_text(json.dumps(data))
    try:
        config = RunConfig.load(file)
    except SketchMotionError as exc:
        assert isinstance(exc, ConfigError) and "\n" not in str(exc)
        return
    config.check()
    assert 2 <= config.optim.num_frames <= MAX_FRAMES and 0 <= config.optim.seed <= MAX_SEED
    assert 0 <= config.motion.seed <= MAX_SEED and config.motion.hidden <= MAX_MOTION_HIDDEN
