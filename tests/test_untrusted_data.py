"""Files a user hands the tool besides SVG are untrusted (issue 26, the data formats).

One test per class of hostile input: a checkpoint whose unpickling would create a file, an
``.npz`` whose member inflates to GBs, a GIF declaring a 9000 x 9000 screen, an MP4 of 4096 x 4096
frames, a ``config.json`` with wrong types or out-of-range values, a FIFO or ``/dev/zero`` where a
file is expected, a history holding NaN, a model folder asking for 1e9 timesteps or holding only
pickle weights, an objects file defining ``rest``. Each must be one typed error (CLI exit code 2,
one line), read within a small memory budget and without waiting. ``--resume`` from another
folder reads the run's own sketch. The hostile files are built in ``hostile_files.py``; the fuzz
of the same formats is ``test_fuzz_data.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from sketchmotion import Animation
from sketchmotion.errors import AnimationFileError, CheckpointError, ConfigError, InputError, ModelNotFoundError
from sketchmotion.evaluation.recovery import synthetic_sketch
from sketchmotion.limits import MAX_FRAMES, MAX_SEED
from sketchmotion.optim import RunConfig
from sketchmotion.runs.folder import RunFolder, RunStatus, load_checkpoint, save_checkpoint
from sketchmotion.svg.writer import sketch_to_svg
from sketchmotion.video_io import read_video_frames, video_info
from sketchmotion_cli.app import app

from hostile_files import DELETE, deflated_zeros, gif, header_member, mutated_header, npy_header, raw_zip, valid_header

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data" / "untrusted"
MEMORY_BUDGET_MB = 120
"""Peak memory a refused hostile input may add to the process (its declared sizes are GBs)."""


def _cli(*args: str):
    return CliRunner().invoke(app, list(args))


def _one_error_line(result) -> str:
    """The one ``error:`` line of a failed command (a progress bar drawn before it may stand above it)."""
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and result.output.rstrip().endswith(errors[0].rstrip()), result.output
    assert "internal error" not in errors[0] and "Traceback" not in result.output, result.output
    return errors[0]


def _finishes(function, timeout: float = 20.0):
    """Run ``function`` in a thread; fail (instead of hanging the suite) if it has not returned in ``timeout`` s."""
    outcome: dict = {}

    def work() -> None:
        try:
            outcome["value"] = function()
        except BaseException as exc:  # handed to the test
            outcome["error"] = exc

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    thread.join(timeout)
    assert not thread.is_alive(), f"{function} still running after {timeout} s (blocked on a FIFO?)"
    if "error" in outcome:
        raise outcome["error"]
    return outcome.get("value")


def _peak_memory_mb(code: str) -> tuple[float, str]:
    """Run ``code`` in a fresh interpreter (sketchmotion imported first); its peak RSS increase (MB) and output."""
    script = (
        "import resource, sys\n"
        "import sketchmotion.animation, sketchmotion.video_io, numpy, torch\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        f"{code}\n"
        "print('PEAK', (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    peak = float(done.stdout.strip().splitlines()[-1].split()[1])
    return peak, done.stdout


def _small_inputs(folder: Path) -> tuple[Path, Path]:
    """A sketch and a target animation of it (target guidance: no prior to load)."""
    from sketchmotion import load_sketch

    svg = folder / "small.svg"
    svg.write_text(sketch_to_svg(synthetic_sketch(), coordinates="canvas"))
    loaded = load_sketch(svg, canvas_size=128)
    Animation(loaded, loaded.points[None] + torch.linspace(0, 6, 4)[:, None, None], fps=8).save(folder / "target.npz")
    return svg, folder / "target.npz"


@pytest.fixture
def small_run(tmp_path):
    svg, target = _small_inputs(tmp_path)
    return tmp_path, svg, target


def _run_args(svg: Path, target: Path, run_dir: Path, steps: int = 2) -> list[str]:
    return ["animate", str(svg), "--target", str(target), "--steps", str(steps), "--size", "32", "--frames", "4",
            "--canvas", "128", "--motion", "field", "--run-dir", str(run_dir)]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """ONE real 2-step run, started from its folder with relative paths; tests copy its run folder."""
    folder = tmp_path_factory.mktemp("finished")
    svg, target = _small_inputs(folder)
    here = os.getcwd()
    os.chdir(folder)
    try:
        result = _cli(*_run_args(Path(svg.name), Path(target.name), Path("run")))
    finally:
        os.chdir(here)
    assert result.exit_code == 0, result.output
    return folder / "run", svg, target


def _copy_run(finished_run, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(finished_run[0], tmp_path / "run"))


# ---------------------------------------------------------------------------------------------- checkpoints
class _Planted:
    """Unpickled by a full ``torch.load``, it creates a file: what a hostile checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_checkpoint_that_would_run_code_is_refused_and_runs_nothing(finished_run, tmp_path):
    run_dir = _copy_run(finished_run, tmp_path)
    # the payload works: a full unpickle creates its file
    probe = tmp_path / "probe.pt"
    torch.save({"x": _Planted(tmp_path / "probe-ran")}, probe)
    torch.load(probe, weights_only=False)
    assert (tmp_path / "probe-ran").exists()
    marker = tmp_path / "planted-ran"
    state = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    state["history"].append(_Planted(marker))
    torch.save(state, run_dir / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="could run code"):
        load_checkpoint(run_dir / "checkpoint.pt")
    assert not marker.exists()
    result = _cli("animate", "--resume", str(run_dir), "--steps", "4")
    assert result.exit_code == 2, result.output
    assert "checkpoint" in _one_error_line(result)
    assert not marker.exists()


