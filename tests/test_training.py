"""agents.train end to end: logs, checkpoints, resume after a kill, seeds, bad input."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from agents import checkpoint as ckpt
from agents import load_policy, policy as policy_lib, training
from agents import machine
from agents.config import apply_overrides
from agents.presets import PRESETS

ENV = "baseline_pos_id2"


def _rows(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_short_run_writes_logs_checkpoint_and_policy(tmp_path):
    workdir = str(tmp_path / "run")
    summary = training.train(workdir, env=ENV, preset="tiny", progress=False)
    assert summary["steps"] == PRESETS["tiny"].total_steps
    assert summary["cpu_kind"] == machine.cpu_kind()  # costs compare within one CPU kind
    rows = _rows(workdir)
    assert [int(r["step"]) for r in rows] == [500, 1000]
    for key in ("eval_success", "critic_loss", "temperature", "steps_per_s", "learner_share"):
        assert rows[-1][key] != ""
    assert np.isfinite(float(rows[-1]["critic_loss"]))
    assert ckpt.latest(os.path.join(workdir, "checkpoints")).endswith("step_1000")
    policy = load_policy(workdir)
    assert policy.env_name == ENV and policy.steps == 1000
    obs = np.zeros((3, policy.obs_dim), np.float32)
    commands = policy(obs)
    assert commands.shape == (3, 6) and commands.min() >= 0 and commands.max() <= 1
    sampled = policy(obs, deterministic=False, rng=np.random.default_rng(0))
    assert not np.allclose(sampled, commands)
    # A finished run returns its summary without training again.
    again = training.train(workdir, progress=False)
    assert again["wall_s"] == summary["wall_s"]


def _tiny_run(workdir, seed, overrides):
    """Trains a tiny-preset run of ENV into `workdir`; returns its log rows."""
    training.train(workdir, env=ENV, seed=seed, preset="tiny", progress=False, overrides=overrides)
    return _rows(workdir)


@pytest.mark.slow
def test_same_seed_same_first_losses_other_seed_differs(tmp_path):
    def first_row(name, seed):
        return _tiny_run(str(tmp_path / name), seed, ["total_steps=500"])[0]

    a, b, c = first_row("a", 3), first_row("b", 3), first_row("c", 4)
    for key in ("critic_loss", "actor_loss", "train_return", "q_mean"):
        assert a[key] == b[key], key
    assert a["critic_loss"] != c["critic_loss"]


@pytest.mark.slow
def test_evaluation_count_leaves_training_unchanged(tmp_path):
    # The study preset's evaluation count was raised for the criterion's resolution; that is
    # only sound if evaluations draw on no random stream the training uses.
    def run(name, episodes):
        workdir = str(tmp_path / name)
        return _tiny_run(workdir, 5, [f"eval_episodes={episodes}"]), load_policy(workdir)

    (few, policy_few), (many, policy_many) = run("few", 1), run("many", 6)
    assert len(few) == len(many) == 2
    for a, b in zip(few, many):
        for key in ("train_return", "train_length", "critic_loss", "actor_loss", "q_mean"):
            assert a[key] == b[key], key
    obs = np.random.default_rng(0).normal(size=(4, policy_few.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(policy_few(obs), policy_many(obs))


@pytest.mark.slow
def test_warm_up_rows_are_not_evaluated_but_a_final_row_is(tmp_path):
    # Before the first update the greedy policy is the initial actor: no evaluation is run.
    rows = _tiny_run(
        str(tmp_path / "warm"),
        0,
        ["total_steps=1500", "eval_every=500", "mpo.steps_before_batches=1000"],
    )
    warm, learned = (
        [r for r in rows if r["updates"] == "0"],
        [r for r in rows if r["updates"] != "0"],
    )
    assert [int(r["step"]) for r in warm] == [500] and len(learned) == 2
    for row in warm:
        assert row["train_return"] != "" and row["converged"] == "0"
        assert row["eval_success"] == row["target_success"] == row["eval_return"] == ""
    for row in learned:
        assert row["eval_success"] != "" and row["target_success"] != ""
    # A run that ends in its warm-up still reports a greedy score at its final row.
    workdir = str(tmp_path / "short")
    summary = training.train(
        workdir,
        env=ENV,
        preset="tiny",
        progress=False,
        overrides=["total_steps=1000", "eval_every=500", "mpo.steps_before_batches=5000"],
    )
    rows = _rows(workdir)
    assert [r["updates"] for r in rows] == ["0", "0"]
    assert rows[0]["eval_success"] == "" and rows[1]["eval_success"] != ""
    assert summary["final_eval_success"] == float(rows[1]["eval_success"])


class _Killed(Exception):
    pass


@pytest.mark.slow
def test_resume_after_kill_continues_step_count(tmp_path):
    workdir = str(tmp_path / "run")
    overrides = ["total_steps=2000", "eval_every=500", "checkpoint_every=500"]

    def kill_after_1200(trainer):
        if trainer.steps >= 1200:
            raise _Killed

    with pytest.raises(_Killed):
        training.train(
            workdir,
            env=ENV,
            preset="tiny",
            overrides=overrides,
            progress=False,
            on_iteration=kill_after_1200,
        )
    assert not os.path.exists(os.path.join(workdir, "summary.json"))
    resumed_from = []
    summary = training.train(
        workdir, progress=False, on_iteration=lambda t: resumed_from.append(t.steps)
    )
    assert resumed_from[0] == 1000 + PRESETS["tiny"].num_envs  # lost at most one interval
    assert summary["steps"] == 2000
    steps = [int(r["step"]) for r in _rows(workdir)]
    assert steps == [500, 1000, 1500, 2000]  # the row logged after the checkpoint is not doubled


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_with_workdir_alone(tmp_path):
    workdir = str(tmp_path / "run")
    cmd = [sys.executable, "-m", "agents.train", f"--workdir={workdir}", "--noprogress"]
    proc = subprocess.Popen(
        cmd
        + [
            f"--env={ENV}",
            "--preset=tiny",
            "--set=total_steps=100000",
            "--set=checkpoint_every=500",
            "--set=eval_every=50000",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    ckpt_dir = os.path.join(workdir, "checkpoints")
    while time.time() < deadline:
        path = os.path.exists(ckpt_dir) and ckpt.latest(ckpt_dir)
        if path and int(path.rsplit("_", 1)[1]) >= 1000:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = int(ckpt.latest(ckpt_dir).rsplit("_", 1)[1])
    assert killed_at >= 1000
    _, meta = ckpt.load(ckpt.latest(ckpt_dir))
    assert meta["steps"] == killed_at
    # Resume for a little more, with only --workdir (+ a larger budget is not allowed; so
    # resume in-process with a hook that stops after a few iterations).
    seen = []

    def stop(trainer):
        seen.append(trainer.steps)
        if len(seen) >= 3:
            raise _Killed

    with pytest.raises(_Killed):
        training.train(workdir, progress=False, on_iteration=stop)
    assert seen[0] == killed_at + PRESETS["tiny"].num_envs


@pytest.mark.slow
def test_corrupted_and_incompatible_checkpoints_raise(tmp_path):
    workdir = str(tmp_path / "run")
    training.train(
        workdir,
        env=ENV,
        preset="tiny",
        progress=False,
        overrides=["total_steps=500", "checkpoint_every=500"],
    )
    os.remove(os.path.join(workdir, "summary.json"))
    latest = ckpt.latest(os.path.join(workdir, "checkpoints"))
    arrays_path = os.path.join(latest, "arrays.npz")
    with open(arrays_path, "r+b") as f:
        f.truncate(os.path.getsize(arrays_path) // 2)
    with pytest.raises(ckpt.CheckpointError, match="corrupted"):
        training.train(workdir, progress=False)
    # A checkpoint from different network sizes is refused, never silently restarted.
    with open(os.path.join(workdir, "config.json")) as f:
        saved = json.load(f)
    other = str(tmp_path / "other")
    training.train(
        other,
        env=ENV,
        preset="tiny",
        progress=False,
        overrides=["total_steps=500", "mpo.hidden_sizes=8,8"],
    )
    os.remove(os.path.join(other, "summary.json"))
    with open(os.path.join(other, "config.json"), "w") as f:
        json.dump(dict(saved, config=dict(saved["config"], total_steps=1000)), f)
    with pytest.raises(ckpt.CheckpointError, match="shape"):
        training.train(other, progress=False)


@pytest.mark.slow
def test_bad_input_errors(tmp_path):
    with pytest.raises(ValueError, match="give --env"):
        training.train(str(tmp_path / "empty"), progress=False)
    with pytest.raises(ValueError, match="unknown environment"):
        training.train(str(tmp_path / "x"), env="baseline_pos_id9", progress=False)
    with pytest.raises(ValueError, match="unknown preset"):
        training.train(str(tmp_path / "y"), env=ENV, preset="huge", progress=False)
    with pytest.raises(ValueError, match="valid mpo fields"):
        apply_overrides(PRESETS["tiny"], ["mpo.batchsize=3"])
    with pytest.raises(ValueError, match="cannot parse"):
        apply_overrides(PRESETS["tiny"], ["num_envs=many"])
    with pytest.raises(ValueError, match="positive integer"):
        apply_overrides(PRESETS["tiny"], ["num_envs=0"])
    workdir = str(tmp_path / "run")
    training.train(workdir, env=ENV, preset="tiny", progress=False, overrides=["total_steps=500"])
    with pytest.raises(ValueError, match="different settings"):
        training.train(workdir, env="hybrid_pos_id2", progress=False)
    result = subprocess.run(
        [sys.executable, "-m", "agents.train", f"--workdir={tmp_path}/new"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2 and "give --env" in result.stderr


@pytest.mark.slow
def test_snapshots_are_the_policies_of_shorter_budgets(tmp_path):
    # A snapshot at step N must be exactly the policy a run with total_steps=N ends with:
    # that is what lets one long run stand for every shorter budget.
    from analysis import evaluate

    long_run, short_run = str(tmp_path / "long"), str(tmp_path / "short")
    long_rows = _tiny_run(long_run, 2, ["snapshot_every=250"])
    short_rows = _tiny_run(short_run, 2, ["total_steps=500"])
    assert policy_lib.snapshot_steps(long_run) == [250, 500, 750, 1000]
    assert policy_lib.snapshot_steps(short_run) == []
    for key in ("train_return", "critic_loss", "q_mean"):  # snapshots leave training alone
        assert long_rows[0][key] == short_rows[0][key], key
    obs = np.random.default_rng(1).normal(size=(5, load_policy(long_run).obs_dim))
    obs = obs.astype(np.float32)
    at_500 = load_policy(long_run, step=500)
    assert at_500.steps == 500
    np.testing.assert_array_equal(at_500(obs), load_policy(short_run)(obs))
    np.testing.assert_array_equal(load_policy(long_run, step=1000)(obs), load_policy(long_run)(obs))
    assert not np.array_equal(at_500(obs), load_policy(long_run)(obs))
    with pytest.raises(FileNotFoundError, match="kept steps: 250, 500, 750, 1000"):
        load_policy(long_run, step=600)
    with pytest.raises(FileNotFoundError, match="snapshot_every"):
        load_policy(short_run, step=500)
    record = evaluate.evaluate_workdir(
        long_run, num_rollouts=2, video=False, progress=False, policy_step=500
    )
    out = os.path.join(long_run, "evaluation_policy_500")
    with open(os.path.join(out, "metrics.json")) as f:
        saved = json.load(f)
    assert saved["policy_steps"] == record["policy_steps"] == 500 and saved["policy_snapshot"]
    assert saved["workdir"] == "long"  # the folder's name, never a machine's path
    assert not os.path.exists(os.path.join(long_run, "evaluation"))
