"""Exact resume: a run resumed from a checkpoint is the uninterrupted run.

In process: a Trainer restored from a checkpoint of another one steps, learns and evaluates
exactly as the original goes on to. End to end: a real `agents.train` process SIGKILLed at
several points and resumed with `--workdir` alone ends with the uninterrupted run's policy.npz
and log.csv (timing columns aside). Every process killed here was started here."""

import csv
import dataclasses
import functools
import json
import os
import shutil
import signal
import subprocess
import sys

import jax
import numpy as np
import pytest

from agents import checkpoint as ckpt
from agents import environments
from agents import loop
from agents import training
from agents.loop import Trainer
from agents.presets import get_preset
from tests.test_kill_safety import _train_cmd

# Timing columns of log.csv: the only ones a resume may change.
TIMING_COLUMNS = (
    "wall_s",
    "cpu_s",
    "steps_per_s",
    "learner_share",
    "acting_share",
    "simulation_share",
)


# ---------------------------------------------------------------------------- in process
@pytest.fixture(autouse=True, scope="module")
def _compile_update_rounds_once():
    """Trainers of one configuration share the jitted update round: compiling it takes most of
    a tiny run's time. The end-to-end test below compiles it in every process."""
    original = loop.make_update_round
    loop.make_update_round = functools.lru_cache(maxsize=None)(original)
    yield
    loop.make_update_round = original


def _trainer(env, hindsight_fraction=0.0):
    config = get_preset("tiny")
    if not environments.get(env).has_dep_sensor:
        config = dataclasses.replace(config, use_dep=False)
    mpo = dataclasses.replace(config.mpo, hindsight_fraction=hindsight_fraction)
    return Trainer(env, 3, dataclasses.replace(config, mpo=mpo))


def _state(trainer):
    """What the run holds and does next, as comparable arrays and values."""
    return dict(
        obs=trainer._obs.copy(),
        sensor=None if trainer._sensor is None else trainer._sensor.copy(),
        replay=trainer.replay.state_dict(),
        learner=[np.asarray(x) for x in jax.tree_util.tree_leaves(trainer.learner)],
        counters=(trainer.steps, trainer.updates, trainer.episodes, trainer.last_update_step),
        metrics=dict(trainer.metrics),
        episode=(trainer._ep_return.copy(), trainer._ep_length.copy()),
    )


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if key == "replay":
            assert x.keys() == y.keys()
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=f"replay/{k}")
        elif key == "learner":
            assert len(x) == len(y)
            for i, (u, v) in enumerate(zip(x, y)):
                np.testing.assert_array_equal(u, v, err_msg=f"learner leaf {i}")
        elif key == "episode":
            np.testing.assert_array_equal(x[0], y[0])
            np.testing.assert_array_equal(x[1], y[1])
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=key)
        else:
            assert x == y, key


@pytest.mark.parametrize(
    "env, hindsight_fraction",
    [
        ("baseline_pos_id2", 0.0),
        ("hybrid_pos_vel_id2", 0.0),  # execution noise from the task's random state
        ("dm_control/cartpole-balance", 0.0),  # a dm_control suite task, no DEP
        # relabelling: its look-ahead is rebuilt on load, its draws from the replay's rng
        ("baseline_pos_id2", 0.5),
    ],
)
@pytest.mark.slow
def test_trainer_restored_from_a_checkpoint_goes_on_exactly(tmp_path, env, hindsight_fraction):
    original = _trainer(env, hindsight_fraction)
    # 137 iterations of 2 envs: past the warm-up (200 steps, updates running), mid-episode
    # (50-step episodes), with evaluation environments already used once.
    for _ in range(137):
        original.step()
    original.evaluate(2)
    original.evaluate(2, fixed_target=True)
    for _ in range(5):
        original.step()
    assert original.updates > 0 and (original._ep_length % 50 != 0).all()
    path = ckpt.save(str(tmp_path), original.steps, original.state_arrays(), original.state_meta())
    arrays, meta = ckpt.load(path)  # through the files: JSON and npz round trips included
    restored = _trainer(env, hindsight_fraction)
    restored.load_state(arrays, meta)
    _assert_same(_state(original), _state(restored))
    assert restored.resume_exact, restored.resume_problem
    assert (restored.resumes, restored.resumes_exact) == (1, True)
    for trainer in (original, restored):
        trainer.trace = []
        for _ in range(120):
            trainer.step()
            trainer.trace.append((trainer._obs.copy(), trainer.replay.state_dict()["action"][-1]))
        trainer.evaluations = [
            trainer.evaluate(2),
            trainer.evaluate(2, fixed_target=True),
            trainer.evaluate(2),
        ]
    for (obs_a, act_a), (obs_b, act_b) in zip(original.trace, restored.trace):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(act_a, act_b)
    _assert_same(_state(original), _state(restored))
    assert original.drain_episodes() == restored.drain_episodes()
    assert original.evaluations == restored.evaluations


