"""Kill- and concurrency-safety of runs: the workdir lock, kills at the end-of-run
save, self-healing checkpoints, validation before any write, jobs that die with the study
driver. Every process killed here was started here."""

import csv
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import arm_suite
from agents import checkpoint as ckpt
from agents import files
from agents import load_policy
from agents import training

ENV = "baseline_pos_id2"
TINY = ["total_steps=1000", "eval_every=500", "checkpoint_every=500"]


def _steps(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return [int(float(r["step"])) for r in csv.DictReader(f)]


def _temporaries(workdir):
    """Names of temporary files/directories left anywhere in a run directory."""
    found = []
    for base, dirs, names in os.walk(workdir):
        for name in dirs + names:
            if name.startswith(ckpt.TMP_PREFIX) or ".tmp" in name:
                found.append(os.path.relpath(os.path.join(base, name), workdir))
    return found


def _train_cmd(workdir, *sets, env=ENV):
    return [
        sys.executable,
        "-m",
        "agents.train",
        f"--workdir={workdir}",
        f"--env={env}",
        "--preset=tiny",
        "--noprogress",
    ] + [f"--set={s}" for s in sets]


def _wait_for(predicate, timeout, what):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _reap(driver, pid):
    """Test clean-up: kills `driver` (a Popen) if it still runs and process `pid` (None: none)
    if it is still alive, so a failed assertion leaves no training process behind."""
    from study import backends

    if driver.poll() is None:
        driver.kill()
        driver.wait()
    if pid is not None and backends._pid_alive(pid):
        os.kill(pid, signal.SIGKILL)


# --------------------------------------------------------------------------------- the lock
@pytest.mark.slow
def test_two_trainers_started_together_one_runs_the_other_names_its_pid(tmp_path):
    workdir = str(tmp_path / "run")
    sets = ["total_steps=3000", "eval_every=500", "checkpoint_every=500"]
    procs = [
        subprocess.Popen(_train_cmd(workdir, *sets), stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=600)[1] for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], (codes, outputs)
    winner, loser = (0, 1) if codes[0] == 0 else (1, 0)
    assert f"in use by another process (pid {procs[winner].pid}" in outputs[loser]
    assert _steps(workdir) == [500, 1000, 1500, 2000, 2500, 3000]  # one writer, in order
    assert _temporaries(workdir) == []


def test_lock_is_reentrant_in_process_and_exclusive_across_processes(tmp_path):
    workdir = str(tmp_path / "run")
    probe = (
        "import sys; from agents import files\n"
        "try:\n    files.WorkdirLock(sys.argv[1]).acquire()\n"
        "except files.WorkdirBusy as e:\n    print(e); sys.exit(3)\n"
    )
    with files.WorkdirLock(workdir):
        with files.WorkdirLock(workdir):  # a study job holds it around train, which takes it too
            pass
        # still held after the inner release
        other = subprocess.run(
            [sys.executable, "-c", probe, workdir], capture_output=True, text=True
        )
        assert other.returncode == 3 and f"pid {os.getpid()}" in other.stdout
    # released: another process gets it
    other = subprocess.run([sys.executable, "-c", probe, workdir], capture_output=True, text=True)
    assert other.returncode == 0, other.stdout


# ------------------------------------------------------------------- kills at the final save
# Each kill point runs inside a real `agents.train` process: the patched function SIGKILLs the
# process at that moment of the end-of-run save (step 1000 of 1000).
KILL_POINTS = {
    # partly written checkpoint: arrays.npz written, meta.json not yet
    "mid_checkpoint": (
        "agents.checkpoint",
        "_write_json",
        "lambda path, data: data['step'] == 1000",
    ),
    # step_1000 in place, LATEST still names step_500
    "before_latest": (
        "agents.files",
        "write_text_atomic",
        "lambda path, text: path.endswith('LATEST') and text == 'step_1000'",
    ),
    # everything saved, summary.json not written
    "before_summary": (
        "agents.files",
        "write_json_atomic",
        "lambda path, data, **kw: path.endswith('summary.json')",
    ),
}


def _run_killed_at(workdir, point):
    module, name, when = KILL_POINTS[point]
    script = (
        "import importlib, os, signal, sys\n"
        f"m = importlib.import_module({module!r}); original = getattr(m, {name!r}); when = {when}\n"
        "def patched(*a, **kw):\n"
        "    if when(*a, **kw):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    return original(*a, **kw)\n"
        f"setattr(m, {name!r}, patched)\n"
        "from agents import train\n"
        "sys.argv = sys.argv[1:]; train.main()\n"
    )
    cmd = [sys.executable, "-c", script] + _train_cmd(workdir, *TINY)[2:]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == -signal.SIGKILL, result.stderr[-2000:]


@pytest.mark.parametrize("point", sorted(KILL_POINTS))
@pytest.mark.slow
def test_sigkill_at_end_of_run_save_then_resume_finishes_without_duplicates(tmp_path, point):
    workdir = str(tmp_path / "run")
    _run_killed_at(workdir, point)
    ckpt_dir = os.path.join(workdir, "checkpoints")
    assert not os.path.exists(os.path.join(workdir, "summary.json"))
    if point == "mid_checkpoint":
        assert any(n.startswith(ckpt.TMP_PREFIX) for n in os.listdir(ckpt_dir))
    iterations = []
    summary = training.train(
        workdir, progress=False, on_iteration=lambda t: iterations.append(t.steps)
    )
    assert summary["steps"] == 1000
    if point == "mid_checkpoint":
        assert iterations and iterations[0] == 500 + 2  # resumed from step_500
    else:
        assert iterations == []  # step 1000 was complete: nothing is trained again
    assert _steps(workdir) == [500, 1000]  # the final row is logged once
    assert _temporaries(workdir) == []
    with open(os.path.join(ckpt_dir, "LATEST")) as f:
        assert f.read().strip() == "step_1000"
    assert load_policy(workdir).steps == 1000


# ------------------------------------------------------------------- self-healing checkpoints
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    workdir = str(tmp_path_factory.mktemp("finished") / "run")
    training.train(workdir, env=ENV, preset="tiny", progress=False, overrides=TINY)
    return workdir


def _copy(finished_run, tmp_path):
    workdir = str(tmp_path / "run")
    shutil.copytree(finished_run, workdir)
    return workdir


@pytest.mark.slow
def test_dangling_latest_and_corrupt_newest_fall_back_to_older_checkpoint(
    finished_run, tmp_path, capsys
):
    ckpt_dir = "checkpoints"
    # LATEST names a directory that is gone (a kill between removing and replacing it).
    workdir = _copy(finished_run, tmp_path / "a")
    os.remove(os.path.join(workdir, "summary.json"))
    shutil.rmtree(os.path.join(workdir, ckpt_dir, "step_1000"))
    seen = []
    summary = training.train(workdir, progress=False, on_iteration=lambda t: seen.append(t.steps))
    assert seen[0] == 502 and summary["steps"] == 1000
    assert "names 'step_1000', which does not exist" in capsys.readouterr().err
    assert _steps(workdir) == [500, 1000]

    # The newest checkpoint is corrupt: moved aside, the older one used.
    workdir = _copy(finished_run, tmp_path / "b")
    os.remove(os.path.join(workdir, "summary.json"))
    arrays = os.path.join(workdir, ckpt_dir, "step_1000", "arrays.npz")
    with open(arrays, "r+b") as f:
        f.truncate(os.path.getsize(arrays) // 2)
    seen = []
    training.train(workdir, progress=False, on_iteration=lambda t: seen.append(t.steps))
    assert seen[0] == 502
    err = capsys.readouterr().err
    assert "corrupted or truncated" in err and "trying an older one" in err
    assert os.path.isdir(os.path.join(workdir, ckpt_dir, "step_1000.corrupt"))
    assert ckpt.load(os.path.join(workdir, ckpt_dir, "step_1000"))[1]["steps"] == 1000

    # LATEST itself missing: the newest complete checkpoint is used, nothing retrained.
    workdir = _copy(finished_run, tmp_path / "c")
    os.remove(os.path.join(workdir, "summary.json"))
    os.remove(os.path.join(workdir, ckpt_dir, "LATEST"))
    seen = []
    assert (
        training.train(workdir, progress=False, on_iteration=lambda t: seen.append(t.steps))[
            "steps"
        ]
        == 1000
    )
    assert seen == [] and _steps(workdir) == [500, 1000]


@pytest.mark.slow
def test_run_whose_checkpoints_are_gone_stops_instead_of_restarting(finished_run, tmp_path):
    workdir = _copy(finished_run, tmp_path)
    os.remove(os.path.join(workdir, "summary.json"))
    shutil.rmtree(os.path.join(workdir, "checkpoints"))
    with open(os.path.join(workdir, "log.csv")) as f:
        log_before = f.read()
    with pytest.raises(ckpt.CheckpointError, match="refusing to restart from step 0"):
        training.train(workdir, progress=False)
    with open(os.path.join(workdir, "log.csv")) as f:
        assert f.read() == log_before  # nothing rewritten
    assert not os.path.exists(os.path.join(workdir, "checkpoints", "step_0"))
    # A run killed before its first checkpoint loses nothing by starting over: allowed.
    fresh = str(tmp_path / "fresh")
    with pytest.raises(KeyboardInterrupt):

        def stop(trainer):
            raise KeyboardInterrupt

        training.train(
            fresh, env=ENV, preset="tiny", progress=False, overrides=TINY, on_iteration=stop
        )
    assert training.train(fresh, progress=False)["steps"] == 1000


@pytest.mark.slow
def test_sigterm_stops_training_after_a_checkpoint_of_the_current_step(tmp_path):
    workdir = str(tmp_path / "run")
    # No periodic checkpoint before the signal: the one found afterwards is the stop's.
    sets = ["total_steps=1000000", "eval_every=1000000", "checkpoint_every=1000000"]
    proc = subprocess.Popen(_train_cmd(workdir, *sets), stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(
            lambda: os.path.exists(os.path.join(workdir, "config.json")), 300, "the run to build"
        )
        time.sleep(2)
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "checkpoint saved" in err
    _, meta = ckpt.load(ckpt.latest(os.path.join(workdir, "checkpoints")))
    assert meta["steps"] > 0 and load_policy(workdir).steps == meta["steps"]
    seen = []

    def once(trainer):
        seen.append(trainer.steps)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        training.train(workdir, progress=False, on_iteration=once)
    assert seen == [meta["steps"] + 2]


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(seed=10**6), r"seed must be an integer in \[0, 400000\]"),
        (dict(seed=-1), r"seed must be an integer in \[0, 400000\]"),
        (dict(overrides=["time_limit=inf"]), r"time_limit must be a number of seconds in \(0,"),
        (dict(overrides=["mpo.critic_lr=inf"]), "critic_lr must be a finite number > 0"),
        (dict(overrides=["mpo.min_log_dual=nan"]), "min_log_dual must be a finite number"),
        (dict(overrides=["mpo.n_step=100000000"]), r"n_step must be a positive integer <="),
        (dict(overrides=["dep.kappa=nan"]), "kappa must be a finite number > 0"),
        (dict(overrides=["converge_success=nan"]), r"converge_success must be in \(0, 1\]"),
        (
            dict(overrides=["target_joint_margin_deg=60"]),
            r"target_joint_margin_deg must be a number of degrees in \[0, 60",
        ),
    ],
)
def test_bad_settings_fail_before_anything_is_written(tmp_path, kwargs, message):
    workdir = str(tmp_path / "run")
    with pytest.raises(ValueError, match=message):
        training.train(workdir, env=ENV, preset="tiny", progress=False, **kwargs)
    assert not os.path.exists(workdir)


