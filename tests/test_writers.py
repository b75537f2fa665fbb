"""Output writers: animated SVG, GIF, MP4, frames folder, filmstrip; registry, rendering, atomicity."""

from __future__ import annotations

import json
import pathlib
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
from PIL import Image, ImageSequence

from sketchmotion import Animation
from sketchmotion.errors import ConfigError, InputError, WriterError
from sketchmotion.svg.render import render_svg
from sketchmotion.svg.sketch import CanvasMapping, Sketch
from sketchmotion.svg.writer import sketch_to_svg
from sketchmotion.writers import (
    ExportOptions,
    check_outputs,
    WriterSpec,
    frame_svg,
    playback_order,
    register_writer,
    render_frames,
    supported_extensions,
    write_outputs,
    writer_for,
)
from sketchmotion.writers import filmstrip as filmstrip_module
from sketchmotion.writers import frames as frames_module
from sketchmotion.writers import gif as gif_module
from sketchmotion.writers import registry

SVG_NS = "{http://www.w3.org/2000/svg}"
SIZE = 64
NUM_FRAMES = 5
FPS = 10.0


def _sketch(mapping: CanvasMapping | None = None) -> Sketch:
    base = Sketch.from_strokes(
        [
            [[30, 30], [80, 20], [150, 60], [200, 120]],
            [[60, 180], [90, 150], [130, 210], [160, 180], [190, 150], [220, 220], [60, 180]],
        ],
        widths=[4.0, 6.0],
        closed=[False, True],
        colors=["#000000", "#d02020"],
    )
    return Sketch(base.points, base.segments, base.strokes, base.canvas_size, mapping or base.mapping)


def _animation(sketch: Sketch, num_frames: int = NUM_FRAMES, fps: float = FPS, seed: int = 0) -> Animation:
    gen = torch.Generator().manual_seed(seed)
    steps = torch.randn(num_frames, sketch.num_points, 2, generator=gen) * 4.0
    steps[0] = 0.0
    return Animation(sketch, sketch.points[None] + steps.cumsum(0), fps=fps, metadata={"prompt": "a wiggle"})


@pytest.fixture
def anim() -> Animation:
    return _animation(_sketch())


@pytest.fixture
def wide_anim() -> Animation:
    # source viewBox (10, 20, 200, 100): twice as wide as high, offset origin, own units
    mapping = CanvasMapping(scale=1.2, offset_x=-4.0, offset_y=40.0, view_box=(10.0, 20.0, 200.0, 100.0), width="200", height="100")
    return _animation(_sketch(mapping), seed=1)


