"""The CLI imports only what a command needs: `--help` answers without torch, and the commands
that only read and write files (inspect, normalize, export) never load diffusers or transformers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# Runs the CLI in a fresh interpreter and reports which heavy modules it imported.
_PROBE = """
import json, sys
sys.argv = ["sketchmotion", *json.loads(sys.argv[1])]
from sketchmotion_cli.app import app
try:
    app(standalone_mode=False)
except SystemExit:
    pass
heavy = ("torch", "diffusers", "transformers", "matplotlib", "ray", "kornia", "numpy")
sys.stderr.write("\\nIMPORTED " + json.dumps([name for name in heavy if name in sys.modules]) + "\\n")
"""

_ML_LIBRARIES = {"diffusers", "transformers", "matplotlib", "ray", "kornia"}


def _imported(*args: str) -> set[str]:
    env = {**os.environ, "COLUMNS": "100"}
    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(list(args))], capture_output=True, text=True, env=env, timeout=120)
    line = [row for row in done.stderr.splitlines() if row.startswith("IMPORTED ")]
    assert line, done.stderr
    return set(json.loads(line[-1][len("IMPORTED ") :]))


@pytest.mark.parametrize(
    "args",
    [
        ("--help",),
        ("--version",),
        *[(command, "--help") for command in ("animate", "export", "inspect", "normalize", "estimate", "eval", "batch", "ablate")],
    ],
    ids=lambda args: " ".join(args),
)
def test_help_and_version_import_no_torch(args):
    assert _imported(*args) == set()


def test_file_commands_never_load_the_ml_libraries(tmp_path):
    svg = EXAMPLES / "horse.svg"
    assert not _imported("inspect", str(svg), "--json") & _ML_LIBRARIES
    assert not _imported("normalize", str(svg), "-o", str(tmp_path / "n.svg")) & _ML_LIBRARIES

    from sketchmotion.animation import Animation
    from sketchmotion.svg.reader import load_sketch

    sketch = load_sketch(svg)
    points = sketch.points.unsqueeze(0).repeat(3, 1, 1)
    points[1:, :, 0] += 5.0
    Animation(sketch, points, 8.0).save(tmp_path / "a.npz")
    outputs = [str(tmp_path / name) for name in ("a.gif", "a.svg", "a.png", "a.lottie.json")]
    imported = _imported("export", str(tmp_path / "a.npz"), *[arg for out in outputs for arg in ("-o", out)])
    assert "torch" in imported and not imported & _ML_LIBRARIES
    assert all(Path(out).is_file() for out in outputs)


def test_the_torch_free_names_match_the_stages():
    from sketchmotion import names
    from sketchmotion.motion import build_motion_model  # noqa: F401  (the networks exist by these names)
    from sketchmotion.optim import PRESETS
    from sketchmotion.runs.folder import RUN_PICTURES
    from sketchmotion.writers import supported_extensions

    assert tuple(PRESETS) == tuple(names.PRESET_DESCRIPTIONS)
    assert all(PRESETS[name].description == text for name, text in names.PRESET_DESCRIPTIONS.items())
    assert tuple(supported_extensions()) == names.OUTPUT_EXTENSIONS
    assert RUN_PICTURES == names.RUN_PICTURES


def test_keep_freed_memory_is_applied_once_and_can_be_opted_out():
    probe = "from sketchmotion.host_memory import keep_freed_memory as k; print(k(), k())"
    on = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    off = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "SKETCHMOTION_SYSTEM_MALLOC": "1"})
    assert off.stdout.split() == ["False", "False"]
    if sys.platform.startswith("linux"):
        assert on.stdout.split() == ["True", "True"], on.stderr


def test_a_run_of_no_steps_checks_the_model_but_never_loads_it(tmp_path):
    """`animate --steps 0` (the still drawing through every output) pays for what it uses: the
    model folder is checked, diffusers and transformers are not imported, torch makes no optimiser
    (its first one imports torch._dynamo), and the run folder has no checkpoint and no motion plot."""
    run = tmp_path / "run"
    out = tmp_path / "h.gif"
    imported = _imported("animate", str(EXAMPLES / "horse.svg"), "moving right", "--model", "toy", "--steps", "0",
                         "-o", str(out), "--run-dir", str(run))
    assert "torch" in imported and not imported & {"diffusers", "transformers"}
    assert out.is_file() and sorted(p.name for p in run.iterdir()) == ["animation.npz", "config.json", "filmstrip.png", "history.json"]
    from sketchmotion.animation import Animation

    animation = Animation.load(run / "animation.npz")
    assert animation.metadata["steps"] == 0 and animation.metadata["prior"] == {"model": "toy", "revision": None, "family": "modelscope"}


def test_a_run_of_no_steps_still_refuses_a_missing_or_incomplete_model(tmp_path):
    from typer.testing import CliRunner

    from sketchmotion_cli.app import app

    incomplete = tmp_path / "model"
    (incomplete / "unet").mkdir(parents=True)
    (incomplete / "model_index.json").write_text(json.dumps({"_class_name": "TextToVideoSDPipeline"}))
    for model, words in ((tmp_path / "nowhere", "does not exist"), (incomplete, "is incomplete")):
        run = tmp_path / f"run-{model.name}"
        result = CliRunner().invoke(app, ["animate", str(EXAMPLES / "horse.svg"), "moving right", "--model", str(model),
                                          "--steps", "0", "--run-dir", str(run), "-o", str(tmp_path / "x.gif")])
        assert result.exit_code != 0 and words in result.output and "Traceback" not in result.output, result.output
        assert not run.exists() and not (tmp_path / "x.gif").exists()


_EXIT_PROBE = """
import atexit, sys, threading, time
from pathlib import Path
marks = Path(sys.argv[1])
atexit.register(lambda: marks.joinpath("atexit").write_text("ran"))
def late():  # a thread that is not a daemon: the interpreter would wait for it, so does exit_now
    time.sleep(0.3)
    marks.joinpath("thread").write_text("done")
