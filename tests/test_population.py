"""agents.population: a population reproduces separate runs, survives a kill, hands its
workdirs to agents.train, refuses mixed configs; the study's `population` backend.

Every process killed here was started here.
"""

import csv
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from agents import checkpoint as ckpt
from agents import files as files_lib
from agents import population as pop_lib
from agents import training
from agents.population import Member
from tests.test_kill_safety import _reap, _wait_for

# Two cells and two seeds: the population's agents differ in both.
AGENTS = (("baseline_pos_id2", 0), ("hybrid_pos_vel_id3", 1))
# Columns that measure time, not training: they differ between any two runs.
TIMING = {"wall_s", "cpu_s", "steps_per_s", "learner_share", "acting_share", "simulation_share"}
RTOL = 1e-5


def _rows(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return list(csv.DictReader(f))


def _policy(workdir):
    with np.load(os.path.join(workdir, "policy.npz")) as data:
        return {k: data[k] for k in data.files}


def _assert_same_run(got, want):
    """Same log rows (timing columns aside) and policy.npz, to RTOL; returns the names of the
    values that are close but not identical (vmapped XLA vs the unbatched round)."""
    inexact = []
    rows, expected = _rows(got), _rows(want)
    assert [r["step"] for r in rows] == [r["step"] for r in expected]
    for row, ref in zip(rows, expected):
        for key in set(ref) - TIMING:
            if row[key] == ref[key]:
                continue
            assert row[key] != "" and ref[key] != "", (key, row[key], ref[key])
            assert float(row[key]) == pytest.approx(float(ref[key]), rel=RTOL, abs=1e-8), key
            inexact.append(f"log.{key}@{row['step']}")
    policy, ref_policy = _policy(got), _policy(want)
    assert sorted(policy) == sorted(ref_policy)
    for key, value in ref_policy.items():
        if not np.array_equal(policy[key], value):
            np.testing.assert_allclose(policy[key], value, rtol=RTOL, atol=1e-7, err_msg=key)
            inexact.append(f"policy.{key}")
    return inexact


@pytest.mark.slow
def test_population_of_two_reproduces_two_separate_runs(tmp_path, capsys):
    for env, seed in AGENTS:
        training.train(tmp_path / "apart" / env, env=env, seed=seed, preset="tiny", progress=False)
    # 'map' (the CPU default): each agent's round is the unbatched one, bit for bit. 'vmap'
    # (the accelerator default): batched matmuls, equal to float32 rounding.
    for batching, exact in (("map", True), ("vmap", False)):
        root = tmp_path / batching
        members = [Member(str(root / env), env, seed, "tiny") for env, seed in AGENTS]
        finished = []
        summaries = pop_lib.train_population(
            members,
            progress=False,
            on_finished=lambda i, s: finished.append(i),
            batching=batching,
        )
        assert sorted(finished) == [0, 1]
        for (env, seed), summary in zip(AGENTS, summaries):
            apart = json.load(open(tmp_path / "apart" / env / "summary.json"))
            for key in ("env", "seed", "steps", "updates", "episodes", "final_eval_success"):
                assert summary[key] == apart[key], key
            assert summary["updates"] > 0  # the population's round ran
            inexact = _assert_same_run(str(root / env), str(tmp_path / "apart" / env))
            with capsys.disabled():  # how exact it was, for docs/measurements.md
                print(f"\n{batching} {env}: {len(inexact)} values close, not equal: {inexact[:8]}")
            assert inexact == [] or not exact
            saved = json.load(open(root / env / "config.json"))
            assert saved == json.load(open(tmp_path / "apart" / env / "config.json"))
    # A finished population returns its summaries without training again.
    again = pop_lib.train_population(members, progress=False)
    assert [s["wall_s"] for s in again] == [s["wall_s"] for s in summaries]


# A SIGKILL of a real population process while it writes the second agent's step-750
# checkpoint (the first agent's is complete), so the two resume from different steps (750,
# 500). steps_between_batches=30 puts their update rounds out of phase after the resume (the
# population then runs rounds with only one agent due), and the first agent drops out 250
# steps before the other.
OUT_OF_PHASE = ["eval_every=250", "checkpoint_every=250", "mpo.steps_between_batches=30"]


@pytest.mark.slow
def test_killed_population_resumes_and_its_runs_go_on_with_agents_train(tmp_path):
    workdirs = [str(tmp_path / "pop" / env / f"seed_{seed}") for env, seed in AGENTS]
    cmd = [sys.executable, "-m", "agents.population"]
    cmd += [f"--workdir={w}" for w in workdirs] + [f"--env={env}" for env, _ in AGENTS]
    cmd += [f"--seed={seed}" for _, seed in AGENTS] + ["--preset=tiny", "--noprogress"]
    cmd += [f"--set={s}" for s in OUT_OF_PHASE]
    killer = (
        "import os, signal, sys\n"
        "from agents import checkpoint, population\n"
        "original = checkpoint._write_json\n"
        "def patched(path, data):\n"
        f"    if data['step'] == 750 and {workdirs[1]!r} in path:\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    return original(path, data)\n"
        "checkpoint._write_json = patched\n"
        "sys.argv = sys.argv[1:]; population.main()\n"
    )
    killed = subprocess.run(
        [sys.executable, "-c", killer] + cmd[2:], capture_output=True, text=True, timeout=900
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    steps = [ckpt.load(ckpt.latest(os.path.join(w, "checkpoints")))[1]["steps"] for w in workdirs]
    assert steps == [750, 500]

    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    lines = [json.loads(line) for line in resumed.stdout.splitlines() if line.startswith("{")]
    assert [(r["workdir"], r["steps"]) for r in lines] == [(w, 1000) for w in workdirs]

    # What the population must reproduce: the uninterrupted runs, apart, by agents.train. With
    # exact resume (agents.loop) and the CPU's 'map' round, bit for bit.
    exact = pop_lib.default_batching() == "map"
    for (env, seed), w in zip(AGENTS, workdirs):
        apart = str(tmp_path / "apart" / env)
        training.train(
            apart, env=env, seed=seed, preset="tiny", overrides=OUT_OF_PHASE, progress=False
        )
        assert [int(r["step"]) for r in _rows(w)] == [250, 500, 750, 1000]  # no duplicates
        assert not [n for n in os.listdir(os.path.join(w, "checkpoints")) if "tmp" in n]
        inexact = _assert_same_run(w, apart)
        assert inexact == [] or not exact, inexact
        summary = json.load(open(os.path.join(w, "summary.json")))
        assert summary["resumes"] == 1 and summary["resumes_exact"] is True

    # Each run goes on alone with plain agents.train: resumed as finished, then extended.
    for w in workdirs:
        assert training.train(w, progress=False)["steps"] == 1000
        extended = training.train(w, overrides=["total_steps=1250"], progress=False)
        assert extended["steps"] == 1250
        assert [int(r["step"]) for r in _rows(w)] == [250, 500, 750, 1000, 1250]


def test_mismatched_configs_are_refused_before_anything_is_written(tmp_path):
    (env0, seed0), (env1, seed1) = AGENTS
    w0, w1 = str(tmp_path / "a"), str(tmp_path / "b")
    with pytest.raises(ValueError) as err:
        pop_lib.train_population(
            [
                Member(w0, env0, seed0, "tiny"),
                Member(w1, env1, seed1, "tiny", ["mpo.batch_size=16", "num_envs=3"]),
            ],
            progress=False,
        )
    text = str(err.value)
    assert "same TrainConfig apart from env and seed" in text
    assert f"mpo.batch_size: 32 ({w0}), 16 ({w1})" in text
    assert f"num_envs: 2 ({w0}), 3 ({w1})" in text
    assert "total_steps" not in text  # only what differs is listed
    assert not os.path.exists(w0) and not os.path.exists(w1)
    # dm_control tasks train without DEP: a different config from an arm cell's.
    with pytest.raises(ValueError, match="use_dep: True"):
        pop_lib.train_population(
            [Member(w0, env0, 0, "tiny"), Member(w1, "dm_control/cartpole-balance", 0, "tiny")],
            progress=False,
        )
    # The same config, but other observation sizes: one stacked learner cannot hold both.
    with pytest.raises(ValueError, match=r"observation and action sizes.*\(48, 6\).*\(5, 1\)"):
        pop_lib.train_population(
            [
                Member(w0, env0, 0, "tiny", ["use_dep=false"]),
                Member(w1, "dm_control/cartpole-balance", 0, "tiny"),
            ],
            progress=False,
        )
    with pytest.raises(ValueError, match="share the workdir"):
        pop_lib.train_population([Member(w0, env0, 0, "tiny"), Member(w0, env1, 1, "tiny")])
    assert not os.path.exists(w0) and not os.path.exists(w1)


def test_cli_flags_name_the_members(tmp_path):
    root = str(tmp_path)
    members = pop_lib.members_from_flags(["a_cell", "b_cell"], [0, 3], root, [], "tiny", ["x=1"])
    assert [(m.workdir, m.env, m.seed) for m in members] == [
        (os.path.join(root, e, f"seed_{s}"), e, s) for e in ("a_cell", "b_cell") for s in (0, 3)
    ]
    assert all(m.preset == "tiny" and m.overrides == ("x=1",) for m in members)
    with pytest.raises(ValueError, match="holds no run"):
        pop_lib.members_from_flags([], [], root, [], None, [])
    for w in (members[1].workdir, members[2].workdir):
        os.makedirs(w)
        open(os.path.join(w, "config.json"), "w").close()
    found = pop_lib.members_from_flags([], [], root, [], None, [])
    assert [m.workdir for m in found] == sorted([members[1].workdir, members[2].workdir])
    assert all(m.env is None and m.seed is None for m in found)
    with pytest.raises(ValueError, match="one env per"):
        pop_lib.members_from_flags(["a"], [], None, ["w1", "w2"], None, [])
    with pytest.raises(ValueError, match="not both"):
        pop_lib.members_from_flags([], [], root, ["w1"], None, [])


# ----------------------------------------------------------------------------- the study
@pytest.mark.slow
def test_study_population_backend_runs_two_jobs_in_one_process(tmp_path):
    from study import jobs, run

    cells = [env for env, _ in AGENTS]
    out = run.run_study(
        tmp_path,
        cells,
        seeds=[0],
        preset="tiny",
        overrides=["mpo.steps_before_batches=100000"],  # DEP only: no jit compile
        rollouts=5,
        video=False,
        backend="population",
        concurrency=1,
        population_size=2,
        retries=0,
    )
    assert out["failures"] == []
    assert [r["cell"] for r in out["results"]] == cells
    pids = set()
    for cell in cells:
        workdir = jobs.job_dir(tmp_path, cell, 0)
        assert jobs.is_finished(workdir)
        job = json.load(open(os.path.join(workdir, "job.json")))
        assert job["steps"] == 1000 and job["resumed_from_step"] == 0
        pids.add(json.load(open(os.path.join(workdir, "progress.json")))["pid"])
        assert "population" in open(os.path.join(workdir, "job.log")).read()
    assert len(pids) == 1  # both trained in one process
    assert os.path.exists(out["report"])


@pytest.mark.slow
def test_killed_study_driver_stops_its_population_after_a_checkpoint_of_every_agent(tmp_path):
    """SIGKILL of a study driver on the population backend: the population process (its child)
    gets SIGTERM, saves every agent at the step it reached, frees their workdirs and ends."""
    from study import backends

    cells = [env for env, _ in AGENTS]
    study_dir = str(tmp_path / "study")
    workdirs = [os.path.join(study_dir, cell, "seed_0") for cell in cells]
    cmd = [sys.executable, "-m", "study", f"--cells={','.join(cells)}", "--seeds=1"]
    cmd += ["--preset=tiny", "--set=total_steps=1000000", "--set=eval_every=1000000"]
    cmd += ["--set=checkpoint_every=1000000", "--set=mpo.steps_before_batches=100000000"]
    cmd += ["--rollouts=2", "--novideo", "--backend=population", "--concurrency=1"]
    cmd += ["--population_size=2", "--retries=0", f"--study_dir={study_dir}"]
    env = {k: v for k, v in os.environ.items() if k not in backends.JOB_THREAD_ENV}
    driver = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    pid = None
    try:
        _wait_for(
            lambda: all(os.path.exists(os.path.join(w, "progress.json")) for w in workdirs),
            600,
            "both agents to train",
        )
        pid = files_lib.read_lock_holder(workdirs[0])
        assert pid == files_lib.read_lock_holder(workdirs[1])  # one population process
        assert pid != driver.pid and backends._pid_alive(pid)
        driver.kill()
        driver.wait(timeout=60)
        _wait_for(lambda: not backends._pid_alive(pid), 300, f"population process {pid} to end")
    finally:
        _reap(driver, pid)
    for w in workdirs:
        _, meta = ckpt.load(ckpt.latest(os.path.join(w, "checkpoints")))
        assert meta["steps"] > 0  # saved at the step it reached, not at a checkpoint interval
        with files_lib.WorkdirLock(w):  # free: a rerun can resume it
            pass