def _leftovers(folder: pathlib.Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _numbers(path_data: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", path_data)])


def _expected_numbers(animation: Animation, frame_idx: int, stroke_idx: int) -> np.ndarray:
    sketch = animation.sketch
    rows = sketch.stroke_segments(stroke_idx)
    order = [int(rows[0, 0])] + rows[:, 1:].reshape(-1).tolist()
    src = sketch.mapping.to_source(animation.points[frame_idx].double())
    return src[order].reshape(-1).numpy()


def _smil(path: pathlib.Path):
    root = ET.parse(path).getroot()
    paths = root.findall(f"{SVG_NS}path")
    return root, paths, [p.find(f"{SVG_NS}animate") for p in paths]


# ---------------------------------------------------------------- options and registry
def test_playback_order():
    assert playback_order(5, "loop") == [0, 1, 2, 3, 4]
    assert playback_order(5, "pingpong") == [0, 1, 2, 3, 4, 3, 2, 1]
    assert playback_order(2, "pingpong") == [0, 1]
    assert playback_order(1, "pingpong") == [0]
    with pytest.raises(ConfigError):
        playback_order(3, "bounce")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [{"size": 0}, {"size": 10**6}, {"size": 12.5}, {"playback": "bounce"}, {"background": "no-such-colour"}, {"filmstrip_frames": 0}, {"svg_interpolation": "cubic"}],
)
def test_bad_options_raise_config_error(kwargs):
    with pytest.raises(ConfigError):
        ExportOptions(**kwargs)


def test_writer_for_picks_by_extension(tmp_path):
    assert writer_for("out.gif").name == "gif"
    assert writer_for("OUT.GIF").name == "gif"
    assert writer_for("a/b/out.mp4").name == "mp4"
    assert writer_for(tmp_path / "x.svg").name == "svg"
    assert writer_for("run.filmstrip.png").name == "filmstrip"
    assert writer_for("frames/").name == "frames"
    assert writer_for("frames").name == "frames"
    (tmp_path / "out.d").mkdir()
    assert writer_for(tmp_path / "out.d").name == "frames"
    with pytest.raises(InputError) as info:
        writer_for("movie.webm")
    message = str(info.value)
    assert "\n" not in message and ".webm" in message
    assert all(ext in message for ext in (".svg", ".gif", ".mp4", ".png"))
    assert set(supported_extensions()) >= {".svg", ".gif", ".mp4", ".png"}


def test_registry_takes_new_modules_and_longest_extension(monkeypatch):
    monkeypatch.setattr(registry, "_registry", dict(registry._registry))
    register_writer(WriterSpec("json", (".json",), "json", "plain JSON"))
    register_writer(WriterSpec("lottie", (".lottie.json",), "json", "Lottie"))
    assert writer_for("a.lottie.json").name == "lottie"
    assert writer_for("a.json").name == "json"
    assert ".lottie.json" in supported_extensions()
    with pytest.raises(ValueError):
        register_writer(WriterSpec("bad", ("gif",), "json", "no dot"))


# ---------------------------------------------------------------- rendering
def test_render_frames_is_resvg_of_the_per_frame_svg(anim):
    frames = render_frames(anim, SIZE)
    assert frames.shape == (NUM_FRAMES, SIZE, SIZE, 3) and frames.dtype == np.uint8
    for frame_idx in (0, NUM_FRAMES - 1):
        svg = sketch_to_svg(anim.sketch, anim.points[frame_idx], coordinates="source", background="white")
        np.testing.assert_array_equal(frames[frame_idx], render_svg(svg, SIZE))
    assert (frames[:, 0, 0] == 255).all()  # corner: background
    assert (frames < 128).any() and not np.array_equal(frames[0], frames[-1])
    subset = render_frames(anim, SIZE, frame_indices=[3, 1])
    np.testing.assert_array_equal(subset, frames[[3, 1]])


def test_render_frames_keeps_source_aspect(wide_anim):
    frames = render_frames(wide_anim, SIZE)
    assert frames.shape == (NUM_FRAMES, SIZE // 2, SIZE, 3)


def test_frame_cache_renders_each_frame_once(anim, monkeypatch):
    calls = []
    real = frames_module.render_svg
    monkeypatch.setattr(frames_module, "render_svg", lambda *a, **k: calls.append(1) or real(*a, **k))
    cache = frames_module.FrameCache(anim, SIZE)
    first = cache.get([0, 2])
    everything = cache.get()
    np.testing.assert_array_equal(everything[[0, 2]], first)
    assert len(calls) == NUM_FRAMES


# ---------------------------------------------------------------- animated SVG
def test_animated_svg_loop(tmp_path, wide_anim):
    out = write_outputs(wide_anim, [tmp_path / "a.svg"])[0]
    root, paths, animates = _smil(out)
    sketch = wide_anim.sketch
    assert [float(v) for v in re.split(r"[ ,]+", root.get("viewBox"))] == [10.0, 20.0, 200.0, 100.0]
    assert root.get("width") == "200" and root.get("height") == "100"
    assert len(paths) == sketch.num_strokes and all(a is not None for a in animates)
    assert root.find(f"{SVG_NS}title").text == "a wiggle"
    for stroke_idx, (path, animate) in enumerate(zip(paths, animates)):
        style = sketch.strokes[stroke_idx].style
        assert path.get("stroke") == style.color and float(path.get("stroke-width")) == pytest.approx(style.source_width)
        assert path.get("fill") == "none" and path.get("id") == f"stroke-{stroke_idx}"
        values = animate.get("values").split(";")
        key_times = [float(t) for t in animate.get("keyTimes").split(";")]
        assert animate.get("attributeName") == "d" and animate.get("repeatCount") == "indefinite"
        assert animate.get("calcMode") == "discrete"
        assert len(values) == NUM_FRAMES and len(key_times) == NUM_FRAMES
        assert key_times[0] == 0 and all(b > a for a, b in zip(key_times, key_times[1:])) and key_times[-1] < 1
        assert key_times[1] == pytest.approx(1 / NUM_FRAMES, abs=1e-6)
        assert float(animate.get("dur").rstrip("s")) == pytest.approx(NUM_FRAMES / FPS, rel=1e-6)
        assert path.get("d") == values[0]  # static d = frame 0 for viewers without SMIL
        assert values[0].startswith("M ") and (values[0].endswith("Z") == sketch.strokes[stroke_idx].closed)
        for frame_idx, value in enumerate(values):
            np.testing.assert_allclose(_numbers(value), _expected_numbers(wide_anim, frame_idx, stroke_idx), atol=1e-4)


def test_animated_svg_pingpong_and_linear(tmp_path, anim):
    out = write_outputs(anim, [tmp_path / "p.svg"], playback="pingpong")[0]
    _, _, animates = _smil(out)
    values = animates[0].get("values").split(";")
    order = playback_order(NUM_FRAMES, "pingpong")
    assert len(values) == 2 * NUM_FRAMES - 2 == len(animates[0].get("keyTimes").split(";"))
    assert float(animates[0].get("dur").rstrip("s")) == pytest.approx((2 * NUM_FRAMES - 2) / FPS)
    for value, frame_idx in zip(values, order):
        np.testing.assert_allclose(_numbers(value), _expected_numbers(anim, frame_idx, 0), atol=1e-4)

    out = write_outputs(anim, [tmp_path / "s.svg"], svg_interpolation="linear")[0]
    _, _, animates = _smil(out)
    values = animates[1].get("values").split(";")
    key_times = [float(t) for t in animates[1].get("keyTimes").split(";")]
    assert animates[1].get("calcMode") == "linear"
    assert len(values) == len(key_times) == NUM_FRAMES + 1 and values[-1] == values[0]
    assert key_times[0] == 0 and key_times[-1] == 1
    assert float(animates[1].get("dur").rstrip("s")) == pytest.approx(NUM_FRAMES / FPS)
    # identical command structure in every frame, which linear interpolation needs
    assert len({re.sub(r"[-\d.]+", "n", v) for v in values}) == 1


def test_animated_svg_renders_frame_zero(tmp_path, anim):
    out = write_outputs(anim, [tmp_path / "a.svg"])[0]
    static = render_svg(out.read_text(), SIZE)
    np.testing.assert_array_equal(static, render_frames(anim, SIZE, frame_indices=[0])[0])


# ---------------------------------------------------------------- GIF
def _read_gif(path: pathlib.Path):
    with Image.open(path) as image:
        info = dict(image.info)
        durations, frames = [], []
        for frame in ImageSequence.Iterator(image):
            durations.append(frame.info["duration"])
            frames.append(np.asarray(frame.convert("RGB")))
    return info, durations, np.stack(frames)


def test_frame_delays_track_the_frame_rate():
    assert gif_module.frame_delays_cs(6, 24) == [4, 4, 5, 4, 4, 4]
    delays = gif_module.frame_delays_cs(24, 24)
    assert sum(delays) == 100 and set(delays) <= {4, 5}
    assert gif_module.frame_delays_cs(3, 10) == [10, 10, 10]


def test_gif_loops_with_exact_frames_and_timing(tmp_path, anim):
    anim = Animation(anim.sketch, anim.points, fps=24)
    out = write_outputs(anim, [tmp_path / "a.gif"], size=SIZE)[0]
    info, durations, frames = _read_gif(out)
    assert info["loop"] == 0
    assert len(durations) == NUM_FRAMES
    assert all(abs(d - 1000 / 24) <= 10 for d in durations) and sum(durations) == 10 * round(100 * NUM_FRAMES / 24)
    rendered = render_frames(anim, SIZE)
    # a black-and-red sketch has few colours: the palette is exact and the GIF lossless
    np.testing.assert_array_equal(frames, rendered)
    white = (rendered == 255).all(-1)
    assert white.mean() > 0.5 and (frames[white] == 255).all()


def test_gif_pingpong_and_repeated_frames(tmp_path, anim):
    out = write_outputs(anim, [tmp_path / "p.gif"], size=SIZE, playback="pingpong")[0]
    _, durations, frames = _read_gif(out)
    assert len(durations) == 2 * NUM_FRAMES - 2
    np.testing.assert_array_equal(frames[NUM_FRAMES], render_frames(anim, SIZE, frame_indices=[NUM_FRAMES - 2])[0])
    # Pillow would merge identical frames; a still animation must keep all its frames and timing
    still = Animation.static(anim.sketch, 4, fps=5)
    out = write_outputs(still, [tmp_path / "still.gif"], size=SIZE)[0]
    _, durations, frames = _read_gif(out)
    assert durations == [200, 200, 200, 200]
    assert all(np.array_equal(f, frames[0]) for f in frames)


def test_gif_many_colours_keeps_white_exact(tmp_path):
    # 40 strokes in distinct colours: anti-aliasing gives far more than 254 colours
    gen = np.random.default_rng(3)
    strokes = [gen.uniform(20, 236, size=(4, 2)) for _ in range(40)]
    colors = [f"#{gen.integers(0, 256):02x}{gen.integers(0, 256):02x}{gen.integers(0, 256):02x}" for _ in range(40)]
    anim = _animation(Sketch.from_strokes(strokes, widths=5.0, colors=colors), num_frames=3)
    rendered = render_frames(anim, 96)
    assert len(np.unique(rendered.reshape(-1, 3), axis=0)) > 254
    out = write_outputs(anim, [tmp_path / "c.gif"], size=96)[0]
    _, _, frames = _read_gif(out)
    white = (rendered == 255).all(-1)
    assert (frames[white] == 255).all()
    assert np.abs(frames.astype(int) - rendered).mean() < 2.0


def test_quantize_keeps_background_exact():
    # many near-white colours and only a few pure-white pixels: median cut alone would merge them
    gen = np.random.default_rng(0)
    frames = gen.integers(225, 256, size=(2, 32, 32, 3), dtype=np.uint8)
    frames[:, 0, :3] = 255
    indices, palette = gif_module.quantize_frames(frames, (255, 255, 255))
    assert palette.shape[0] <= 255 and indices.max() < palette.shape[0]
    np.testing.assert_array_equal(palette[indices[:, 0, :3]], 255)
    assert np.abs(palette[indices].astype(int) - frames).mean() < 4


# ---------------------------------------------------------------- MP4
def _read_mp4(path: pathlib.Path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 3) for buf in reader]
    return meta, np.stack(frames)


def test_mp4_h264_frames_and_fps(tmp_path, anim):
    anim = Animation(anim.sketch, anim.points, fps=12.5)
    out = write_outputs(anim, [tmp_path / "a.mp4"], size=SIZE)[0]
    meta, frames = _read_mp4(out)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(12.5) and len(frames) == NUM_FRAMES
    assert np.abs(frames.astype(int) - render_frames(anim, SIZE)).mean() < 3.0


def test_mp4_pads_odd_sizes_and_plays_pingpong(tmp_path, wide_anim):
    out = write_outputs(wide_anim, [tmp_path / "w.mp4"], size=SIZE + 1, playback="pingpong")[0]
    meta, frames = _read_mp4(out)
    rendered = render_frames(wide_anim, SIZE + 1)
    height, width = rendered.shape[1:3]
    assert width % 2 == 1 or height % 2 == 1  # the case this test is about
    assert meta["size"] == (width + width % 2, height + height % 2)
    assert len(frames) == 2 * NUM_FRAMES - 2 and meta["fps"] == pytest.approx(FPS)
    assert np.abs(frames[:, :height, :width].astype(int) - rendered[playback_order(NUM_FRAMES, "pingpong")]).mean() < 4.0


# ---------------------------------------------------------------- frames folder and filmstrip
def test_frames_folder(tmp_path, anim):
    out = write_outputs(anim, [f"{tmp_path}/frames/"], size=SIZE)[0]
    assert out.is_dir()
    names = _leftovers(out)
    assert names == sorted([f"frame_{i:04d}.{ext}" for i in range(NUM_FRAMES) for ext in ("svg", "png")] + ["frames.json"])
    manifest = json.loads((out / "frames.json").read_text())
    assert manifest["num_frames"] == NUM_FRAMES and manifest["fps"] == FPS and manifest["width"] == SIZE
    rendered = render_frames(anim, SIZE)
    for frame_idx in range(NUM_FRAMES):
        assert (out / f"frame_{frame_idx:04d}.svg").read_text() == frame_svg(anim, frame_idx)
        np.testing.assert_array_equal(np.asarray(Image.open(out / f"frame_{frame_idx:04d}.png").convert("RGB")), rendered[frame_idx])
    assert _leftovers(tmp_path) == ["frames"]

    # rewriting an earlier frames folder replaces it as a whole (no stale frames)
    shorter = _animation(anim.sketch, num_frames=2)
    write_outputs(shorter, [tmp_path / "frames"], size=SIZE)
    assert len(list(out.glob("frame_*.png"))) == 2 and _leftovers(tmp_path) == ["frames"]


def test_frames_folder_never_replaces_a_foreign_folder(tmp_path, anim):
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("precious")
    with pytest.raises(InputError):
        write_outputs(anim, [tmp_path / "a.gif", keep], size=SIZE)
    assert _leftovers(keep) == ["notes.txt"] and not (tmp_path / "a.gif").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError):
        write_outputs(anim, [f"{tmp_path}/file/"], size=SIZE)


