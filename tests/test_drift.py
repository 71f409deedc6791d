"""analysis.drift: policy snapshots evaluated along a run (movement against training length)."""

import json
import os

import pytest

from agents import training
from agents.files import write_json_atomic
from analysis import drift

ENV = "baseline_pos_id2"


@pytest.fixture(scope="module")
def snapshot_run(tmp_path_factory):
    workdir = str(tmp_path_factory.mktemp("drift") / "run")
    training.train(
        workdir, env=ENV, preset="tiny", progress=False, overrides=["snapshot_every=500"]
    )
    return workdir


@pytest.mark.slow
def test_steps_absolute_and_after_convergence(snapshot_run, tmp_path):
    assert drift.resolve_steps(snapshot_run, steps=[1000, 500]) == [500, 1000]
    with pytest.raises(ValueError, match="has not converged"):
        drift.resolve_steps(snapshot_run, after_convergence=[0])
    with pytest.raises(ValueError, match=r"no snapshot at step\(s\) \[700\]; kept: 500..1000"):
        drift.resolve_steps(snapshot_run, steps=[700])
    # A converged run: offsets count from its convergence step (summary.json).
    summary = json.load(open(os.path.join(snapshot_run, "summary.json")))
    write_json_atomic(os.path.join(snapshot_run, "summary.json"), dict(summary, converged_step=500))
    try:
        assert drift.resolve_steps(snapshot_run, after_convergence=[0, 500]) == [500, 1000]
    finally:
        write_json_atomic(os.path.join(snapshot_run, "summary.json"), summary)


def test_converged_step_of_a_running_job_reads_its_log(tmp_path):
    rows = "step,eval_success,target_success\n" + "".join(
        f"{s},{e},{t}\n" for s, e, t in ((100, 1, 0), (200, 1, 1), (300, 1, 1), (400, 1, 1))
    )
    (tmp_path / "log.csv").write_text(rows)
    write_json_atomic(tmp_path / "config.json", dict(config=dict(converge_consecutive=2)))
    assert drift.converged_step(tmp_path) == 300  # the second of two rows in a row


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.slow
def test_drift_rows_per_step_and_action_merge_into_one_file(snapshot_run):
    rows = drift.drift(snapshot_run, [500], num_rollouts=2, actions=("deterministic", "sampled"))
    assert [(r["step"], r["action"]) for r in rows] == [(500, "deterministic"), (500, "sampled")]
    assert all(r["num_rollouts"] == 2 for r in rows)
    for name in ("evaluation_policy_500", "evaluation_policy_500_sampled"):
        saved = json.load(open(os.path.join(snapshot_run, name, "metrics.json")))
        assert saved["policy_steps"] == 500
    sampled = json.load(
        open(os.path.join(snapshot_run, "evaluation_policy_500_sampled", "metrics.json"))
    )
    assert sampled["evaluation"]["deterministic"] is False
    drift.write_drift(snapshot_run, rows)
    later = drift.drift(snapshot_run, [1000], num_rollouts=2)
    drift.write_drift(snapshot_run, later + rows[:1])  # the same (step, action) is replaced
    saved = drift.read_drift(snapshot_run)
    assert [(r["step"], r["action"]) for r in saved] == [
        ("500", "deterministic"),
        ("500", "sampled"),
        ("1000", "deterministic"),
    ]
    with pytest.raises(ValueError, match="one of deterministic, sampled, mean, executed_mean"):
        drift.drift(snapshot_run, [500], actions=("greedy",))


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.slow
def test_a_named_greedy_action_is_evaluated_beside_the_runs_own(snapshot_run):
    # The tiny preset's own deterministic action is the Gaussian mean; `executed_mean` reads
    # the same snapshot with the study's, in a folder and a drift row of its own.
    rows = drift.drift(snapshot_run, [500], num_rollouts=2, actions=("executed_mean",))
    assert [(r["step"], r["action"]) for r in rows] == [(500, "executed_mean")]
    folder = os.path.join(snapshot_run, "evaluation_policy_500_executed_mean")
    saved = json.load(open(os.path.join(folder, "metrics.json")))
    assert saved["evaluation"]["greedy_action"] == "executed_mean"
    assert saved["evaluation"]["deterministic"] is True
    own = drift.drift(snapshot_run, [500], num_rollouts=2)[0]
    assert own["action"] == "deterministic"
    own_saved = json.load(open(os.path.join(snapshot_run, "evaluation_policy_500", "metrics.json")))
    assert own_saved["evaluation"]["greedy_action"] == "mean"


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.slow
def test_a_converged_study_job_evaluates_its_drift_points(snapshot_run):
    from study import jobs

    summary = json.load(open(os.path.join(snapshot_run, "summary.json")))
    converged = dict(summary, converged=True, converged_step=500)
    write_json_atomic(os.path.join(snapshot_run, "summary.json"), converged)
    try:
        job = jobs.Job(ENV, 0, snapshot_run, "tiny", rollouts=2, video=False, drift=(0, 500, 900))
        # Rows left by the module's other tests, when they ran first in this process.
        if os.path.exists(os.path.join(snapshot_run, drift.DRIFT_FILE)):
            os.remove(os.path.join(snapshot_run, drift.DRIFT_FILE))
        jobs._evaluate_drift(job)
        rows = drift.read_drift(snapshot_run)
        assert {(r["step"], r["action"]) for r in rows} == {
            (step, action) for step in ("500", "1000") for action in ("deterministic", "sampled")
        }
        assert [r["steps_after_convergence"] for r in rows[::2]] == ["0", "500"]
        log = open(os.path.join(snapshot_run, "job.log")).read()
        assert "snapshots kept at 2 of the 3 steps asked" in log  # +900 has no snapshot
    finally:
        write_json_atomic(os.path.join(snapshot_run, "summary.json"), summary)
