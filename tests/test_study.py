"""The study runner: cell selection, resume, retries and failure reports, the Ray backend.

Jobs use the 'tiny' preset with no learner updates (FAST: DEP acts for the whole 1000-step
budget, so no jit compile) and 5 evaluation rollouts without video: each takes seconds.
"""

import csv
import json
import math
import os

import pytest

import arm_suite
from analysis import study

FAST = ["mpo.steps_before_batches=100000"]
RUN = dict(seeds=[0], preset="tiny", overrides=FAST, rollouts=5, video=False)


# ----------------------------------------------------------------------------- selection
def test_select_cells_patterns_and_order():
    assert study.select_cells(None) == list(arm_suite.ALL)
    assert study.select_cells("") == list(arm_suite.ALL)
    assert study.select_cells("baseline_pos_id*") == [f"baseline_pos_id{k}" for k in (2, 3, 4, 5)]
    # several patterns, overlaps counted once, arm_suite.ALL order kept
    got = study.select_cells(" *_pos_vel_id5, baseline_pos_vel_id5 ,hybrid_pos_id2")
    assert got == [
        "baseline_pos_vel_id5",
        "execution_noise_pos_vel_id5",
        "optimality_principles_pos_vel_id5",
        "hybrid_pos_id2",
        "hybrid_pos_vel_id5",
    ]
    assert study.select_cells(["hybrid_pos_id2"]) == ["hybrid_pos_id2"]
    assert len(study.select_cells("*")) == 48


def test_select_cells_errors_list_valid_names():
    with pytest.raises(ValueError) as err:
        study.select_cells("baseline_pos_id*,baseline_pos_id7")
    text = str(err.value)
    assert "['baseline_pos_id7']" in text and "hybrid_pos_vel_acc_id5" in text


def test_parse_seeds():
    assert study.parse_seeds("3") == [0, 1, 2]
    assert study.parse_seeds("0,5") == [0, 5]
    assert study.parse_seeds("7,") == [7]
    for bad in ("0", "-1", "a", "1,1", "1,-2"):
        with pytest.raises(ValueError, match="seeds"):
            study.parse_seeds(bad)


def test_job_dir_naming(tmp_path):
    assert study.job_dir(tmp_path, "hybrid_pos_id2", 3) == str(
        tmp_path / "hybrid_pos_id2" / "seed_3"
    )


# ----------------------------------------------------------------------------- aggregation
def _result(cell, seed, **m):
    return dict(cell=cell, seed=seed, metrics=dict(arm_suite.parse_name(cell), **m))


def test_aggregate_means_std_and_invalid_v_bell():
    rs = [
        _result("baseline_pos_vel_id2", 0, p_line=0.9, v_bell=0.8, movement_time=0.5),
        _result("baseline_pos_vel_id2", 1, p_line=1.0, v_bell=float("nan"), movement_time=0.7),
        _result("baseline_pos_id2", 0, p_line=0.95, v_bell=None),
    ]
    cells = {c["cell"]: c for c in study.aggregate(rs)}
    c = cells["baseline_pos_vel_id2"]
    assert c["n_seeds"] == 2 and c["p_line"] == pytest.approx(0.95)
    assert c["p_line_std"] == pytest.approx(0.0707, abs=1e-3)
    assert c["v_bell"] == pytest.approx(0.8) and c["v_bell_n_valid"] == 1
    assert cells["baseline_pos_id2"]["p_line_std"] is None  # one seed: no spread
    assert math.isnan(cells["baseline_pos_id2"]["v_bell"])  # null = invalid


def test_findings_pass_fail_not_run():
    cells = []
    for k in (2, 3, 4, 5):
        cells.append(
            dict(
                arm_suite.parse_name(f"baseline_pos_id{k}"),
                cell=f"baseline_pos_id{k}",
                n_seeds=1,
                v_bell=float("nan"),
                v_bell_n_valid=0,
                u_triphasic=0,
                p_line=0.95,
                movement_time=0.3 + 0.1 * k,
            )
        )
        cells.append(
            dict(
                arm_suite.parse_name(f"baseline_pos_vel_id{k}"),
                cell=f"baseline_pos_vel_id{k}",
                n_seeds=1,
                v_bell=0.7 + 0.05 * k,
                v_bell_n_valid=1,
                u_triphasic=1,
                p_line=0.85 if k == 5 else 0.95,
                movement_time=0.5,
            )
        )
    status = {f["claim"][:3]: f["status"] for f in study.findings(cells)}
    # (d): baseline pos_vel has a constant movement time, so its R_F is undefined: FAIL
    assert status == {"(a)": "PASS", "(b)": "PASS", "(c)": "PASS", "(d)": "FAIL", "(e)": "FAIL"}
    only_pos = [c for c in cells if c["requirement"] == "pos"]
    status = {f["claim"][:3]: f["status"] for f in study.findings(only_pos)}
    assert status["(b)"] == "NOT RUN" and status["(c)"] == "NOT RUN"
    assert all(f["status"] == "NOT RUN" for f in study.findings([]))