def test_filmstrip(tmp_path):
    anim = _animation(_sketch(), num_frames=12)
    out = write_outputs(anim, [tmp_path / "strip.png"], size=SIZE)[0]
    strip = np.asarray(Image.open(out).convert("RGB"))
    gap = filmstrip_module.separator_width(SIZE)
    assert strip.shape == (SIZE, 8 * SIZE + 7 * gap, 3)
    indices = filmstrip_module.filmstrip_indices(12, 8)
    assert indices[0] == 0 and indices[-1] == 11 and len(set(indices)) == 8
    rendered = render_frames(anim, SIZE, frame_indices=indices)
    for slot in range(8):
        left = slot * (SIZE + gap)
        np.testing.assert_array_equal(strip[:, left : left + SIZE], rendered[slot])
    assert (strip[:, SIZE : SIZE + gap] == filmstrip_module.SEPARATOR_RGB).all()

    out = write_outputs(anim, [tmp_path / "three.filmstrip.png"], size=SIZE, filmstrip_frames=3)[0]
    assert Image.open(out).size == (3 * SIZE + 2 * gap, SIZE)
    short = _animation(_sketch(), num_frames=2)
    out = write_outputs(short, [tmp_path / "two.png"], size=SIZE)[0]
    assert Image.open(out).size == (2 * SIZE + gap, SIZE)