def test_a_checkpoint_of_another_format_version_is_refused_naming_the_readable_one(tmp_path):
    directory = str(tmp_path / "checkpoints")
    ckpt.save(directory, 500, {"x": np.zeros(3)}, {"steps": 500})
    path = os.path.join(directory, "step_500")
    with open(os.path.join(path, "meta.json")) as f:
        meta = json.load(f)
    meta["format_version"] = 1
    with open(os.path.join(path, "meta.json"), "w") as f:
        json.dump(meta, f)
    message = "has format version 1, this code reads version 2 only"
    with pytest.raises(ckpt.CheckpointError, match=message):
        ckpt.load(path)
    # Not taken for a damaged checkpoint: an older one would not help, and this one is kept.
    with pytest.raises(ckpt.CheckpointError, match=message):
        ckpt.restore(directory)
    assert os.path.isdir(path)


# ---------------------------------------------------------------------------- end to end
ENV = "baseline_pos_id2"
# 3000 steps (30 episodes per env); checkpoints every 250 steps fall between log rows (every
# 300), so checkpoints hold finished training episodes not yet logged.
SETS = ["total_steps=3000", "eval_every=300", "checkpoint_every=250"]

# Kill points inside a real `agents.train`: (module, function, condition on its arguments,
# whether the process dies after the call instead of before it).
KILLS = [
    # right after checkpoint step_750 became LATEST (mid-episode, between log rows)
    ("agents.files", "write_text_atomic", "lambda p, t: t == 'step_750'", True),
    # after the row of step 1500 was logged, before its checkpoint: the row is dropped on
    # resume (from step_1250) and logged again
    ("agents.checkpoint", "save", "lambda d, step, *a, **k: step == 1500", False),
    # mid-way between checkpoints (step 2102), losing the steps since step_2000
    ("agents.loop", "Trainer.step", "lambda self: self.steps == 2102", True),
]


def _environ(tmp_path):
    """The subprocesses' environment: a JAX compilation cache of their own, so that only the
    first compiles (about half a tiny run's CPU time). The uninterrupted run compiles afresh
    in this process, so a cached program that computed differently would fail the test."""
    return dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax_cache"))


def _killed_run(workdir, kill, first, environ):
    module, name, when, after = kill
    owner, _, function = name.rpartition(".")
    script = (
        "import importlib, os, signal, sys\n"
        f"m = importlib.import_module({module!r})\n"
        f"owner = getattr(m, {owner!r}) if {owner!r} else m\n"
        f"original = getattr(owner, {function!r}); when = {when}\n"
        "def patched(*a, **kw):\n"
        f"    if not {after} and when(*a, **kw):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    result = original(*a, **kw)\n"
        f"    if {after} and when(*a, **kw):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    return result\n"
        f"setattr(owner, {function!r}, patched)\n"
        "from agents import train\n"
        "sys.argv = sys.argv[1:]; train.main()\n"
    )
    args = _train_cmd(workdir, *SETS)[2:] if first else _resume_cmd(workdir)[2:]
    result = subprocess.run(
        [sys.executable, "-c", script] + args,
        capture_output=True,
        text=True,
        timeout=600,
        env=environ,
    )
    assert result.returncode == -signal.SIGKILL, result.stderr[-3000:]
    return result.stderr


def _resume_cmd(workdir):
    return [sys.executable, "-m", "agents.train", f"--workdir={workdir}", "--noprogress"]


def _log(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return [
            {k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in csv.DictReader(f)
        ]


def _policy(workdir):
    with np.load(os.path.join(workdir, "policy.npz")) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.slow
def test_run_sigkilled_at_several_points_and_resumed_is_the_uninterrupted_run(tmp_path):
    # The uninterrupted run in this process: the same program, XLA flags and machine.
    reference = str(tmp_path / "uninterrupted")
    training.train(reference, env=ENV, preset="tiny", overrides=SETS, progress=False)

    workdir = str(tmp_path / "killed")
    for i, kill in enumerate(KILLS):
        err = _killed_run(workdir, kill, first=i == 0, environ=_environ(tmp_path))
        assert "not exact" not in err, err[-3000:]
    done = subprocess.run(
        _resume_cmd(workdir), capture_output=True, text=True, timeout=600, env=_environ(tmp_path)
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "not exact" not in done.stderr

    expected, got = _log(reference), _log(workdir)
    assert [int(r["step"]) for r in got] == list(range(300, 3001, 300))
    for row_expected, row_got in zip(expected, got):
        assert row_got == row_expected, row_got["step"]
    assert len(got) == len(expected)
    a, b = _policy(reference), _policy(workdir)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)

    with open(os.path.join(workdir, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(reference, "summary.json")) as f:
        uninterrupted = json.load(f)
    # Resumed from step_750, step_1250 and step_2000 (the kill before step_1500's checkpoint
    # and the last one each lost the progress since the previous checkpoint), then to the end.
    assert (summary["resumes"], summary["resumes_exact"]) == (3, True)
    assert (uninterrupted["resumes"], uninterrupted["resumes_exact"]) == (0, True)
    differ = ("wall_s", "cpu_s", "timers", "converged_wall_s", "converged_cpu_s", "resumes")
    assert {k: v for k, v in summary.items() if k not in differ} == {
        k: v for k, v in uninterrupted.items() if k not in differ
    }
    shutil.rmtree(tmp_path)  # 24 checkpoints of replay