def test_what_a_run_saves_loads_weights_only_and_a_resume_from_elsewhere_reads_its_own_sketch(finished_run, tmp_path, monkeypatch):
    _, svg, target = finished_run
    run_dir = _copy_run(finished_run, tmp_path)
    config = json.loads((run_dir / "config.json").read_text())
    assert Path(config["sketch"]).is_absolute() and Path(config["target"]).is_absolute()  # given relative, written absolute
    assert Path(config["sketch"]).resolve() == svg.resolve() and Path(config["target"]).resolve() == target.resolve()
    torch.load(run_dir / "checkpoint.pt", weights_only=True)  # every value is plain
    # another folder with another small.svg of the same topology: the resume must not read it
    sketch = synthetic_sketch()
    points = sketch.points.clone()
    points[:4] += torch.tensor([30.0, 10.0])  # one stroke moved: the same topology, another drawing
    (tmp_path / "small.svg").write_text(sketch_to_svg(sketch.with_points(points), coordinates="canvas"))
    (tmp_path / "target.npz").write_bytes(b"not this one")
    monkeypatch.chdir(tmp_path)
    result = _cli("animate", "--resume", str(run_dir), "--steps", "4")
    assert result.exit_code == 0, result.output
    done = Animation.load(run_dir / "animation.npz")
    from sketchmotion import load_sketch

    assert done.metadata["steps"] == 4
    assert torch.equal(done.sketch.points, load_sketch(svg, canvas_size=128).points)
    # a config written by hand with a relative path: relative to the run folder, whatever the current folder
    config["sketch"] = "../small.svg"
    (run_dir / "config.json").write_text(json.dumps(config))
    assert RunConfig.load(run_dir / "config.json").sketch == str(run_dir / ".." / "small.svg")


def test_save_checkpoint_makes_every_value_plain(tmp_path):
    from enum import Enum

    class Kind(Enum):
        A = "a"

    state = {"step": np.int64(3), "model": {"w": torch.ones(2)}, "opt_local": {}, "opt_global": {},
             "generator": torch.Generator().get_state(), "torch_rng": torch.get_rng_state(),
             "history": [{"sds": np.float32(1.5), "arr": np.arange(3)}], "config": {"path": Path("x.svg"), "kind": Kind.A}}
    save_checkpoint(tmp_path / "c.pt", state)
    back = load_checkpoint(tmp_path / "c.pt")
    assert back["step"] == 3 and isinstance(back["step"], int)
    assert back["history"][0]["sds"] == 1.5 and torch.equal(back["history"][0]["arr"], torch.arange(3))
    assert back["config"] == {"path": "x.svg", "kind": "a"}