# ---------------------------------------------------------------- several outputs, bad requests
def test_write_outputs_several_formats_render_once(tmp_path, anim, monkeypatch):
    calls = []
    real = frames_module.render_svg
    monkeypatch.setattr(frames_module, "render_svg", lambda *a, **k: calls.append(1) or real(*a, **k))
    targets = [tmp_path / "a.gif", tmp_path / "a.mp4", tmp_path / "a.svg", tmp_path / "a.png", f"{tmp_path}/fr/"]
    written = write_outputs(anim, targets, size=SIZE)
    assert written == [pathlib.Path(str(t)) for t in targets] and all(p.exists() for p in written)
    assert len(calls) == NUM_FRAMES


def test_write_outputs_checks_everything_first(tmp_path, anim):
    with pytest.raises(InputError):
        write_outputs(anim, [tmp_path / "a.gif", tmp_path / "a.avi"], size=SIZE)
    with pytest.raises(InputError):
        write_outputs(anim, [tmp_path / "a.gif", tmp_path / "." / "a.gif"], size=SIZE)
    with pytest.raises(ConfigError):
        write_outputs(anim, [tmp_path / "a.gif"], size=-3)
    with pytest.raises(ConfigError):
        write_outputs(anim, [])
    assert _leftovers(tmp_path) == []
    plan = check_outputs([tmp_path / "a.svg", f"{tmp_path}/fr/"])
    assert [spec.name for _, spec in plan] == ["svg", "frames"] and _leftovers(tmp_path) == []