def test_report_judges_findings_on_learned_agents_only(tmp_path):
    # An agent that never reaches the target has metrics, but they are not those of a reach:
    # with it counted, (a) and (e) would fail.
    good = _result(
        "baseline_pos_id2",
        0,
        p_line=0.95,
        v_bell=float("nan"),
        u_triphasic=0,
        movement_time=0.4,
        success_rate=1.0,
    )
    bad = _result(
        "baseline_pos_id3",
        0,
        p_line=0.2,
        v_bell=0.7,
        u_triphasic=1,
        movement_time=float("nan"),
        success_rate=0.0,
    )
    path = study.write_report(str(tmp_path), [good, bad], [])
    with open(path) as f:
        report = f.read()
    assert "left out: baseline_pos_id3 seed 0" in report
    findings = report.split("## The paper's findings")[1].split("## ")[0]
    assert "**PASS** (a)" in findings and "**PASS** (e)" in findings
    assert "baseline_pos_id3" not in findings.split("left out:")[1].split("\n", 1)[1]


# ----------------------------------------------------------------------------- resume, faults
class _Killed(Exception):
    pass


def test_resume_skip_retry_and_failure_report(tmp_path):
    from agents.train import train

    done, bad = "baseline_pos_id2", "baseline_pos_vel_id2"
    workdir = study.job_dir(tmp_path, done, 0)

    def kill_after_first_checkpoint(trainer):
        if os.path.exists(os.path.join(workdir, "checkpoints", "LATEST")):
            raise _Killed

    with pytest.raises(_Killed):  # an interrupted run: checkpoint at step 500 of 1000
        train(
            workdir,
            env=done,
            seed=0,
            preset="tiny",
            overrides=FAST,
            progress=False,
            on_iteration=kill_after_first_checkpoint,
        )
    assert not os.path.exists(os.path.join(workdir, "summary.json"))

    out = study.run_study(
        tmp_path, [done, bad], concurrency=2, retries=1, inject_failures={bad: 99}, **RUN
    )
    # the interrupted job resumed from its checkpoint, not from zero
    job = json.load(open(os.path.join(workdir, "job.json")))
    assert job["resumed_from_step"] == 500 and job["steps"] == 1000
    with open(os.path.join(workdir, "log.csv")) as f:
        assert [int(float(r["step"])) for r in csv.DictReader(f)] == [500, 1000]
    # the failing job was retried, then recorded; the other one finished
    assert [(f["cell"], f["attempts"]) for f in out["failures"]] == [(bad, 2)]
    assert "InjectedFailure" in out["failures"][0]["error"]
    assert json.load(open(tmp_path / "failures.json")) == out["failures"]
    assert [r["cell"] for r in out["results"]] == [done]
    report = (tmp_path / "report.md").read_text()
    assert "InjectedFailure" in report and "NOT LEARNED" in report
    assert "(a) pos-only" in report and "Compute per cell" in report
    with open(tmp_path / "results.csv") as f:
        rows = {r["cell"]: r for r in csv.DictReader(f)}
    assert rows[done]["status"] == "ok" and rows[bad]["status"] == "failed"
    assert (tmp_path / "report.csv").exists()

    # rerun: the finished job is skipped (not retrained), a transient failure is retried away
    summary = os.path.join(workdir, "summary.json")
    mtime = os.stat(summary).st_mtime_ns
    out = study.run_study(
        tmp_path, [done, bad], concurrency=2, retries=1, inject_failures={bad: 1}, **RUN
    )
    assert out["skipped"] == [f"{done}/seed_0"] and out["ran"] == [f"{bad}/seed_0"]
    assert os.stat(summary).st_mtime_ns == mtime
    assert out["failures"] == [] and json.load(open(tmp_path / "failures.json")) == []
    assert sorted(r["cell"] for r in out["results"]) == sorted([done, bad])
    assert (
        json.load(open(os.path.join(study.job_dir(tmp_path, bad, 0), "job.json")))["attempt"] == 1
    )

    # the study directory keeps its settings
    with pytest.raises(ValueError, match="preset"):
        study.run_study(tmp_path, [done], **dict(RUN, preset="quick"))
    with pytest.raises(ValueError, match="overrides"):
        study.run_study(tmp_path, [done], **dict(RUN, overrides=[]))


# ----------------------------------------------------------------------------- Ray
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # ray.init's fork+exec
def test_ray_backend_runs_two_cells(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        cells = ["baseline_pos_id2", "execution_noise_pos_id2"]
        out = study.run_study(tmp_path, cells, backend="ray", ray_num_cpus=1, retries=0, **RUN)
    finally:
        ray.shutdown()
    assert out["failures"] == []
    assert [r["cell"] for r in out["results"]] == cells
    for cell in cells:
        assert study.is_finished(study.job_dir(tmp_path, cell, 0))
    assert os.path.exists(out["report"])
