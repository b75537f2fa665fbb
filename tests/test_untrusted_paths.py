"""Paths, outputs and run time of untrusted input (issue 26): nothing written outside the named
folder, nothing of the user's deleted, no Rich markup error, the raster crash refused before the
optimisation, and a bounded rasterizer cost for strokes far outside the canvas."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.batch import BatchSettings, plan_runs
from sketchmotion.errors import ConfigError, InputError, OutputPathError, SVGError
from sketchmotion.evaluation.records import read_manifest
from sketchmotion.runs import RunFolder
from sketchmotion.runs.folder import append_json_line
from sketchmotion.svg.reader import load_sketch
from sketchmotion.svg.sketch import CanvasMapping, Sketch
from sketchmotion.testing import make_tiny_text_to_video
from sketchmotion.writers import MAX_RASTER_PIXELS, raster_size, render_frames, write_outputs
from sketchmotion_cli.app import app

runner = CliRunner()
SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" viewBox="{vb}">'
    '<g id="{group}"><path d="M 10 30 C 30 10 60 10 90 30" stroke="black" fill="none" stroke-width="4"/></g>'
    '<g id="other"><path d="M 20 80 L 50 60 L 80 80" stroke="black" fill="none" stroke-width="3"/></g>{extra}</svg>'
)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    return make_tiny_text_to_video(tmp_path_factory.mktemp("paths-model") / "t2v")


def _svg(folder: Path, name: str = "arc.svg", vb: str = "0 0 100 100", group: str = "arc", extra: str = "") -> Path:
    path = folder / name
    path.write_text(SVG.format(vb=vb, group=group, extra=extra))
    return path


def _cli(*args):
    return runner.invoke(app, [str(arg) for arg in args], catch_exceptions=False)


def _error(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:"), (result.exit_code, result.stderr)
    return lines[0]


def _manifest(folder: Path, names: list[str | None]) -> Path:
    _svg(folder)
    lines = [{"sketch": "arc.svg", "prompt": "moves", **({"name": name} if name is not None else {})} for name in names]
    path = folder / "runs.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return path


# ---------------------------------------------------------------- manifest names
@pytest.mark.parametrize("name", ["../../x", "/tmp/elsewhere", "a/../b", "./h", "a//b", "..", ".", "a\\b", "tab\there", "x" * 256])
def test_a_manifest_name_that_is_not_one_folder_name_is_refused(tmp_path, name):
    out = tmp_path / "out"
    manifest = _manifest(tmp_path, [name])
    with pytest.raises(InputError, match="manifest line 1: run name"):
        plan_runs(read_manifest(manifest, require=("sketch", "prompt")), out, BatchSettings(model="toy"))
    message = _error(_cli("batch", manifest, "--out", out, "--model", "toy"))
    assert "run name" in message and "give another" in message
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["arc.svg", "runs.jsonl"]


@pytest.mark.parametrize(("first", "second"), [("h", "h"), ("h", "H"), ("caf\u00e9", "cafe\u0301"), (None, "arc")])
def test_two_lines_are_one_folder_only_if_their_names_are_equal_and_that_is_refused(tmp_path, first, second):
    manifest = _manifest(tmp_path, [first, second])
    message = _error(_cli("batch", manifest, "--out", tmp_path / "out", "--model", "toy"))
    assert "manifest lines 1 and 2 both make runs named" in message
    assert not (tmp_path / "out").exists()


def test_distinct_names_plan_distinct_folders_inside_out(tmp_path):
    manifest = _manifest(tmp_path, ["h", "h2", "h.v1"])
    runs = plan_runs(read_manifest(manifest, require=("sketch", "prompt")), tmp_path / "out", BatchSettings(model="toy"))
    assert [run.run_dir for run in runs] == [tmp_path / "out" / "paper" / name for name in ("h", "h2", "h.v1")]


def test_batch_refuses_a_planned_folder_of_another_program(tmp_path):
    manifest = _manifest(tmp_path, ["h"])
    foreign = tmp_path / "out" / "paper" / "h"
    foreign.mkdir(parents=True)
    (foreign / "config.json").write_text('{"name": "some other project"}')
    (foreign / "animation.npz").write_bytes(b"theirs")
    message = _error(_cli("batch", manifest, "--out", tmp_path / "out", "--model", "toy"))
    assert "is not a run folder of sketchmotion" in message and "paper/h" in message
    assert (foreign / "config.json").read_text() == '{"name": "some other project"}'
    assert (foreign / "animation.npz").read_bytes() == b"theirs"


def test_batch_refuses_a_planted_link_in_place_of_a_run_folder(tmp_path):
    manifest = _manifest(tmp_path, ["h"])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "out" / "paper").mkdir(parents=True)
    (tmp_path / "out" / "paper" / "h").symlink_to(elsewhere, target_is_directory=True)
    message = _error(_cli("batch", manifest, "--out", tmp_path / "out", "--model", "toy"))
    assert "is a symbolic link" in message and list(elsewhere.iterdir()) == []


# ---------------------------------------------------------------- run folders
def test_which_folders_are_run_folders(tmp_path):
    assert RunFolder(tmp_path / "new").is_run_folder()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert RunFolder(empty).is_run_folder()
    failed_early = tmp_path / "failed"  # a batch run that failed before writing its config
    failed_early.mkdir()
    (failed_early / "attempts.jsonl").write_text('{"event": "start"}\n')
    (failed_early / ".animation.4242-0badcafe.part.npz").write_bytes(b"")
    assert RunFolder(failed_early).is_run_folder()
    ours = tmp_path / "ours"
    ours.mkdir()
    (ours / "config.json").write_text(json.dumps({"sketch": "a.svg", "prompt": "p", "optim": {}, "losses": {}}))
    (ours / "my-export.gif").write_bytes(b"GIF89a")  # the user's outputs beside the run's files
    assert RunFolder(ours).is_run_folder()
    for name, content in (("project", '{"name": "x"}'), ("broken", "{"), ("list", "[1, 2]"), ("shaped", '{"sketch": 1, "prompt": 2, "optim": 3, "losses": 4}')):
        foreign = tmp_path / name
        foreign.mkdir()
        (foreign / "config.json").write_text(content)
        assert not RunFolder(foreign).is_run_folder(), name
    other_files = tmp_path / "photos"
    other_files.mkdir()
    (other_files / "holiday.jpg").write_bytes(b"\xff\xd8")
    assert not RunFolder(other_files).is_run_folder()
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "config.json").symlink_to(ours / "config.json")
    assert not RunFolder(linked).is_run_folder()
    (tmp_path / "file").write_text("x")
    assert not RunFolder(tmp_path / "file").is_run_folder()


def test_run_dir_refuses_a_foreign_folder_and_leaves_its_config(tiny_model, tmp_path):
    sketch = _svg(tmp_path)
    project = tmp_path / "project"
    project.mkdir()
    original = '{"compilerOptions": {"strict": true}}'
    (project / "config.json").write_text(original)
    message = _error(_cli("animate", sketch, "p", "--model", tiny_model, "--steps", 1, "--frames", 2, "--size", 16,
                          "--device", "cpu", "--run-dir", project))
    assert "is not a run folder of sketchmotion" in message and "--run-dir" in message
    assert (project / "config.json").read_text() == original
    assert sorted(p.name for p in project.iterdir()) == ["config.json"]


def test_attempts_are_never_appended_through_a_link_or_to_a_fifo(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep\n")
    run = tmp_path / "run"
    run.mkdir()
    (run / "attempts.jsonl").symlink_to(target)
    with pytest.raises(OutputPathError, match="symbolic link"):
        RunFolder(run).append_attempt({"event": "start"})
    assert target.read_text() == "keep\n" and RunFolder(run).attempts() == []
    dangling = tmp_path / "dangling.jsonl"
    dangling.symlink_to(tmp_path / "nowhere" / "made.txt")
    with pytest.raises(OutputPathError):
        append_json_line(dangling, {"event": "start"})
    assert not (tmp_path / "nowhere").exists()
    fifo = tmp_path / "fifo.jsonl"
    os.mkfifo(fifo)
    done = threading.Event()

    def append() -> None:
        with pytest.raises(OutputPathError):
            append_json_line(fifo, {"event": "start"})
        done.set()

    worker = threading.Thread(target=append, daemon=True)
    worker.start()
    worker.join(5.0)
    assert done.is_set(), "appending to a FIFO without a reader blocked"
    append_json_line(run / "own.jsonl", {"event": "start"})  # a regular file is appended as before
    assert json.loads((run / "own.jsonl").read_text()) == {"event": "start"}


def test_a_batch_run_whose_log_is_a_planted_link_fails_alone(tiny_model, tmp_path):
    from sketchmotion.batch.worker import RunWorker

    manifest = _manifest(tmp_path, ["h"])
    settings = BatchSettings(presets=("livesketch",), steps=1, num_frames=2, render_size=16, model=str(tiny_model), device="cpu", preview=False)
    run = plan_runs(read_manifest(manifest, require=("sketch", "prompt")), tmp_path / "out", settings)[0]
    run.run_dir.mkdir(parents=True)
    target = tmp_path / "precious.txt"
    target.write_text("keep\n")
    (run.run_dir / "attempts.jsonl").symlink_to(target)
    outcome = RunWorker(settings).execute(run, "session")
    assert outcome.row.status == "failed" and "symbolic link" in outcome.row.error
    assert target.read_text() == "keep\n" and (run.run_dir / "attempts.jsonl").is_symlink()


def test_another_configuration_cleanup_removes_only_regular_files_of_our_names(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoint.pt").mkdir(parents=True)  # a folder of our name: not ours
    (run / "checkpoint.pt" / "inside.txt").write_text("theirs")
    target = tmp_path / "elsewhere.npz"
    target.write_bytes(b"theirs")
    (run / "animation.npz").symlink_to(target)
    (run / "history.json").write_text("[]")
    (run / "notes.txt").write_text("mine")
    RunFolder(run).remove_results()
    assert (run / "checkpoint.pt" / "inside.txt").read_text() == "theirs"
    assert target.read_bytes() == b"theirs" and (run / "animation.npz").is_symlink()
    assert not (run / "history.json").exists() and (run / "notes.txt").read_text() == "mine"


# ---------------------------------------------------------------- frames folder
def _animation(mapping: CanvasMapping | None = None, num_frames: int = 3) -> Animation:
    base = Sketch.from_strokes([[[30, 30], [80, 20], [150, 60], [200, 120]]], widths=[4.0])
    sketch = Sketch(base.points, base.segments, base.strokes, base.canvas_size, mapping or base.mapping)
    return Animation(sketch, sketch.points[None].repeat(num_frames, 1, 1), fps=8.0)


def test_frames_folder_keeps_a_subfolder_or_link_named_like_a_frame(tmp_path):
    out = tmp_path / "frames"
    (out / "frame_0000.png").mkdir(parents=True)
    (out / "frame_0000.png" / "photo.jpg").write_bytes(b"theirs")
    with pytest.raises(InputError, match="frame_0000.png"):
        write_outputs(_animation(), [f"{out}/"], size=16)
    assert (out / "frame_0000.png" / "photo.jpg").read_bytes() == b"theirs"

    linked = tmp_path / "linked"
    linked.mkdir()
    target = tmp_path / "precious.png"
    target.write_bytes(b"theirs")
    (linked / "frame_0001.png").symlink_to(target)
    with pytest.raises(InputError, match="frame_0001.png"):
        write_outputs(_animation(), [f"{linked}/"], size=16)
    assert target.read_bytes() == b"theirs" and (linked / "frame_0001.png").is_symlink()


def test_frames_folder_replaces_only_its_own_files_one_by_one(tmp_path):
    out = tmp_path / "frames"
    write_outputs(_animation(num_frames=3), [f"{out}/"], size=16)
    (tmp_path / ".frames.old").mkdir()  # the name the old folder once went aside under: a user's folder now
    (tmp_path / ".frames.old" / "keep.txt").write_text("mine")
    write_outputs(_animation(num_frames=2), [f"{out}/"], size=16)
    assert sorted(p.name for p in out.iterdir()) == ["frame_0000.png", "frame_0000.svg", "frame_0001.png", "frame_0001.svg", "frames.json"]
    assert (tmp_path / ".frames.old" / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".frames.old", "frames"]


# ---------------------------------------------------------------- Rich markup
def test_markup_in_paths_warnings_and_ids_prints_literally(tiny_model, tmp_path):
    (tmp_path / "in[").mkdir()
    sketch = _svg(tmp_path / "in[", "b]kite.svg", group="[/x]", extra='<use xlink:href="#[/missing]"/>')  # .../in[/b]kite.svg
    out = tmp_path / "a[/]b.gif"  # a folder "a[" is made for it
    result = _cli("animate", sketch, "p", "--object", "[/x]=moving left", "--model", tiny_model, "--steps", 1, "--frames", 2,
                  "--size", 16, "--device", "cpu", "--run-dir", tmp_path / "run[red]", "-o", out, "--export-size", 16)
    assert result.exit_code == 0, result.output
    assert "#[/missing]" in result.stderr  # the reader's warning, as written
    assert f"wrote {out}" in result.stdout and "run[red]" in result.stdout
    assert out.is_file()
    message = _error(_cli("animate", tmp_path / "[/x].svg", "p"))
    assert message == f"error: sketch not found: {tmp_path / '[/x].svg'}"
    message = _error(_cli("export", tmp_path / "none[/i].npz", "-o", tmp_path / "x.gif"))
    assert "none[/i].npz" in message


# ---------------------------------------------------------------- raster sizes
@pytest.mark.parametrize("attributes", ['viewBox="0 0 100 33"', 'viewBox="0 0 100 33.5" width="100" height="33.5"',
                                        'viewBox="0 0 100 100" width="10mm" height="33mm"', 'viewBox="0 0 100 100" width="1in" height="3pc"',
                                        'width="300" height="17"'])
def test_raster_size_is_what_resvg_renders(tmp_path, attributes):
    path = tmp_path / "a.svg"
    path.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" {attributes}><path d="M 1 1 L 5 5" stroke="black"/></svg>')
    animation = Animation.static(load_sketch(path), 1)
    for width in (16, 17, 64, 512):
        assert raster_size(animation.sketch, width) == tuple(render_frames(animation, width).shape[2:0:-1]), width


def test_a_tall_viewbox_is_refused_when_read(tmp_path):
    path = _svg(tmp_path, vb="0 0 10 10000000")
    with pytest.raises(SVGError, match="at most 32 is accepted"):
        load_sketch(path)
    assert load_sketch(_svg(tmp_path, "ok.svg", vb="0 0 10 320")).mapping.view_box[3] == 320


def test_oversized_raster_frames_are_refused_before_resvg(tmp_path):
    tall = _animation(CanvasMapping(scale=1.0, view_box=(0.0, 0.0, 10.0, 1e7)))  # a hand-made animation file
    assert raster_size(tall.sketch, 512) == (512, 512_000_000)
    for output in ("a.gif", "a.mp4", "a.png", "frames/"):
        with pytest.raises(ConfigError, match="MAX_RASTER_PIXELS"):
            write_outputs(tall, [tmp_path / "a.svg", tmp_path / output], size=512)
    assert list(tmp_path.iterdir()) == []  # checked before anything is written
    write_outputs(tall, [tmp_path / "a.svg", tmp_path / "a.html"], size=512)  # vector outputs need no pixmap
    from sketchmotion.evaluation.evaluate import render_animation_frames

    with pytest.raises(ConfigError, match="MAX_FRAME_ASPECT"):  # eval: its frames would be 1 px wide slivers
        render_animation_frames(tall, 64)
    narrow = _animation(CanvasMapping(scale=1.0, view_box=(0.0, 0.0, 10.0, 300.0)))
    assert render_animation_frames(narrow, 64).shape == (3, 64, 64, 3)  # fitted by its height
    assert 4096 * 4096 <= MAX_RASTER_PIXELS


def test_animate_refuses_an_oversized_export_before_the_first_step(tiny_model, tmp_path):
    from sketchmotion.optim import RunConfig
    from sketchmotion.pipeline import animate

    sketch = _svg(tmp_path, vb="0 0 10 320")  # accepted when read, 32 times as tall as wide
    config = RunConfig(sketch=str(sketch), prompt="p", model=str(tiny_model), device="cpu")
    config.optim.steps, config.optim.num_frames, config.optim.render_size = 1, 2, 16
    steps: list[int] = []
    with pytest.raises(ConfigError, match="the frames of .*a.gif would be 4096 x 131072 px"):
        animate(config, outputs=[tmp_path / "a.gif"], run_dir=tmp_path / "run", export_size=4096, progress=lambda info: steps.append(info.step))
    assert steps == [] and not (tmp_path / "run").exists()
    message = _error(_cli("animate", sketch, "p", "--model", tiny_model, "--steps", 1, "--frames", 2, "--size", 16, "--device", "cpu",
                          "--run-dir", tmp_path / "run", "-o", tmp_path / "a.gif", "--export-size", 4096))
    assert "MAX_RASTER_PIXELS" in message and not (tmp_path / "run").exists()
    message = _error(_cli("animate", _svg(tmp_path, "tall.svg", vb="0 0 10 10000000"), "p", "--model", tiny_model, "--steps", 1,
                          "--device", "cpu", "--run-dir", tmp_path / "run"))
    assert "MAX_FRAME_ASPECT" in message and not (tmp_path / "run").exists()


# ---------------------------------------------------------------- rasterizer work for far-out strokes
def test_rasterizer_work_stays_bounded_for_strokes_flung_far_outside_the_canvas(monkeypatch):
    """One segment of the horse becomes a line 2e5 px long through the canvas (its pieces, capped per
    span, are then ~200 px tall): the rows and (pixel, piece) pairs the rasterizer handles stay within
    2x of the drawing's own (they grew 24x when every piece was padded to the tallest one)."""
    import sketchmotion.render.rasterizer as rasterizer
    from sketchmotion.render import rasterize, sample_polyline

    sketch = load_sketch(Path(__file__).resolve().parents[1] / "examples" / "horse.svg")
    work: dict[str, int] = {}
    real = rasterizer._row_spans

    def counted(*args):
        spans = real(*args)
        work["rows"] = work.get("rows", 0) + spans["count"].numel()
        work["pairs"] = work.get("pairs", 0) + int(spans["count"].sum())
        return spans

    monkeypatch.setattr(rasterizer, "_row_spans", counted)

    def cost(points: torch.Tensor) -> dict[str, int]:
        work.clear()
        points = points.clone().requires_grad_(True)
        coverage = rasterize(points, sketch.segments, sketch.segment_widths, 256, segment_stroke=sketch.segment_stroke)
        coverage.sum().backward()
        assert torch.isfinite(points.grad).all()
        work["pieces"] = sample_polyline(points.detach(), sketch.segments, sketch.segment_widths, 256,
                                         segment_stroke=sketch.segment_stroke).num_pieces
        return dict(work)

    frames = sketch.points[None].repeat(4, 1, 1)
    normal = cost(frames)
    far = frames.clone()
    a, b, c, d = sketch.segments[0].tolist()
    for index, y in ((a, -1e5), (b, -3e4), (c, 3e4), (d, 1e5)):
        far[:, index] = torch.tensor([128.0, y])
    flung = cost(far)
    for key in ("rows", "pairs", "pieces"):
        assert flung[key] <= 2 * normal[key], (key, normal, flung)


def test_the_cli_makes_openmp_threads_sleep_while_they_wait():
    """Spinning OpenMP waits made toy steps 15x slower on a busy 2-core machine (10 s instead of 0.64 s):
    the CLI package sets OMP_WAIT_POLICY=PASSIVE before torch loads, unless the user set it."""
    import subprocess
    import sys

    code = "import os, sketchmotion_cli; print(os.environ['OMP_WAIT_POLICY'])"
    env = {key: value for key, value in os.environ.items() if key != "OMP_WAIT_POLICY"}
    root = Path(__file__).resolve().parents[1]
    ours = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=True)
    theirs = subprocess.run([sys.executable, "-c", code], env={**env, "OMP_WAIT_POLICY": "ACTIVE"}, cwd=root,
                            capture_output=True, text=True, check=True)
    assert (ours.stdout.strip(), theirs.stdout.strip()) == ("PASSIVE", "ACTIVE")
