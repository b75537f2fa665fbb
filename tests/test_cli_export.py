"""``sketchmotion export``: success paths and every class of bad input (exit 2, one red line)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
from PIL import Image, ImageSequence
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion_cli.app import app

SVG_NS = "{http://www.w3.org/2000/svg}"
NUM_FRAMES = 4


@pytest.fixture
def animation_file(tmp_path, two_stroke_sketch):
    gen = torch.Generator().manual_seed(0)
    points = two_stroke_sketch.points[None] + torch.randn(NUM_FRAMES, two_stroke_sketch.num_points, 2, generator=gen) * 3
    return Animation(two_stroke_sketch, points, fps=8).save(tmp_path / "run.npz")


def _run(*args: str):
    return CliRunner().invoke(app, ["export", *args])


def _gif_durations(path):
    with Image.open(path) as image:
        return [frame.info["duration"] for frame in ImageSequence.Iterator(image)]


def _smil_values(path) -> list[str]:
    animate = ET.parse(path).getroot().find(f"{SVG_NS}path/{SVG_NS}animate")
    return animate.get("values").split(";")


def _one_error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    return lines[0]


def test_export_writes_every_format(tmp_path, animation_file):
    out = tmp_path / "out"
    result = _run(str(animation_file), "-o", f"{out}/a.gif", "-o", f"{out}/a.mp4", "-o", f"{out}/a.svg", "-o", f"{out}/a.png", "-o", f"{out}/frames/", "--size", "48")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["a.gif", "a.mp4", "a.png", "a.svg", "frames"]
    assert len(list((out / "frames").glob("frame_*.png"))) == NUM_FRAMES
    assert len(_gif_durations(out / "a.gif")) == NUM_FRAMES
    assert Image.open(out / "a.png").size[1] == 48
    for name in ("a.gif", "a.mp4", "a.svg", "a.png", "frames"):
        assert name in result.stdout
    assert f"{NUM_FRAMES} frames at 8 fps" in result.stdout


def test_export_accepts_a_run_folder(tmp_path, animation_file):
    run = tmp_path / "run"
    run.mkdir()
    animation_file.rename(run / "animation.npz")
    result = _run(str(run), "-o", str(tmp_path / "a.svg"))
    assert result.exit_code == 0, result.output
    assert len(_smil_values(tmp_path / "a.svg")) == NUM_FRAMES
    (run / "animation.npz").unlink()
    result = _run(str(run), "-o", str(tmp_path / "b.svg"))
    assert result.exit_code == 2 and "animation.npz" in _one_error_line(result)


def test_export_fps_resamples_and_pingpong(tmp_path, animation_file):
    """--fps 20 keeps the clip's 0.5 s (4 frames at 8 fps): 10 frames, played forward then back."""
    result = _run(str(animation_file), "-o", str(tmp_path / "a.gif"), "-o", str(tmp_path / "a.svg"), "--fps", "20", "--pingpong", "--size", "32")
    assert result.exit_code == 0, result.output
    resampled = 10
    durations = _gif_durations(tmp_path / "a.gif")
    assert len(durations) == 2 * resampled - 2 and set(durations) == {50}
    assert len(_smil_values(tmp_path / "a.svg")) == 2 * resampled - 2
    root = ET.parse(tmp_path / "a.svg").getroot()
    assert float(root.find(f"{SVG_NS}path/{SVG_NS}animate").get("dur").rstrip("s")) == pytest.approx((2 * resampled - 2) / 20)


def test_export_smooth_svg_and_background(tmp_path, animation_file):
    result = _run(str(animation_file), "-o", str(tmp_path / "a.svg"), "-o", str(tmp_path / "a.png"), "--smooth-svg", "--background", "#000080", "--size", "32")
    assert result.exit_code == 0, result.output
    assert len(_smil_values(tmp_path / "a.svg")) == NUM_FRAMES + 1
    pixels = np.asarray(Image.open(tmp_path / "a.png").convert("RGB")).reshape(-1, 3)
    colors, counts = np.unique(pixels, axis=0, return_counts=True)
    assert colors[counts.argmax()].tolist() == [0, 0, 128]  # navy background, as asked


@pytest.mark.parametrize(
    "args, needle",
    [
        (["{missing}", "-o", "{tmp}/a.gif"], "not found"),
        (["{garbage}", "-o", "{tmp}/a.gif"], "not a sketchmotion animation"),
        (["{anim}"], "no output"),
        (["{anim}", "-o", "{tmp}/a.webm"], "no writer for '.webm'"),
        (["{anim}", "-o", "{tmp}/a.gif", "--size", "0"], "size"),
        (["{anim}", "-o", "{tmp}/a.gif", "--fps", "0"], "--fps"),
        (["{anim}", "-o", "{tmp}/a.gif", "--fps", "inf"], "--fps"),
        (["{anim}", "-o", "{tmp}/a.gif", "--background", "not-a-colour"], "background"),
        (["{anim}", "-o", "{tmp}/a.gif", "-o", "{tmp}/a.gif"], "twice"),
        (["{anim}", "-o", "{tmp}/busy/"], "other files"),
    ],
)
def test_export_bad_input_exits_2_with_one_line(tmp_path, animation_file, args, needle):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"\x89PNG not an animation")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("x")
    fields = {"missing": tmp_path / "missing.npz", "garbage": garbage, "anim": animation_file, "tmp": tmp_path}
    result = _run(*[arg.format(**fields) for arg in args])
    assert result.exit_code == 2, result.output
    assert needle in _one_error_line(result)
    assert not (tmp_path / "a.gif").exists() and not (tmp_path / "a.webm").exists()
    assert (tmp_path / "busy" / "keep.txt").exists()


def test_export_is_listed_in_help():
    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0 and "export" in result.stdout
    result = CliRunner().invoke(app, ["export", "--help"])
    assert result.exit_code == 0
    for option in ("--output", "--size", "--fps", "--interpolate", "--pingpong", "--filmstrip-frames"):
        assert option in result.stdout