@pytest.mark.slow
def test_config_json_written_only_once_the_run_is_built(tmp_path, monkeypatch):
    workdir = str(tmp_path / "run")

    class BrokenBuild(RuntimeError):
        pass

    def broken(*args, **kwargs):
        raise BrokenBuild

    monkeypatch.setattr(training, "Trainer", broken)
    with pytest.raises(BrokenBuild):
        training.train(workdir, env=ENV, preset="tiny", progress=False, overrides=TINY)
    assert not os.path.exists(os.path.join(workdir, "config.json"))
    monkeypatch.undo()
    # Fixing the flag and rerunning is not refused as "different settings".
    summary = training.train(
        workdir, env=ENV, preset="tiny", progress=False, overrides=TINY + ["num_envs=1"]
    )
    assert summary["steps"] == 1000


@pytest.mark.slow
def test_unreadable_run_files_are_named(finished_run, tmp_path):
    workdir = _copy(finished_run, tmp_path / "summary")
    with open(os.path.join(workdir, "summary.json"), "w") as f:
        f.write('{"steps": 10')
    with pytest.raises(ckpt.CheckpointError, match="summary.json is unreadable"):
        training.train(workdir, progress=False)

    workdir = _copy(finished_run, tmp_path / "log")
    os.remove(os.path.join(workdir, "summary.json"))
    with open(os.path.join(workdir, "log.csv"), "a") as f:
        f.write("not-a-step" + "," * 5 + "\n")
    with pytest.raises(ValueError, match="log.csv cannot be read as a training log"):
        training.train(workdir, progress=False)

    workdir = _copy(finished_run, tmp_path / "policy")
    path = os.path.join(workdir, "policy.npz")
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)
    with pytest.raises(ValueError, match="policy.npz is truncated or corrupted"):
        load_policy(workdir)