# ---------------------------------------------------------------- interrupted writes
def _partial_then_fail(target_arg: int = 0):
    def broken(*args, **kwargs):
        pathlib.Path(args[target_arg]).write_bytes(b"half a file")
        raise RuntimeError("encoder died")

    return broken


def test_interrupted_gif_leaves_nothing_and_keeps_old_file(tmp_path, anim, monkeypatch):
    target = tmp_path / "a.gif"
    target.write_bytes(b"old")
    monkeypatch.setattr(gif_module, "_encode", lambda indices, palette, delays, path: _partial_then_fail()(path))
    with pytest.raises(RuntimeError):
        write_outputs(anim, [target], size=SIZE)
    assert _leftovers(tmp_path) == ["a.gif"] and target.read_bytes() == b"old"


def test_interrupted_mp4_leaves_nothing(tmp_path, anim, monkeypatch):
    import imageio_ffmpeg

    def broken_writer(path, *args, **kwargs):
        yield
        pathlib.Path(path).write_bytes(b"\x00\x00\x00\x18ftypmp42")
        yield
        raise BrokenPipeError("ffmpeg exited")

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", broken_writer)
    with pytest.raises(WriterError):
        write_outputs(anim, [tmp_path / "a.mp4"], size=SIZE)
    assert _leftovers(tmp_path) == []


