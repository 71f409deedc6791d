"""Forking a run at a checkpoint with changed settings (agents.fork)."""

import csv
import json
import os

import pytest

from agents import fork as fork_lib
from agents import training

ENV = "baseline_pos_id2"


# Clock columns differ between any two runs; every other column is a result of the run.
CLOCKS = ("wall_s", "cpu_s", "steps_per_s", "learner_share", "acting_share", "simulation_share")


def _log(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return [{k: v for k, v in r.items() if k not in CLOCKS} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A finished tiny run, checkpoints at steps 500 and 1000."""
    workdir = str(tmp_path_factory.mktemp("fork") / "source")
    training.train(workdir, env=ENV, preset="tiny", progress=False)
    return workdir


def _snapshot(workdir):
    return {
        os.path.relpath(os.path.join(d, n), workdir): os.path.getmtime(os.path.join(d, n))
        for d, _, names in os.walk(workdir)
        for n in names
    }


@pytest.mark.slow
def test_an_unchanged_fork_continues_exactly_as_the_source_did(source, tmp_path):
    before = _snapshot(source)
    destination = str(tmp_path / "same")
    assert fork_lib.fork(source, destination, step=500) == 500
    assert [r["step"] for r in _log(destination)] == ["500"]
    summary = training.train(destination, progress=False)
    assert summary["steps"] == 1000
    # The learner columns too: the fork resumed the source's exact state at step 500.
    assert _log(destination) == _log(source)
    assert _snapshot(source) == before  # the source is not touched


@pytest.mark.slow
def test_a_fork_records_its_changes_and_origin(source, tmp_path):
    destination = str(tmp_path / "relabel")
    fork_lib.fork(
        source, destination, step=500, overrides=["mpo.hindsight_fraction=0.5", "total_steps=1500"]
    )
    with open(os.path.join(destination, "config.json")) as f:
        saved = json.load(f)
    assert saved["forked_from"] == {
        "workdir": os.path.relpath(source, destination),
        "step": 500,
    }
    assert os.path.samefile(os.path.join(destination, saved["forked_from"]["workdir"]), source)
    assert saved["overrides"][-2:] == ["mpo.hindsight_fraction=0.5", "total_steps=1500"]
    assert saved["config"]["mpo"]["hindsight_fraction"] == 0.5
    summary = training.train(destination, progress=False)
    assert summary["steps"] == 1500
    assert [r["step"] for r in _log(destination)] == ["500", "1000", "1500"]
    # Same start, other learner: the rows after the fork differ from the source's.
    assert _log(destination)[1]["critic_loss"] != _log(source)[1]["critic_loss"]


@pytest.mark.slow
def test_a_fork_takes_the_sources_snapshots_up_to_its_step(tmp_path):
    from agents import policy as policy_lib

    source = str(tmp_path / "source")
    training.train(source, env=ENV, preset="tiny", overrides=["snapshot_every=250"], progress=False)
    assert policy_lib.snapshot_steps(source) == [250, 500, 750, 1000]
    destination = str(tmp_path / "fork")
    fork_lib.fork(source, destination, step=500, overrides=["total_steps=1500"])
    assert policy_lib.snapshot_steps(destination) == [250, 500]
    for step in (250, 500):
        with open(policy_lib.snapshot_path(source, step), "rb") as a:
            with open(policy_lib.snapshot_path(destination, step), "rb") as b:
                assert a.read() == b.read()
    training.train(destination, progress=False)
    assert policy_lib.snapshot_steps(destination) == [250, 500, 750, 1000, 1250, 1500]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(step=700), r"no checkpoint at step 700; it has steps \[500, 1000\]"),
        (dict(step=500, overrides=["mpo.hidden_sizes=8,8"]), "do not fit checkpoint step_500"),
        (dict(step=1000), "at or past its budget total_steps=1000"),
        (dict(overrides=["mpo.no_such_field=1"]), "no_such_field"),
    ],
)
@pytest.mark.slow
def test_bad_forks_are_refused_and_leave_nothing(source, tmp_path, kwargs, message):
    destination = str(tmp_path / "bad")
    with pytest.raises(ValueError, match=message):
        fork_lib.fork(source, destination, **kwargs)
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_a_fork_never_writes_over_a_run_or_reads_a_non_run(source, tmp_path):
    with pytest.raises(ValueError, match="exists and is not empty"):
        fork_lib.fork(source, source, step=500)
    with pytest.raises(ValueError, match="holds no run"):
        fork_lib.fork(str(tmp_path), str(tmp_path / "x"))