@pytest.mark.slow
def test_log_row_cut_by_a_kill_and_leftover_temporaries_are_cleaned_on_start(
    finished_run, tmp_path
):
    workdir = _copy(finished_run, tmp_path)
    os.remove(os.path.join(workdir, "summary.json"))
    with open(os.path.join(workdir, "log.csv"), "a") as f:
        f.write("1500,12,3")  # no newline: a kill mid-append
    partial = os.path.join(workdir, "checkpoints", ckpt.TMP_PREFIX + "1500.x1y2")
    os.makedirs(partial)
    with open(os.path.join(partial, "arrays.npz"), "wb") as f:
        f.write(b"PK")
    leftovers = ["policy.npz.123.deadbeef.tmp.npz", "config.json.7.0011aabb.tmp"]
    for name in leftovers + ["notes.tmp"]:
        open(os.path.join(workdir, name), "w").close()
    assert training.train(workdir, progress=False)["steps"] == 1000
    assert _steps(workdir) == [500, 1000]
    assert _temporaries(workdir) == ["notes.tmp"]  # only the names our writers make are removed


def test_env_step_validates_the_action_before_touching_physics():
    env = arm_suite.load(ENV, seed=0)
    env.reset()
    before = env.physics.data.time
    for bad in (0.5, np.zeros(5), np.full(6, np.nan), np.full((2, 6), 0.5)):
        with pytest.raises(ValueError, match=r"action must be a finite array of shape \(6,\)"):
            env.step(bad)
    assert env.physics.data.time == before
    assert env.step(np.full(6, 0.5)).reward is not None