def test_interrupted_svg_and_filmstrip_leave_nothing(tmp_path, anim, monkeypatch):
    real_write_bytes = pathlib.Path.write_bytes

    def half_write(self, data):
        real_write_bytes(self, data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_bytes", half_write)
    with pytest.raises(WriterError, match="No space left"):
        write_outputs(anim, [tmp_path / "a.svg"])
    monkeypatch.undo()
    monkeypatch.setattr(Image.Image, "save", lambda self, fp, *a, **k: _partial_then_fail()(fp))
    with pytest.raises(RuntimeError):
        write_outputs(anim, [tmp_path / "a.png"], size=SIZE)
    assert _leftovers(tmp_path) == []


def test_interrupted_frames_folder_keeps_the_old_one(tmp_path, anim, monkeypatch):
    out = write_outputs(anim, [tmp_path / "frames"], size=SIZE)[0]
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    saved = []
    real_save = Image.Image.save

    def flaky_save(self, fp, *args, **kwargs):
        if len(saved) == 2:
            raise RuntimeError("disk went away")
        saved.append(fp)
        return real_save(self, fp, *args, **kwargs)

    monkeypatch.setattr(Image.Image, "save", flaky_save)
    other = _animation(anim.sketch, seed=7)
    with pytest.raises(RuntimeError):
        write_outputs(other, [tmp_path / "frames"], size=SIZE)
    assert _leftovers(tmp_path) == ["frames"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# ---------------------------------------------------------------- round trip through the SVG reader
ROUND_TRIP_SVG = """<svg xmlns="http://www.w3.org/2000/svg" viewBox="-40 15 300 150" width="600" height="300">
  <path d="M -20 30 C 20 10 60 90 100 60 C 140 30 180 120 220 80" stroke="#204080" stroke-width="2.5" fill="none"/>
  <path d="M 0 140 C 30 100 90 160 120 130 C 150 100 30 160 0 140 Z" stroke="black" stroke-width="4" fill="none"/>
</svg>"""


def test_round_trip_through_reader(tmp_path):
    from sketchmotion import load_sketch

    source = tmp_path / "in.svg"
    source.write_text(ROUND_TRIP_SVG)
    sketch = load_sketch(source)
    anim = _animation(sketch, num_frames=3)
    out = write_outputs(anim, [tmp_path / "frames", tmp_path / "anim.svg"], size=SIZE)
    for frame_idx in range(anim.num_frames):
        _assert_reloads_as(load_sketch(out[0] / f"frame_{frame_idx:04d}.svg"), anim, frame_idx)
    # the animated SVG loads back as frame 0 (its static d), SMIL and metadata ignored
    _assert_reloads_as(load_sketch(out[1]), anim, 0)


def _assert_reloads_as(back: Sketch, anim: Animation, frame_idx: int) -> None:
    sketch = anim.sketch
    assert not back.warnings
    assert torch.equal(back.segments, sketch.segments)
    assert back.mapping.view_box == sketch.mapping.view_box
    assert [s.style.color for s in back.strokes] == [s.style.color for s in sketch.strokes]
    assert [s.style.source_width for s in back.strokes] == pytest.approx([s.style.source_width for s in sketch.strokes], abs=1e-4)
    assert [s.closed for s in back.strokes] == [s.closed for s in sketch.strokes]
    expected = sketch.mapping.to_source(anim.points[frame_idx].double())
    got = back.mapping.to_source(back.points.double())
    torch.testing.assert_close(got, expected, atol=1e-4, rtol=0)


def test_corpus_round_trip(corpus, tmp_path):
    from sketchmotion import load_sketch

    for index, source in enumerate(corpus):
        sketch = load_sketch(source)
        anim = _animation(sketch, num_frames=2, seed=index)
        folder = write_outputs(anim, [tmp_path / f"frames_{index}"], size=16)[0]
        _assert_reloads_as(load_sketch(folder / "frame_0001.svg"), anim, 1)
