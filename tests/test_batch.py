"""`sketchmotion batch`: the local executor, and a local Ray cluster (``ray.init(num_cpus=2)``) with tiny random models.

On Ray: 4 runs over 2 workers, one worker killed mid-run (the run resumes from its checkpoint on the
restarted worker, its attempts.jsonl shows where), a corrupt SVG as one failed row, and a second
start that skips everything. Every run is a few steps at 64 px, 8 frames.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from sketchmotion.batch import BatchSettings, ExecutorOptions, run_batch
from sketchmotion.errors import Interrupted
from sketchmotion.runs import RunFolder
from sketchmotion.testing import make_tiny_text_to_video
from sketchmotion_cli.app import app

SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100" viewBox="0 0 100 100">'
    '<path d="M 10 {y} C 30 {y2} 60 {y2} 90 {y}" stroke="black" fill="none" stroke-width="4"/>'
    '<path d="M 20 80 L 50 60 L 80 80" stroke="black" fill="none" stroke-width="3"/></svg>'
)
CORRUPT_SVG = '<svg xmlns="http://www.w3.org/2000/svg"><path d="M 10 10 C 20'
ROW_KEYS = {"name", "sketch", "prompt", "preset", "seed", "status", "mode", "error", "result", "run_dir", "worker", "seconds", "attempts"}


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    return make_tiny_text_to_video(tmp_path_factory.mktemp("batch-model") / "t2v")


def _manifest(folder: Path, *names: str, corrupt: str | None = None) -> Path:
    lines = []
    for index, name in enumerate(names):
        (folder / f"{name}.svg").write_text(SVG.format(y=30 + 10 * index, y2=10 + 10 * index))
        lines.append({"sketch": f"{name}.svg", "prompt": f"{name} moves"})
    if corrupt:
        (folder / f"{corrupt}.svg").write_text(CORRUPT_SVG)
        lines.append({"sketch": f"{corrupt}.svg", "prompt": "nothing to draw"})
    manifest = folder / "sketches.jsonl"
    manifest.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return manifest


def _settings(model: Path, steps: int, presets=("livesketch",), **extra) -> BatchSettings:
    return BatchSettings(presets=presets, steps=steps, num_frames=8, render_size=64, model=str(model), device="cpu",
                         preview=False, **extra)


def _rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _cli(*args):
    return CliRunner().invoke(app, [str(arg) for arg in args], env={"COLUMNS": "200"})


def _one_error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    return lines[0]


# ---- local executor (in-process)


def test_local_batch_rows_a_corrupt_sketch_as_failed_and_skips_finished_runs_next_time(tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc", corrupt="broken")
    out = tmp_path / "out"
    args = ["batch", manifest, "--out", out, "--model", tiny_model, "--steps", 2, "--frames", 8, "--size", 64, "--device", "cpu"]
    first = _cli(*args)
    assert first.exit_code == 1, first.output  # some run failed, the others completed
    assert "1 animated, 0 resumed, 0 finished earlier, 1 failed" in first.stdout and "paper/broken failed" in first.stdout
    rows = _rows(out)
    assert [(row["preset"], row["name"], row["status"], row["mode"]) for row in rows] == [
        ("paper", "arc", "done", "animated"), ("paper", "broken", "failed", "animated")]
    done, failed = rows
    assert ROW_KEYS <= done.keys() and done["error"] is None and done["attempts"] == 1 and done["seconds"] > 0
    assert done["worker"] == f"{os.uname().nodename}:{os.getpid()}"  # in-process
    assert Path(done["run_dir"]) == (out / done["result"]).resolve() and (out / done["result"] / "animation.npz").is_file()
    assert [event["event"] for event in RunFolder(done["run_dir"]).attempts()] == ["start", "running", "done"]
    assert failed["error"] and "\n" not in failed["error"]
    assert [event["event"] for event in RunFolder(failed["run_dir"]).attempts()] == ["start", "failed"]
    stamp = os.stat(Path(done["run_dir"]) / "animation.npz").st_mtime_ns

    second = _cli(*args)
    assert second.exit_code == 1, second.output
    assert "0 animated, 0 resumed, 1 finished earlier, 1 failed" in second.stdout
    assert [row["status"] for row in _rows(out)] == ["skipped", "failed"]
    assert os.stat(Path(done["run_dir"]) / "animation.npz").st_mtime_ns == stamp


def test_drop_checkpoints_deletes_each_finished_runs_checkpoint_and_the_run_still_counts_as_finished(tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc", "arc2")
    out = tmp_path / "out"
    args = ["batch", manifest, "--out", out, "--model", tiny_model, "--steps", 2, "--frames", 8, "--size", 64, "--device", "cpu"]
    kept = _cli(*args)
    assert kept.exit_code == 0, kept.output
    run_dirs = [Path(row["run_dir"]) for row in _rows(out)]
    assert all((run_dir / "checkpoint.pt").is_file() for run_dir in run_dirs)  # the default keeps them (resumable)

    dropped = _cli(*args, "--drop-checkpoints")  # finished runs: skipped, and their checkpoints deleted
    assert dropped.exit_code == 0, dropped.output
    assert "0 animated, 0 resumed, 2 finished earlier" in dropped.stdout
    assert not any((run_dir / "checkpoint.pt").exists() for run_dir in run_dirs)
    assert all((run_dir / "animation.npz").is_file() for run_dir in run_dirs)

    again = _cli(*args)  # still finished without a checkpoint: recognised by animation.npz, not run again
    assert again.exit_code == 0, again.output
    assert "0 animated, 0 resumed, 2 finished earlier" in again.stdout and [row["status"] for row in _rows(out)] == ["skipped"] * 2


def test_local_ctrl_c_stops_cleanly_and_the_next_start_resumes(tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc")
    out = tmp_path / "out"
    settings = _settings(tiny_model, steps=3, overrides={"optim.checkpoint_every": 100})

    def press_ctrl_c(states):  # as a user would, during the second step
        if states[0].step == 2:
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(Interrupted, match="0 of 1 runs finished.*run the same command again"):
        run_batch(manifest, out, settings, on_workers=press_ctrl_c)
    folder = RunFolder(out / "livesketch" / "arc")
    assert _rows(out) == [] and folder.has_checkpoint()  # saved at the interrupted step, none was due before 100
    assert [event["event"] for event in folder.attempts()] == ["start", "running", "interrupted"]

    again = run_batch(manifest, out, settings)
    assert [(row.name, row.status, row.mode.value) for row in again.rows] == [("arc", "done", "resumed")]
    assert [event["from_step"] for event in folder.attempts() if event["event"] == "running"] == [0, 2]
    assert [row["step"] for row in folder.history()] == [1, 2, 3]


def test_batch_bad_input_is_one_red_line(tiny_model, tmp_path, monkeypatch):
    manifest = _manifest(tmp_path, "arc")
    base = ["batch", manifest, "--out", tmp_path / "o", "--model", tiny_model]
    assert "manifest not found" in _one_error_line(_cli("batch", tmp_path / "none.jsonl", "--out", tmp_path / "o"))
    assert "unknown preset" in _one_error_line(_cli(*base, "--presets", "paper,bogus"))
    assert "need --executor ray" in _one_error_line(_cli(*base, "--workers", 2))
    manifest.write_text('{"sketch": "arc.svg", "prompt": "p", "seed": -1}\n')
    assert "seed must be an integer" in _one_error_line(_cli(*base))
    assert not (tmp_path / "o").exists()
    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    result = _cli(*base, "--executor", "ray")
    assert result.exit_code == 2 and "pip install 'sketchmotion[ray]'" in _one_error_line(result)


# ---- Ray executor on a local cluster


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning")
    yield ray
    ray.shutdown()


RAY = pytest.mark.xdist_group("ray")  # one pytest-xdist worker holds the one local cluster (make test: --dist loadgroup)


@RAY
def test_ray_four_runs_over_two_workers_survive_a_killed_worker(ray_cluster, tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc", "wave")
    out = tmp_path / "out"
    settings = _settings(tiny_model, steps=8, presets=("livesketch", "paper"), overrides={"optim.checkpoint_every": 2})
    killed: list[str] = []
    seen_workers = set()

    def kill_one_worker_mid_run(states):
        for state in states:
            seen_workers.add(state.worker)
            # a checkpoint is on disk (they are written in the background, so a reported step can run ahead of them)
            if not killed and state.run is not None and state.step >= 3 and (out / state.run / "checkpoint.pt").exists():
                killed.append(state.worker)
                os.kill(int(state.worker.rsplit(":", 1)[1]), signal.SIGKILL)

    result = run_batch(manifest, out, settings, ExecutorOptions("ray", workers=2, report_every=0.02, poll_every=0.02),
                       on_workers=kill_one_worker_mid_run)
    assert result.ok and [row.status for row in result.rows] == ["done"] * 4
    [dead_worker] = killed
    assert len(seen_workers) >= 3  # two workers, then the killed one restarted by Ray
    rows = {row["run_dir"]: row for row in _rows(out)}
    assert len({row["worker"] for row in rows.values()} | {dead_worker}) >= 3
    retried = [row for row in rows.values() if row["attempts"] == 2]
    assert [row["attempts"] for row in rows.values()].count(1) == 3 and len(retried) == 1
    row = retried[0]
    events = RunFolder(row["run_dir"]).attempts()
    starts = [event for event in events if event["event"] == "start"]
    assert [(event["worker"] == dead_worker, event["mode"]) for event in starts] == [(True, "animated"), (False, "resumed")]
    resumed_from = [event["from_step"] for event in events if event["event"] == "running"]
    assert resumed_from[0] == 0 and resumed_from[1] >= 2 and resumed_from[1] % 2 == 0  # from its last checkpoint
    assert events[-1]["event"] == "done" and row["worker"] == events[-1]["worker"] != dead_worker
    assert [step["step"] for step in RunFolder(row["run_dir"]).history()] == list(range(1, 9))

    again = run_batch(manifest, out, settings, ExecutorOptions("ray", workers=2))
    assert [row.status for row in again.rows] == ["skipped"] * 4
    assert [row["status"] for row in _rows(out)] == ["skipped"] * 4


@RAY
def test_ray_cli_corrupt_sketch_is_one_failed_row(ray_cluster, tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc", "wave", corrupt="broken")
    out = tmp_path / "out"
    # one worker (an actor's start imports torch and diffusers: seconds of CPU); two workers and their
    # spread are the killed-worker test's
    result = _cli("batch", manifest, "--out", out, "--executor", "ray", "--workers", 1, "--model", tiny_model,
                  "--steps", 2, "--frames", 8, "--size", 64, "--device", "cpu")
    assert result.exit_code == 1, result.output
    rows = {row["name"]: row for row in _rows(out)}
    assert [rows[name]["status"] for name in ("arc", "wave", "broken")] == ["done", "done", "failed"]
    assert rows["broken"]["error"] and "\n" not in rows["broken"]["error"]
    assert len({row["worker"] for row in rows.values()}) == 1 and os.getpid() not in {int(r["worker"].rsplit(":", 1)[1]) for r in rows.values()}
    assert "2 animated, 0 resumed, 0 finished earlier, 1 failed" in result.stdout


@RAY
@pytest.mark.slow  # ~20-45 s on 2 cores (two pools of actors start): make test-slow
def test_ray_ctrl_c_stops_the_workers_cleanly_and_the_next_start_resumes(ray_cluster, tiny_model, tmp_path):
    manifest = _manifest(tmp_path, "arc", "wave")
    out = tmp_path / "out"
    settings = _settings(tiny_model, steps=6, overrides={"optim.checkpoint_every": 100})
    pressed = []

    def press_ctrl_c(states):  # the driver's Ctrl-C, once both workers are into their runs
        if not pressed and sum(state.step >= 1 for state in states) == 2:
            pressed.append(True)
            raise KeyboardInterrupt

    with pytest.raises(Interrupted, match="run the same command again"):
        run_batch(manifest, out, settings, ExecutorOptions("ray", workers=2, report_every=0.02, poll_every=0.02),
                  on_workers=press_ctrl_c)
    done = {row["name"] for row in _rows(out)}  # a run that ended its last step as the Ctrl-C came keeps its row
    interrupted = {"arc", "wave"} - done
    assert interrupted
    for name in interrupted:  # it finished its step and saved a checkpoint (none was due before step 100)
        folder = RunFolder(out / "livesketch" / name)
        assert [event["event"] for event in folder.attempts()] == ["start", "running", "interrupted"]
        assert folder.has_checkpoint()

    again = run_batch(manifest, out, settings, ExecutorOptions("ray", workers=2))
    assert {row.name: (row.status, row.mode.value) for row in again.rows} == {
        **{name: ("skipped", "skipped") for name in done}, **{name: ("done", "resumed") for name in interrupted}}