threading.Thread(target=late).start()
sys.argv = ["sketchmotion", *sys.argv[2:]]
from sketchmotion_cli.app import main
main()
raise SystemExit(99)  # not reached: main() ends the process
"""


def test_the_console_entry_point_exits_with_the_commands_status_after_its_handlers_and_threads(tmp_path):
    """`main()` ends the process without the interpreter's teardown (1.2-2.0 s once torch, diffusers
    and transformers are imported) but as `sys.exit` would: the command's status, its output
    flushed into a pipe, every atexit handler run and every thread that is not a daemon joined;
    with SKETCHMOTION_FULL_EXIT=1 through the interpreter's own exit."""
    for args, env, code, stream, words in (
        (["--version"], {}, 0, "stdout", "sketchmotion "),
        (["no-such-command"], {"SKETCHMOTION_FULL_EXIT": "1"}, 2, "stderr", "No such command"),
    ):
        marks = tmp_path / str(code)
        marks.mkdir()
        done = subprocess.run([sys.executable, "-c", _EXIT_PROBE, str(marks), *args], capture_output=True, text=True,
                              timeout=120, env={**os.environ, **env})
        assert done.returncode == code and words in getattr(done, stream), done.stderr
        assert (marks / "atexit").read_text() == "ran" and (marks / "thread").read_text() == "done"
    if Path("/dev/full").exists():  # stdout that refuses every write: one red line and status 1, not a traceback
        with open("/dev/full", "w") as full:
            done = subprocess.run([sys.executable, "-c", _EXIT_PROBE, str(tmp_path), "--version"], stdout=full,
                                  stderr=subprocess.PIPE, text=True, timeout=120)
        assert done.returncode == 1 and "cannot write the output" in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_exit_status_follows_sys_exit():
    from sketchmotion_cli.app import exit_status

    assert [exit_status(value) for value in (None, 0, 3, 256 + 5, True, False, "a message")] == [
        (0, None), (0, None), (3, None), (5, None), (1, None), (0, None), (1, "a message")]