@pytest.mark.parametrize("state, needle", [
    ([1, 2], "not a state dict"),
    ({"step": 0}, "no 'model'"),
    ({"step": -1, "model": {}, "opt_local": {}, "opt_global": {}, "generator": torch.zeros(4, dtype=torch.uint8),
      "torch_rng": torch.zeros(4, dtype=torch.uint8), "history": []}, "step"),
    ({"step": 1, "model": {}, "opt_local": {}, "opt_global": {}, "generator": torch.zeros(4), "torch_rng": torch.zeros(4),
      "history": []}, "random generator"),
])
def test_a_checkpoint_of_another_form_is_one_typed_error(tmp_path, state, needle):
    torch.save(state, tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match=needle):
        load_checkpoint(tmp_path / "c.pt")
    (tmp_path / "d.pt").write_bytes(b"PK\x03\x04 damaged")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "d.pt")


# ---------------------------------------------------------------------------------------------- npz
def _npz_bombs(folder: Path) -> tuple[Path, Path]:
    """``bomb.npz``: 2 GB declared and 2 GB inflating from 2 MB; ``liar.npz``: its points declare 4
    frames of the sketch but inflate to 2 GB."""
    sketch = synthetic_sketch()
    gigabytes = 2 << 30
    bomb, liar = folder / "bomb.npz", folder / "liar.npz"
    raw_zip(bomb, {"points.npy": deflated_zeros(npy_header((1, gigabytes // 8, 2), "<f4"), gigabytes),
                    "header.npy": header_member(valid_header(sketch))})
    raw_zip(liar, {"points.npy": deflated_zeros(npy_header((4, sketch.num_points, 2), "<f4"), gigabytes),
                    "header.npy": header_member(valid_header(sketch))})
    return bomb, liar


def test_an_npz_bomb_is_refused_from_its_header_without_inflating(tmp_path):
    bomb, liar = _npz_bombs(tmp_path)
    assert bomb.stat().st_size < 3 * 2**20
    with pytest.raises(AnimationFileError, match="points a frame"):
        Animation.load(bomb)
    assert Animation.load(liar).num_frames == 4  # read as far as it declares


def test_a_valid_animation_of_too_many_frames_is_refused_before_reading(tmp_path):
    sketch = synthetic_sketch()
    path = tmp_path / "long.npz"
    np.savez_compressed(path, points=np.zeros((MAX_FRAMES + 1, sketch.num_points, 2), np.float32), header=np.array(valid_header(sketch)))
    with pytest.raises(AnimationFileError, match=f"{MAX_FRAMES + 1} frames"):
        Animation.load(path)
    result = _cli("export", str(path), "-o", str(tmp_path / "a.svg"))
    assert result.exit_code == 2 and f"limit is 1 to {MAX_FRAMES}" in _one_error_line(result)


@pytest.mark.parametrize("path, value, needle", [
    (("sketch", "mapping", "scale"), 0, "mapping.scale"),
    (("sketch", "mapping", "scale"), float("nan"), "mapping.scale"),
    (("sketch", "mapping", "scale"), float("inf"), "mapping.scale"),
    (("sketch", "mapping", "view_box"), [0, 0, 10], "view_box"),
    (("sketch", "segments", 0, 0), 10**6, "segments index"),
    (("sketch", "strokes", 0, "style", "color"), '#000" onload="alert(1)', "color"),
    (("sketch", "strokes", 0, "style", "linecap"), "round;x", "linecap"),
    (("sketch", "strokes", 0, "segment_start"), 1, "segment_start"),
    (("sketch", "strokes"), [], "strokes"),
    (("sketch", "points"), "many", "points"),
    (("sketch", "canvas_size"), True, "canvas_size"),
    (("sketch", "canvas_size"), 10**9, "canvas_size"),
    (("sketch", "mapping"), DELETE, "missing 'mapping'"),
    (("sketch",), DELETE, "sketch"),
    (("fps",), "8", "fps"),
    (("fps",), 0, "fps"),
    (("version",), "2", "version"),
    (("version",), 7, "newer sketchmotion"),
    (("metadata",), [1], "metadata"),
])
def test_malformed_animation_headers_are_one_typed_line(tmp_path, path, value, needle):
    sketch = synthetic_sketch()
    file = tmp_path / "bad.npz"
    np.savez(file, points=np.repeat(sketch.points.numpy()[None], 2, 0), header=np.array(mutated_header(sketch, path, value)))
    with pytest.raises(AnimationFileError, match=needle):
        Animation.load(file)
    result = _cli("export", str(file), "-o", str(tmp_path / "a.svg"))
    assert result.exit_code == 2
    _one_error_line(result)
    assert not (tmp_path / "a.svg").exists()


def test_npz_members_that_are_not_plain_arrays_are_refused(tmp_path):
    sketch = synthetic_sketch()
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, points=np.array([object()], dtype=object), header=np.array(valid_header(sketch)))
    with pytest.raises(AnimationFileError, match="object"):
        Animation.load(pickled)
    for name, array in (("header not text", np.zeros(3)), ("points as ints", None)):
        other = tmp_path / "other.npz"
        header = np.zeros(3) if array is not None else np.array(valid_header(sketch))
        np.savez(other, points=np.zeros((2, sketch.num_points, 2), np.int32 if array is None else np.float32), header=header)
        with pytest.raises(AnimationFileError):
            Animation.load(other)
    not_zip = tmp_path / "plain.npz"
    np.save(not_zip.with_suffix(".npy"), np.zeros((10**4, 2)))
    not_zip.write_bytes(not_zip.with_suffix(".npy").read_bytes())  # a bare .npy named .npz: never read whole
    with pytest.raises(AnimationFileError, match="not a sketchmotion animation file"):
        Animation.load(not_zip)


def test_a_generated_clip_is_bounded_like_a_video(tmp_path):
    folder = RunFolder(tmp_path)
    header = npy_header((MAX_FRAMES, 4096, 4096, 3), "|u1")
    raw_zip(folder.generated_path, {"frames.npy": deflated_zeros(header, 64 << 20)})
    with pytest.raises(AnimationFileError, match="4096 x 4096"):
        folder.generated_clip()
    np.savez_compressed(folder.generated_path, frames=np.zeros((3, 8, 8, 3), np.uint8))
    assert folder.generated_clip().shape == (3, 8, 8, 3)


# ---------------------------------------------------------------------------------------------- GIF / MP4
def test_a_gif_declaring_a_huge_screen_is_refused_before_decoding(small_run):
    tmp_path, svg, _ = small_run
    bomb = tmp_path / "bomb.gif"
    bomb.write_bytes(gif((9000, 9000)))
    assert bomb.stat().st_size < 100
    with pytest.raises(InputError, match="9000 x 9000"):
        read_video_frames(bomb)
    inner = tmp_path / "inner.gif"  # a small screen, one frame far larger than it
    inner.write_bytes(gif((8, 8), (9000, 9000)))
    with pytest.raises(InputError, match="9000 x 9000"):
        read_video_frames(inner)
    for args in (["animate", str(svg), "--target", str(bomb), "--steps", "1", "--run-dir", str(tmp_path / "r")],
                 ["eval", str(bomb), "--sketch", str(svg), "--prompt", "x"]):
        result = _cli(*args)
        assert result.exit_code == 2, result.output
        assert "9000 x 9000" in _one_error_line(result)
    assert not (tmp_path / "r").exists()


def test_a_target_video_is_capped_at_the_run_frame_cap(small_run):
    tmp_path, svg, _ = small_run
    many = tmp_path / "many.gif"
    many.write_bytes(gif((8, 8), (8, 8), frames=300))
    with pytest.raises(InputError, match="300 frames"):
        video_info(many)
    result = _cli("animate", str(svg), "--target", str(many), "--steps", "1", "--run-dir", str(tmp_path / "r"))
    assert result.exit_code == 2 and f"the limit is {MAX_FRAMES}" in _one_error_line(result)
    import imageio.v3 as iio

    long_mp4 = tmp_path / "long.mp4"
    iio.imwrite(long_mp4, np.zeros((MAX_FRAMES + 12, 16, 16, 3), np.uint8), fps=24)
    with pytest.raises(InputError, match=f"at least {MAX_FRAMES + 1} frames"):
        read_video_frames(long_mp4)
    ok = tmp_path / "ok.mp4"
    iio.imwrite(ok, np.zeros((5, 16, 16, 3), np.uint8), fps=24)
    assert video_info(ok).frames == 5 and read_video_frames(ok).shape == (5, 16, 16, 3)


def test_an_mp4_of_huge_frames_is_refused_from_its_stream_header():
    big = DATA / "frames_4096.mp4"  # 5 kB: two white 4096 x 4096 frames (x264)
    assert big.stat().st_size < 20_000
    with pytest.raises(InputError, match="4096 x 4096"):
        read_video_frames(big)


def test_every_bomb_is_refused_within_a_small_memory_budget(tmp_path):
    """In a fresh interpreter: each bomb is read (and refused, or read as far as it declares) while the
    process's peak memory stays within :data:`MEMORY_BUDGET_MB` of what it held before."""
    bomb, liar = _npz_bombs(tmp_path)
    screen = tmp_path / "bomb.gif"
    screen.write_bytes(gif((9000, 9000)))
    inner = tmp_path / "inner.gif"
    inner.write_bytes(gif((8, 8), (9000, 9000)))
    steps = [f"sketchmotion.animation.Animation.load({str(bomb)!r})", f"sketchmotion.animation.Animation.load({str(liar)!r})",
             f"sketchmotion.video_io.read_video_frames({str(screen)!r})", f"sketchmotion.video_io.read_video_frames({str(inner)!r})",
             f"sketchmotion.video_io.read_video_frames({str(DATA / 'frames_4096.mp4')!r})"]
    code = "\n".join(f"try:\n    {step}\nexcept Exception as exc:\n    print(type(exc).__name__)" for step in steps)
    peak, out = _peak_memory_mb(code)
    assert out.count("Error") == 4, out  # all refused but the liar, read as far as it declares
    assert peak < MEMORY_BUDGET_MB, out


# ---------------------------------------------------------------------------------------------- config.json
@pytest.mark.parametrize("section, key, value, needle", [
    ("optim", "seed", 2**80, "optim.seed must be in [0, 4294967295]"),
    ("optim", "num_frames", 100000, "optim.num_frames must be in [2, 128]"),
    ("motion", "hidden", 200000, "motion.hidden"),
    ("optim", "steps", "many", "optim.steps must be an integer"),
    ("guidance", "augment", "yes", "guidance.augment must be true or false"),
    ("optim", "adam_betas", [0.9], "optim.adam_betas"),
    ("optim", "lr_local", float("nan"), "optim.lr_local"),
    (None, "fps", 1e400, "fps"),
    (None, "object_prompts", {"a": 3}, "object_prompts"),
    ("motion", None, [1], "section 'motion' must be an object"),
])
def test_a_bad_config_json_is_one_line_exit_2(tmp_path, section, key, value, needle):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    data = RunConfig(sketch="x.svg", prompt="p").to_dict()
    if key is None:
        data[section] = value
    elif section is None:
        data[key] = value
    else:
        data[section][key] = value
    (run_dir / "config.json").write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace("(", r"\(")):
        RunConfig.load(run_dir / "config.json")
    for args in (["animate", "--resume", str(run_dir)], ["inspect", str(run_dir)]):
        result = _cli(*args)
        assert result.exit_code == 2, result.output
        _one_error_line(result)


def test_a_config_json_of_pathological_json_is_one_line(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    for text in ("[" * 100_000, '{"optim": {"seed": ' + "9" * 5000 + "}}", "\xff\xfe", "{" + " " * (2 << 20) + "}"):
        (run_dir / "config.json").write_text(text, encoding="latin1")
        result = _cli("animate", "--resume", str(run_dir))
        assert result.exit_code == 2, result.output
        _one_error_line(result)


def test_a_run_from_options_is_checked_as_a_saved_config(small_run):
    tmp_path, svg, target = small_run
    result = _cli(*_run_args(svg, target, tmp_path / "run"), "--seed", str(MAX_SEED + 1))
    assert result.exit_code == 2 and "optim.seed" in _one_error_line(result)
    assert not (tmp_path / "run").exists()


def test_the_cli_frame_cap_is_the_limits_one():
    import typer.main

    command = typer.main.get_command(app)
    for name in ("animate", "batch", "ablate", "estimate"):
        option = next(p for p in command.commands[name].params if p.name == "frames")
        assert getattr(option, "max", None) == MAX_FRAMES or getattr(getattr(option, "type", None), "max", None) == MAX_FRAMES, name


# ---------------------------------------------------------------------------------------------- FIFOs, devices, sizes
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifos_and_devices_are_refused_not_waited_on(tmp_path):
    from sketchmotion.evaluation.records import read_manifest
    from sketchmotion.svg.objects import assign_objects

    sketch = synthetic_sketch()
    for name in ("objects.json", "result.gif", "result.npz", "result.mp4", "runs.jsonl", "config.json"):
        os.mkfifo(tmp_path / name)
    calls = [
        lambda: assign_objects(sketch, tmp_path / "objects.json"),
        lambda: assign_objects(sketch, Path("/dev/zero")),
        lambda: read_video_frames(tmp_path / "result.gif"),
        lambda: read_video_frames(tmp_path / "result.mp4"),
        lambda: Animation.load(tmp_path / "result.npz"),
        lambda: read_manifest(tmp_path / "runs.jsonl"),
        lambda: RunConfig.load(tmp_path / "config.json"),
    ]
    for call in calls:
        with pytest.raises(InputError, match="FIFO|device|not a regular file"):
            _finishes(call)
    svg = tmp_path / "s.svg"
    svg.write_text(sketch_to_svg(sketch, coordinates="canvas"))
    result = _finishes(lambda: _cli("eval", str(tmp_path / "result.gif"), "--sketch", str(svg), "--prompt", "x"))
    assert result.exit_code == 2 and "FIFO" in _one_error_line(result)
    result = _finishes(lambda: _cli("inspect", str(svg), "--objects", "/dev/zero"))
    assert result.exit_code == 2


def test_an_objects_file_may_not_define_the_reserved_rest(tmp_path):
    from sketchmotion.svg.objects import REST_ID, assign_objects

    sketch = synthetic_sketch()
    path = tmp_path / "objects.json"
    path.write_text(json.dumps({"objects": [{"id": "a", "strokes": [0]}, {"id": REST_ID, "strokes": [1]}]}))
    with pytest.raises(InputError, match="reserved"):
        assign_objects(sketch, path)
    path.write_text(json.dumps({"objects": [{"id": "a", "strokes": [0]}], "prompts": {REST_ID: "still"}}))
    assigned = assign_objects(sketch, path)
    assert [obj.id for obj in assigned.objects] == ["a", REST_ID]  # the strokes no object names, as documented
    big = tmp_path / "big.json"
    big.write_text(json.dumps({"objects": [], "pad": "x" * (2 << 20)}))
    with pytest.raises(InputError, match="too large"):
        assign_objects(sketch, big)


# ---------------------------------------------------------------------------------------------- history / inspect
def test_inspect_json_is_strict_with_a_history_of_nan(finished_run, tmp_path):
    run_dir = _copy_run(finished_run, tmp_path)
    assert RunFolder(run_dir).status_for(RunConfig.load(run_dir / "config.json").to_dict(), 2) is RunStatus.SKIPPED
    (run_dir / "history.json").write_text('[{"step": 1, "target": NaN, "length": Infinity, "area": -Infinity}]')
    result = _cli("inspect", str(run_dir), "--json")
    assert result.exit_code == 0, result.output

    def refuse(constant):
        raise ValueError(f"non-strict JSON: {constant}")

    facts = json.loads(result.stdout, parse_constant=refuse)
    assert facts["final_terms"] == {"target": None, "length": None, "area": None}
    assert _cli("inspect", str(run_dir)).exit_code == 0  # the table shows them too


# ---------------------------------------------------------------------------------------------- model folders
def _fake_text_to_video(folder: Path) -> Path:
    """The files of a text-to-video layout (empty weights: only what is checked before loading)."""
    for part, weights in (("unet", "diffusion_pytorch_model"), ("vae", "diffusion_pytorch_model"), ("text_encoder", "model")):
        (folder / part).mkdir(parents=True)
        (folder / part / "config.json").write_text("{}")
        (folder / part / f"{weights}.safetensors").write_bytes(b"")
    (folder / "tokenizer").mkdir()
    (folder / "tokenizer" / "tokenizer.json").write_text("{}")
    (folder / "scheduler").mkdir()
    (folder / "scheduler" / "scheduler_config.json").write_text(json.dumps({"num_train_timesteps": 1000}))
    return folder


def test_a_model_folder_is_bounded_before_any_loader_reads_it(tmp_path):
    from sketchmotion.optim.model_defaults import model_settings
    from sketchmotion.pretrained import resolve_model_source

    folder = _fake_text_to_video(tmp_path / "model")
    assert resolve_model_source(folder).path == folder.resolve()
    (folder / "scheduler" / "scheduler_config.json").write_text(json.dumps({"num_train_timesteps": 10**9}))
    with pytest.raises(InputError, match="num_train_timesteps"):
        resolve_model_source(folder)
    (folder / "scheduler" / "scheduler_config.json").write_text(json.dumps({"num_train_timesteps": 1000}))
    (folder / "unet" / "config.json").write_text(json.dumps({"pad": "x" * (5 << 20)}))
    with pytest.raises(InputError, match="too large"):
        resolve_model_source(folder)
    (folder / "unet" / "config.json").write_text("{}")
    if hasattr(os, "mkfifo"):
        os.mkfifo(folder / "text_encoder" / "tokenizer_config.json")
        with pytest.raises(InputError, match="not a regular file"):
            _finishes(lambda: resolve_model_source(folder))
        os.unlink(folder / "text_encoder" / "tokenizer_config.json")
    for record, needle in (({"num_frames": 100000}, "num_frames"), ({"size": 10**6}, "size"),
                           ({"optim": {"num_frames": 100000}}, "optim.num_frames"), ({"motion": {"hidden": "wide"}}, "motion.hidden"),
                           ({"optim": {"no_such": 1}}, "unknown setting")):
        (folder / "sketchmotion.json").write_text(json.dumps(record))
        with pytest.raises(ConfigError, match=needle):
            model_settings(str(folder))


def test_pickle_weights_are_read_only_when_the_user_opts_in(tmp_path, monkeypatch):
    from safetensors.torch import load_file

    from sketchmotion.pretrained import load_clip
    from sketchmotion.pretrained.environment import PICKLE_WEIGHTS_VARIABLE
    from sketchmotion.testing import make_tiny_clip

    folder = make_tiny_clip(tmp_path / "clip")
    state = load_file(str(folder / "model.safetensors"))
    torch.save(state, folder / "pytorch_model.bin")
    (folder / "model.safetensors").unlink()
    monkeypatch.delenv(PICKLE_WEIGHTS_VARIABLE, raising=False)
    with pytest.raises(ModelNotFoundError, match=PICKLE_WEIGHTS_VARIABLE):
        load_clip(folder, device="cpu")
    monkeypatch.setenv(PICKLE_WEIGHTS_VARIABLE, "1")
    model, _ = load_clip(folder, device="cpu")
    name = next(iter(state))
    assert torch.equal(model.state_dict()[name], state[name])
