"""The study runner: cell selection, resume, retries and failure reports, the Ray backend,
jobs that end with a killed driver.

Jobs use the 'tiny' preset with no learner updates (FAST: DEP acts for the whole 1000-step
budget, so no jit compile) and 5 evaluation rollouts without video: each takes seconds.
"""

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import arm_suite
from agents import checkpoint as ckpt
from agents import files
from analysis import report as report_lib
from study import backends, jobs, layout, run, status
from tests.test_kill_safety import _reap, _wait_for

FAST = ["mpo.steps_before_batches=100000"]
RUN = dict(seeds=[0], preset="tiny", overrides=FAST, rollouts=5, video=False)


# ----------------------------------------------------------------------------- selection
def test_select_cells_patterns_and_order():
    assert run.select_cells(None) == list(arm_suite.ALL)
    assert run.select_cells("") == list(arm_suite.ALL)
    assert run.select_cells("baseline_pos_id*") == [f"baseline_pos_id{k}" for k in (2, 3, 4, 5)]
    # several patterns, overlaps counted once, arm_suite.ALL order kept
    got = run.select_cells(" *_pos_vel_id5, baseline_pos_vel_id5 ,hybrid_pos_id2")
    assert got == [
        "baseline_pos_vel_id5",
        "execution_noise_pos_vel_id5",
        "optimality_principles_pos_vel_id5",
        "hybrid_pos_id2",
        "hybrid_pos_vel_id5",
    ]
    assert run.select_cells(["hybrid_pos_id2"]) == ["hybrid_pos_id2"]
    assert len(run.select_cells("*")) == 48


def test_select_cells_errors_list_valid_names():
    with pytest.raises(ValueError) as err:
        run.select_cells("baseline_pos_id*,baseline_pos_id7")
    text = str(err.value)
    assert "['baseline_pos_id7']" in text and "hybrid_pos_vel_acc_id5" in text


def test_parse_seeds():
    assert run.parse_seeds("3") == [0, 1, 2]
    assert run.parse_seeds("0,5") == [0, 5]
    assert run.parse_seeds("7,") == [7]
    for bad in ("0", "-1", "a", "1,1", "1,-2"):
        with pytest.raises(ValueError, match="seeds"):
            run.parse_seeds(bad)


def test_job_dir_naming(tmp_path):
    assert jobs.job_dir(tmp_path, "hybrid_pos_id2", 3) == str(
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
    cells = {c["cell"]: c for c in report_lib.aggregate(rs)}
    c = cells["baseline_pos_vel_id2"]
    assert c["n_seeds"] == 2 and c["p_line"] == pytest.approx(0.95)
    assert c["p_line_std"] == pytest.approx(0.0707, abs=1e-3)
    assert c["v_bell"] == pytest.approx(0.8) and c["v_bell_n_valid"] == 1
    assert cells["baseline_pos_id2"]["p_line_std"] is None  # one seed: no spread
    assert math.isnan(cells["baseline_pos_id2"]["v_bell"])  # null = invalid


def test_report_judges_the_claims_on_learned_agents_only(tmp_path):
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
    path = report_lib.write_report(str(tmp_path), [good, bad], [])
    with open(path) as f:
        report = f.read()
    assert "left out: baseline_pos_id3 seed 0" in report
    judged = report.split("## The paper's claims")[1].split("\n## ")[0]
    # With the agent that never reached the target, P4 (p_line >= 0.9) would fail; without
    # it one agent is left, and one seed is never a result.
    assert "**P4 undecided** (1 cells, 1 agents)" in judged
    assert "min p_line 0.95 over 1 cells" in judged and "one seed per cell" in judged
    assert "**R4 holds**" in judged  # a counting claim: the one pos agent's v_bell is invalid
    assert "On the paper's Table I: **fails**" in judged  # R1, P1 and P3 contradict its text


def test_report_reads_fitts_law_on_the_time_to_reach_the_target():
    # A pos_vel_acc group whose movement time falls over ID while the hand reaches the disc
    # later at every ID (stopping inside a wide disc takes longer): R_F flips sign.
    mt, reach = (0.46, 0.47, 0.40, 0.41), (0.30, 0.33, 0.34, 0.36)
    results = [
        _result(
            f"baseline_pos_vel_acc_id{i}",
            seed,
            p_line=0.95,
            v_bell=0.85,
            u_triphasic=1,
            movement_time=m + 0.01 * seed,
            reach_time=r + 0.01 * seed,
            success_rate=1.0,
        )
        for i, m, r in zip((2, 3, 4, 5), mt, reach)
        for seed in range(3)
    ]
    lines = "\n".join(report_lib.reach_time_section(results)).split("\n")
    (row,) = [x for x in lines if x.startswith("| baseline")]
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[:4] == [
        "baseline",
        "pos_vel_acc",
        "0.47 / 0.48 / 0.41 / 0.42",
        "0.31 / 0.34 / 0.35 / 0.37",
    ]
    assert float(cells[4]) == pytest.approx(np.corrcoef((2, 3, 4, 5), mt)[0, 1], abs=1e-3)
    assert float(cells[5]) == pytest.approx(np.corrcoef((2, 3, 4, 5), reach)[0, 1], abs=1e-3)
    assert float(cells[4]) < 0 < float(cells[5])
    # F4 (R_F > 0.9 in every group) fails on movement time and holds on reach time.
    (claims,) = [x for x in lines if x.startswith("Claims judged")]
    assert "F4 (fails on movement time, holds on reach time)" in claims
    # Agents evaluated before reach_time existed are left out; none at all: no section.
    old = [
        dict(r, metrics={k: v for k, v in r["metrics"].items() if k != "reach_time"})
        for r in results
    ]
    assert report_lib.reach_time_section(old) == []


def test_report_reads_table_one_with_sampled_actions_and_the_settling_of_each_job(tmp_path):
    from analysis.drift import write_drift

    results = []
    for seed, (det_u, sam_u) in enumerate(((0, 1), (0, 1), (1, 1))):
        r = _result(
            "baseline_pos_vel_id2",
            seed,
            p_line=0.95,
            v_bell=0.85,
            u_triphasic=det_u,
            movement_time=0.30,
            success_rate=1.0,
        )
        results.append(r)
        rows = [
            dict(
                step=1_400_000 + after,
                steps_after_convergence=after,
                action=action,
                success_rate=1.0,
                p_line=0.95 if action == "deterministic" else 0.97,
                v_bell=0.85,
                u_triphasic=det_u if action == "deterministic" else sam_u,
                movement_time=0.30 if action == "deterministic" else 0.34 + 0.001 * seed,
                movement_time_std=0.0 if action == "deterministic" else 0.02,
            )
            for after in (800_000, 1_600_000)
            for action in ("deterministic", "sampled")
        ]
        if seed == 2:  # this job's pattern flips between the last two points
            rows[0]["u_triphasic"] = 0
        workdir = os.path.join(tmp_path, r["cell"], f"seed_{seed}")
        os.makedirs(workdir)
        write_drift(workdir, rows)
    path = report_lib.write_report(str(tmp_path), results, [])
    with open(path) as f:
        report = f.read()
    sampled = report.split("## Table I with sampled actions")[1].split("\n## ")[0]
    assert "The same 3 agent(s)" in sampled
    assert "| baseline_pos_vel_id2 | 3 | 0.97±0.00" in sampled  # sampled p_line, not 0.95
    assert "| 0.020 |" in sampled  # the agents' own movement-time spread
    settled = report.split("## Did the movement settle?")[1].split("\n## ")[0]
    assert "2 of 3 job(s) settled; still moving: baseline_pos_vel_id2 seed 2 (u_triphasic)" in (
        settled
    )


def test_claims_read_at_the_previous_drift_point_name_the_verdicts_that_depend_on_the_stop(
    tmp_path,
):
    from analysis.drift import write_drift

    results = []
    for seed in range(3):
        results.append(_result("baseline_pos_id2", seed, p_line=0.95, movement_time=0.3))
        rows = [
            dict(
                step=1_400_000 + after,
                steps_after_convergence=after,
                action="deterministic",
                success_rate=1.0,
                p_line=p_line,
                v_bell=float("nan"),
                u_triphasic=0,
                movement_time=0.3,
            )
            for after, p_line in ((800_000, 0.85), (1_600_000, 0.95))
        ]
        workdir = os.path.join(tmp_path, "baseline_pos_id2", f"seed_{seed}")
        os.makedirs(workdir)
        write_drift(workdir, rows)
    (line,) = [x for x in report_lib.earlier_stop_section(str(tmp_path), results) if x]
    # p_line 0.95 at the stop holds P4 (>= 0.9 everywhere); 0.85 at +0.8M fails it.
    assert "same 3 agent(s) read at their previous drift point (+0.8M" in line
    assert "P4 (holds at the stop, fails earlier)" in line
    assert report_lib.earlier_stop_section(str(tmp_path / "none"), results) == []


@pytest.mark.slow
def test_the_report_names_the_settings_of_its_study_directory(tmp_path):
    settings = dict(preset="protocol", overrides=["eval_episodes=50"], rollouts=500, runs=[])
    files.write_json_atomic(os.path.join(tmp_path, layout.SETTINGS_FILE), settings)
    with open(run.report_of(str(tmp_path), log=lambda message: None)) as f:
        report = f.read()
    assert "preset `protocol`, overrides `['eval_episodes=50']`, 500 evaluation rollouts" in report


# ----------------------------------------------------------------------------- convergence, report
def _agent(cell, seed, converged=True, success=1.0, **m):
    r = _result(cell, seed, success_rate=success, **m)
    r.update(
        preset="study",
        steps=900_000 if converged else 4_000_000,
        total_steps=4_000_000,
        converged=converged,
        converged_step=800_000 if converged else None,
        stopped_early=converged,
        final_target_success=success,
        cpu_s=600.0 if converged else 2400.0,
    )
    return r


def test_aggregate_counts_converged_seeds_with_spread():
    rs = [
        _agent("hybrid_pos_vel_id3", 0, p_line=0.9, movement_time=0.5),
        _agent("hybrid_pos_vel_id3", 1, p_line=0.8, movement_time=0.7),
        _agent("hybrid_pos_vel_id3", 2, converged=False, p_line=0.1, movement_time=2.9),
        _agent("hybrid_pos_vel_id4", 0, success=0.2, p_line=0.3),  # did not learn
        _result("hybrid_pos_vel_id5", 0, p_line=0.7, success_rate=0.9),  # predates the flag
    ]
    cells = {c["cell"]: c for c in report_lib.aggregate(rs)}
    c = cells["hybrid_pos_vel_id3"]
    assert (c["n_seeds"], c["n_converged"]) == (3, 2)
    assert c["p_line"] == pytest.approx(0.85) and c["movement_time"] == pytest.approx(0.6)
    assert (c["p_line_min"], c["p_line_max"]) == (0.8, 0.9)
    assert c["p_line_std"] == pytest.approx(0.0707, abs=1e-3)
    assert cells["hybrid_pos_vel_id4"]["n_converged"] == 0
    assert cells["hybrid_pos_vel_id4"]["p_line"] == pytest.approx(0.3)  # shown as n/c
    assert cells["hybrid_pos_vel_id5"]["n_converged"] == 1


@pytest.mark.slow
def test_report_marks_not_converged_cells_budgets_and_spread(tmp_path):
    rs = []
    for k in (2, 3, 4, 5):
        rs.append(
            _agent(
                f"baseline_pos_vel_id{k}",
                0,
                converged=k != 2,
                p_line=0.84,
                v_bell=0.9,
                v_bell_margin=0.012,
                u_triphasic=1,
                movement_time=0.2 + 0.1 * k,
            )
        )
    rs.append(_agent("baseline_pos_vel_id3", 1, p_line=0.94, v_bell=0.8, movement_time=0.5))
    report = open(report_lib.write_report(str(tmp_path), rs, [])).read()
    # Agents of a preset other than the paper's: the report says they are not its learner.
    assert "Only the `paper` preset is the paper's learner" in report.split("## Table I")[0]
    for r in rs:
        r["preset"] = "paper"
    paper_only = open(report_lib.write_report(str(tmp_path), rs, [])).read()
    assert "Only the `paper` preset" not in paper_only
    table_i = report.split("## Table I")[1].split("## Seed spread")[0]
    assert max(len(line) for line in table_i.splitlines() if line.startswith("|")) < 120
    row = next(line for line in table_i.splitlines() if line.startswith("| pos_vel     | p_line"))
    cells = [c.strip() for c in row.split("|")[3:7]]
    assert cells[0].startswith("n/c (") and cells[1].startswith("0.89 (")
    assert cells[2].startswith("0.84 (")
    assert "did not converge" in report and "baseline_pos_vel_id2 seed 0" in report
    spread = report.split("## Seed spread per cell")[1].split("## ")[0]
    # Two seeds: sd 0.071, t(0.975, 1) = 12.71, so the mean's 95 % interval is ±0.64.
    assert "| baseline_pos_vel_id3 | 2/2 | 0.89±0.07 [0.84, 0.94] CI ±0.64 |" in spread
    assert "| baseline_pos_vel_id2 | 0/1 |" in spread
    agents = report.split("## Agents")[1].split("## ")[0]
    assert "study, 4,000,000/4,000,000 steps, **not converged**" in agents
    assert "study, 900,000/4,000,000 steps, converged at 800,000 (stopped early)" in agents
    # the study-level Fitts figure over the three converged IDs
    assert (tmp_path / "figures" / "fitts_baseline_pos_vel.png").exists()
    assert "R_F for baseline, pos_vel over IDs [3, 4, 5] only (not converged: IDs [2])." in report
    compute = report.split("## Compute per cell")[1].split("\n## ")[0]
    assert "| baseline_pos_vel_id3 | 2 | 20.0 |" in compute  # 2 x 600 CPU-s
    assert "| 800,000 |" in compute
    # 5 jobs, 4 x 600 + 2400 CPU-s: 1.33 core-hours, 16 CPU-min per job, 144 jobs 38 h; their
    # summaries predate cpu_kind, so they form one group of an unrecorded kind.
    assert "Measured: 1.3 core-hours of training for 5 job(s)" in compute
    assert "- CPU kind not recorded: 5 job(s), 1.3 core-hours, 16.0 CPU-min per job" in compute
    assert "the full study (144 jobs) is 38 core-hours: 19 h on 2 cores" in compute


def test_cost_is_extrapolated_per_cpu_kind():
    """Jobs of two CPU kinds: each kind gets its own mean and extrapolation, not a blend."""
    rs = [
        dict(cpu_s=1800.0, cpu_kind="Fast CPU (family 26 model 2)"),
        dict(cpu_s=600.0, cpu_kind="Fast CPU (family 26 model 2)"),
        dict(cpu_s=3600.0 * 1.5, cpu_kind="Slow CPU (family 23 model 1)"),
        dict(cpu_s=None, cpu_kind="Slow CPU (family 23 model 1)"),  # no cost: not counted
        dict(cpu_s=120.0),
    ]
    groups = report_lib.cost_by_cpu_kind(rs)
    assert list(groups) == [
        "Fast CPU (family 26 model 2)",
        "Slow CPU (family 23 model 1)",
        report_lib.CPU_KIND_UNRECORDED,
    ]
    assert groups["Slow CPU (family 23 model 1)"] == [5400.0]
    text = "\n".join(report_lib.cost_paragraphs(rs, cells=range(4), seeds=2))
    assert "Measured: 2.2 core-hours of training for 4 job(s)" in text
    # Fast: mean 20 CPU-min, 8 jobs -> 2.7 core-hours, 1 h on 2 cores; slowest 0.5 h.
    assert "- Fast CPU (family 26 model 2): 2 job(s), 0.7 core-hours, 20.0 CPU-min per job" in text
    assert "(range 10.0-30.0). At that mean the full study (8 jobs) is 3 core-hours" in text
    # Slow: 90 CPU-min per job, 8 jobs -> 12 core-hours, 6 h on 2 cores, 0.8 h on 16.
    assert "full study (8 jobs) is 12 core-hours: 6 h on 2 cores, 0.8 h on 16 cores" in text
    assert "core per job about the slowest job (1.5 h here)" in text
    assert report_lib.cost_paragraphs([dict(cpu_s=None)]) == []


def _fake_job(
    root, cell, steps, total=1000, age=5.0, phase="training", rate=50.0, log=(), overrides=()
):
    """A job directory as a running (or stopped) job leaves it; `log` rows are (step,
    eval_success, target_success) or (..., converged)."""
    from agents import workdir as workdir_lib

    workdir = jobs.job_dir(root, cell, 0)
    os.makedirs(workdir)
    overrides = [f"total_steps={total}", *overrides]
    workdir_lib.resolve_run(workdir, env=cell, seed=0, preset="tiny", overrides=overrides)
    if log:
        with open(os.path.join(workdir, "log.csv"), "w") as f:
            f.write("step,eval_success,target_success,converged\n")
            f.writelines(",".join(map(str, (list(r) + [0])[:4])) + "\n" for r in log)
    if phase is not None:
        files.write_json_atomic(
            os.path.join(workdir, jobs.PROGRESS_FILE),
            dict(
                phase=phase,
                steps=steps,
                total_steps=total,
                steps_per_s=rate,
                updated=time.time() - age,
            ),
        )
    return workdir


def test_progress_reads_a_log_whose_last_line_a_kill_cut(tmp_path):
    workdir = _fake_job(tmp_path, "baseline_pos_id2", 600, log=[(500, 0.45, 0.6)])
    with open(os.path.join(workdir, "log.csv"), "a") as f:
        f.write("600,0.9")  # a row cut mid-append: no newline, too few fields
    p = status.job_progress(workdir)
    assert p["eval_success"] == 0.45  # the last complete row, not the cut one


def test_eta_of_a_run_that_stops_after_convergence(tmp_path):
    # Not converged yet: the time to the budget is only an upper bound, and says so.
    stop = ["stop_after_converged=200"]
    waiting = _fake_job(tmp_path, "baseline_pos_id2", 600, log=[(500, 0.9, 1.0)], overrides=stop)
    p = status.job_progress(waiting)
    assert p["eta_is_bound"] and p["eta_s"] == pytest.approx(8.0)
    assert status.progress_line("j", p).endswith(
        "ETA <= 0m08s (to the budget; a run stops soon after it converges)"
    )
    assert "<= 0m08s" in status.format_status(status.study_status(tmp_path))
    # Converged at step 400: it stops at 400 + 200, i.e. in (600 - 550) / 50 s.
    converged = _fake_job(
        tmp_path,
        "baseline_pos_id3",
        550,
        log=[(300, 1.0, 1.0, 0), (400, 1.0, 1.0, 1), (500, 1.0, 1.0, 1)],
        overrides=stop,
    )
    p = status.job_progress(converged)
    assert not p["eta_is_bound"] and p["eta_s"] == pytest.approx(1.0)
    assert status.progress_line("j", p).endswith("ETA 0m01s")


def test_progress_of_a_job_in_its_warm_up_names_no_greedy_score(tmp_path):
    # Warm-up rows carry no evaluation (agents.training): empty, not a NaN score.
    warm = _fake_job(tmp_path, "baseline_pos_id2", 600, log=[(500, "", "")])
    p = status.job_progress(warm)
    assert p["eval_success"] is None and p["target_success"] is None
    assert "greedy" not in status.progress_line("j", p)
    text = status.format_status(status.study_status(tmp_path))
    assert "nan" not in text.lower()


def test_job_progress_status_view_and_progress_lines(tmp_path, capsys):
    running = _fake_job(tmp_path, "baseline_pos_id2", 600, log=[(500, 0.45, 0.6)])
    _fake_job(tmp_path, "baseline_pos_id3", 300, age=3600.0)  # its process is gone
    _fake_job(tmp_path, "baseline_pos_id4", None, phase="evaluating")
    failed = _fake_job(tmp_path, "baseline_pos_id5", None, phase=None)
    finished = _fake_job(tmp_path, "hybrid_pos_id2", 1000, phase=None)
    files.write_json_atomic(
        os.path.join(finished, "summary.json"),
        dict(
            env="hybrid_pos_id2",
            seed=0,
            steps=400,
            converged=True,
            converged_step=300,
            stopped_early=True,
        ),
    )
    os.makedirs(os.path.join(finished, "evaluation"))
    files.write_json_atomic(
        os.path.join(finished, "evaluation", "metrics.json"),
        dict(success_rate=1.0, policy_steps=400),
    )
    assert jobs.is_finished(finished)  # stopped early after convergence: finished
    files.write_json_atomic(
        tmp_path / "failures.json",
        [dict(cell="baseline_pos_id5", seed=0, attempts=3, error="Trace\nRuntimeError: boom")],
    )

    p = status.job_progress(running)
    assert (p["state"], p["steps"], p["total_steps"]) == ("training", 600, 1000)
    assert p["eta_s"] == pytest.approx(8.0) and p["eval_success"] == 0.45
    line = status.progress_line("baseline_pos_id2/seed_0", p)
    assert line == (
        "baseline_pos_id2/seed_0: training, step 600/1,000 (60 %), greedy success 0.45 "
        "(target 0.60) at step 500, 50 steps/s, ETA 0m08s"
    )
    states = {(r["cell"], r["state"], r["note"]) for r in status.study_status(tmp_path)}
    assert states == {
        ("baseline_pos_id2", "training", ""),
        ("baseline_pos_id3", "interrupted", ""),
        ("baseline_pos_id4", "evaluating", ""),
        ("baseline_pos_id5", "failed", "RuntimeError: boom"),
        ("hybrid_pos_id2", "finished", "success 1.00, converged at step 300"),
    }
    text = status.format_status(status.study_status(tmp_path))
    assert max(len(line) for line in text.splitlines()) < 120
    assert text.splitlines()[-1] == (
        "5 job(s): 1 evaluating, 1 failed, 1 finished, 1 interrupted, 1 training"
    )

    reporter = status.ProgressReporter(0.05)
    reporter.add(jobs.Job("baseline_pos_id2", 0, running, "tiny"))
    time.sleep(0.3)
    reporter.stop()
    out = capsys.readouterr().out
    assert "progress baseline_pos_id2/seed_0: training, step 600/1,000 (60 %)" in out


def test_progress_writer_rate_limits_and_counts_steps(tmp_path):
    class Trainer:
        steps = 100
        config = type("C", (), {"total_steps": 1000})

    hook = jobs.progress_writer(str(tmp_path), every=3600)
    trainer = Trainer()
    hook(trainer)  # the first call writes
    first = json.load(open(tmp_path / jobs.PROGRESS_FILE))
    assert (first["steps"], first["total_steps"], first["steps_per_s"]) == (100, 1000, None)
    trainer.steps = 200
    hook(trainer)  # within the hour: no write
    assert json.load(open(tmp_path / jobs.PROGRESS_FILE))["steps"] == 100
    hook = jobs.progress_writer(str(tmp_path), every=0)
    hook(trainer)
    trainer.steps = 300
    hook(trainer)
    second = json.load(open(tmp_path / jobs.PROGRESS_FILE))
    assert second["steps"] == 300 and second["steps_per_s"] > 0


@pytest.mark.slow
def test_status_cli_prints_the_jobs(tmp_path):
    _fake_job(tmp_path, "baseline_pos_id2", 600, log=[(500, 0.45, 0.6)])
    out = subprocess.run(
        [sys.executable, "-m", "study", f"--study_dir={tmp_path}", "--status"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "baseline_pos_id2/seed_0  training  600/1,000" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "1 job(s): 1 training"


# ----------------------------------------------------------------------------- resume, faults
class _Killed(Exception):
    pass


@pytest.mark.slow
def test_resume_skip_retry_and_failure_report(tmp_path):
    from agents.training import train

    done, bad = "baseline_pos_id2", "baseline_pos_vel_id2"
    workdir = jobs.job_dir(tmp_path, done, 0)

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

    out = run.run_study(
        tmp_path, [done, bad], concurrency=2, retries=1, inject_failures={bad: 99}, **RUN
    )
    # the interrupted job resumed from its checkpoint, not from zero
    job = json.load(open(os.path.join(workdir, "job.json")))
    assert job["resumed_from_step"] == 500 and job["steps"] == 1000
    assert job["resumes"] == 1 and job["resumes_exact"] is True  # the same run as if never killed
    with open(os.path.join(workdir, "log.csv")) as f:
        assert [int(float(r["step"])) for r in csv.DictReader(f)] == [500, 1000]
    # the failing job was retried, then recorded; the other one finished
    assert [(f["cell"], f["attempts"]) for f in out["failures"]] == [(bad, 2)]
    assert "InjectedFailure" in out["failures"][0]["error"]
    assert json.load(open(tmp_path / "failures.json")) == out["failures"]
    assert [r["cell"] for r in out["results"]] == [done]
    report = (tmp_path / "report.md").read_text()
    assert "InjectedFailure" in report and "did not converge or did not learn" in report
    assert "## The paper's claims" in report and "25 not run" in report  # none learned
    assert "Compute per cell" in report
    assert "act with the deterministic action(s) mean (mean: the Gaussian mean" in report
    with open(tmp_path / "results.csv") as f:
        rows = {r["cell"]: r for r in csv.DictReader(f)}
    assert rows[done]["status"] == "ok" and rows[bad]["status"] == "failed"
    assert (rows[done]["resumes"], rows[done]["resumes_exact"]) == ("1", "True")
    assert (tmp_path / "report.csv").exists()

    # rerun: the finished job is skipped (not retrained), a transient failure is retried away
    summary = os.path.join(workdir, "summary.json")
    mtime = os.stat(summary).st_mtime_ns
    out = run.run_study(
        tmp_path, [done, bad], concurrency=2, retries=1, inject_failures={bad: 1}, **RUN
    )
    assert out["skipped"] == [f"{done}/seed_0"] and out["ran"] == [f"{bad}/seed_0"]
    assert os.stat(summary).st_mtime_ns == mtime
    assert out["failures"] == [] and json.load(open(tmp_path / "failures.json")) == []
    assert sorted(r["cell"] for r in out["results"]) == sorted([done, bad])
    assert json.load(open(os.path.join(jobs.job_dir(tmp_path, bad, 0), "job.json")))["attempt"] == 1

    # the study directory keeps its settings
    with pytest.raises(ValueError, match="preset"):
        run.run_study(tmp_path, [done], **dict(RUN, preset="paper"))
    with pytest.raises(ValueError, match="overrides"):
        run.run_study(tmp_path, [done], **dict(RUN, overrides=[]))


def _steps_logged(workdir):
    with open(os.path.join(workdir, "log.csv")) as f:
        return [int(float(r["step"])) for r in csv.DictReader(f)]


@pytest.mark.slow
def test_extend_to_trains_unconverged_jobs_on_and_keeps_their_evaluation(tmp_path):
    from agents.training import train

    cell = "baseline_pos_id2"
    workdir = jobs.job_dir(tmp_path, cell, 0)
    run.run_study(tmp_path, [cell], **RUN)
    summary = json.load(open(os.path.join(workdir, "summary.json")))
    assert summary["steps"] == 1000 and not summary["converged"]  # DEP alone: not converged

    with pytest.raises(ValueError, match="extend_to must exceed the study's budget of 1000"):
        run.run_study(tmp_path, [cell], extend_to=1000, **RUN)

    out = run.run_study(tmp_path, [cell], extend_to=1500, **RUN)
    assert out["ran"] == [f"{cell}/seed_0"] and out["skipped"] == []
    assert _steps_logged(workdir) == [500, 1000, 1500]  # continued, no row twice
    config = json.load(open(os.path.join(workdir, "config.json")))
    assert config["config"]["total_steps"] == 1500
    assert json.load(open(os.path.join(workdir, "summary.json")))["steps"] == 1500
    assert jobs.evaluated_step(workdir) == 1500
    kept = os.path.join(workdir, "evaluation_step_1000", "metrics.json")
    assert json.load(open(kept))["policy_steps"] == 1000  # the replaced result is kept
    assert "evaluation_step_1000" in open(os.path.join(workdir, "job.log")).read()
    assert [r["steps"] for r in out["results"]] == [1500]
    assert json.load(open(tmp_path / "study.json"))["runs"][-1]["extend_to"] == 1500

    # a plain rerun keeps the larger budget: the job is finished, not refused or retrained
    out = run.run_study(tmp_path, [cell], **RUN)
    assert out["skipped"] == [f"{cell}/seed_0"] and out["failures"] == []

    # extended outside the study (agents.train): the stale evaluation does not count
    train(workdir, overrides=FAST + ["total_steps=2000"], progress=False)
    assert not jobs.is_finished(workdir)
    out = run.run_study(tmp_path, [cell], **RUN)
    assert out["ran"] == [f"{cell}/seed_0"] and jobs.evaluated_step(workdir) == 2000
    assert os.path.exists(os.path.join(workdir, "evaluation_step_1500", "metrics.json"))
    assert _steps_logged(workdir) == [500, 1000, 1500, 2000]


def test_extension_budget_only_for_jobs_that_have_not_converged(tmp_path):
    def job(name, converged=None, total=None):
        workdir = tmp_path / name
        workdir.mkdir()
        if total is not None:
            files.write_json_atomic(workdir / "config.json", dict(config=dict(total_steps=total)))
        if converged is not None:
            files.write_json_atomic(workdir / "summary.json", dict(converged=converged))
        return str(workdir)

    assert jobs.extension_budget(job("converged", True, 1000), 5000) is None
    assert jobs.extension_budget(job("failed", False, 1000), 5000) == 5000
    assert jobs.extension_budget(job("interrupted", None, 1000), 5000) == 5000
    assert jobs.extension_budget(job("not_started"), 5000) == 5000
    assert jobs.extension_budget(job("budget_enough", False, 5000), 5000) is None
    assert jobs.extension_budget(job("off", False, 1000), None) is None


# ----------------------------------------------------------------------------- Ray
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # ray.init's fork+exec
@pytest.mark.slow
def test_ray_backend_runs_two_cells(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    # The backend's own local cluster runs its workers at normal priority; this test starts
    # the cluster itself, so it does the same (at Ray's nice 15 the jobs wait for any other
    # test process on the machine).
    monkeypatch.setenv("RAY_worker_niceness", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        cells = ["baseline_pos_id2", "execution_noise_pos_id2"]
        out = run.run_study(tmp_path, cells, backend="ray", ray_num_cpus=1, retries=0, **RUN)
    finally:
        ray.shutdown()
    assert out["failures"] == []
    assert [r["cell"] for r in out["results"]] == cells
    for cell in cells:
        assert jobs.is_finished(jobs.job_dir(tmp_path, cell, 0))
    assert os.path.exists(out["report"])


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
@pytest.mark.slow
def test_the_ray_backends_own_cluster_runs_jobs_at_the_drivers_priority(monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("RAY_worker_niceness", "15")  # so that teardown restores the original
    monkeypatch.delenv("RAY_worker_niceness")
    backend = backends.RayBackend(None, 1)
    try:
        niceness = ray.get(ray.remote(lambda: os.nice(0)).remote())
    finally:
        backend.close()
    assert niceness == os.nice(0)


# ----------------------------------------------------------------------------- driver kills

DRIVER_CELL = "baseline_pos_id2"


def test_watch_driver_notices_a_dead_driver_including_a_zombie():
    sleeper = subprocess.Popen(["sleep", "60"])
    fired = threading.Event()
    try:
        backends.watch_driver(
            (socket.gethostname(), sleeper.pid), interval=0.05, on_death=fired.set
        )
        assert not fired.wait(0.3)
        sleeper.kill()  # not reaped yet: a zombie until wait()
        assert fired.wait(5)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert backends.watch_driver(("another-host", 1), on_death=fired.set) is None


def test_job_thread_env_keeps_user_settings():
    assert backends.job_thread_env({}) == backends.JOB_THREAD_ENV
    env = backends.job_thread_env({"OMP_NUM_THREADS": "4", "XLA_FLAGS": "--xla_dump_to=xla_dump"})
    assert "OMP_NUM_THREADS" not in env
    assert env["XLA_FLAGS"].startswith("--xla_dump_to=xla_dump ")
    assert "--xla_cpu_multi_thread_eigen=false" in env["XLA_FLAGS"]
    assert "XLA_FLAGS" not in backends.job_thread_env(
        {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"}
    )


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
@pytest.mark.slow
def test_killed_study_driver_leaves_no_job_process(tmp_path, how):
    """SIGKILL or SIGTERM of the study driver ends its job process, which stops by a checkpoint
    of the step it reached and frees its workdir."""
    study_dir = str(tmp_path / "study")
    workdir = os.path.join(study_dir, DRIVER_CELL, "seed_0")
    cmd = [
        sys.executable,
        "-m",
        "study",
        f"--cells={DRIVER_CELL}",
        "--seeds=1",
        "--preset=tiny",
        "--set=total_steps=1000000",
        "--set=eval_every=1000000",
        "--set=checkpoint_every=1000000",
        "--set=mpo.steps_before_batches=100000000",  # DEP only: no jit compile
        "--rollouts=2",
        "--novideo",
        "--concurrency=1",
        "--retries=0",
        f"--study_dir={study_dir}",
    ]
    env = {k: v for k, v in os.environ.items() if k not in backends.JOB_THREAD_ENV}
    driver_out = tmp_path / "driver.out"
    with open(driver_out, "w") as out:
        driver = subprocess.Popen(cmd, stdout=out, stderr=subprocess.PIPE, env=env)
    job_pid = None
    try:
        _wait_for(
            lambda: os.path.exists(os.path.join(workdir, "config.json")), 300, "the job to train"
        )
        job_pid = files.read_lock_holder(workdir)
        assert job_pid is not None and job_pid != driver.pid and backends._pid_alive(job_pid)
        with open(f"/proc/{job_pid}/environ", "rb") as f:  # one single-threaded job per core
            job_env = dict(item.split(b"=", 1) for item in f.read().split(b"\0") if b"=" in item)
        assert job_env[b"OMP_NUM_THREADS"] == b"1"
        assert b"--xla_cpu_multi_thread_eigen=false" in job_env[b"XLA_FLAGS"]
        time.sleep(1)
        driver.send_signal(how)
        driver.wait(timeout=180)
        _wait_for(lambda: not backends._pid_alive(job_pid), 180, f"job process {job_pid} to end")
    finally:
        _reap(driver, job_pid)
    # The job stopped cleanly, by a checkpoint of the step it reached ...
    _, meta = ckpt.load(ckpt.latest(os.path.join(workdir, "checkpoints")))
    assert meta["steps"] > 0
    # ... and nothing holds its workdir: a rerun can resume it.
    with files.WorkdirLock(workdir):
        pass
    if how == signal.SIGTERM:
        # The driver says so in one line, without a traceback, and exits as stopped by SIGTERM.
        err = driver.stderr.read().decode()
        assert "interrupted: stopping running jobs" in driver_out.read_text()
        assert "Traceback" not in err, err[-2000:]
        assert driver.returncode == 128 + signal.SIGTERM


def test_the_agents_table_gives_each_triphasic_pairs_third_phase():
    m = dict(u_triphasic_third_phase={"S": None, "B": 0.1616, "E": 0.0303})
    assert report_lib.third_phases(m) == " [B 16 %, E 3 %]"
    assert report_lib.third_phases(dict(u_triphasic_third_phase={"E": None})) == ""
    assert report_lib.third_phases({}) == ""  # evaluated before the reading existed


@pytest.mark.slow
def test_the_report_links_only_the_figures_its_folder_holds(tmp_path):
    shipped, local = (
        dict(
            _result(cell, 0, p_line=0.95, u_triphasic=0, movement_time=0.3, success_rate=1.0),
            figures=["evaluation/hand_paths.png"],
        )
        for cell in ("baseline_pos_id2", "baseline_pos_id3")
    )
    os.makedirs(tmp_path / "baseline_pos_id3" / "seed_0" / "evaluation")
    (tmp_path / "baseline_pos_id3" / "seed_0" / "evaluation" / "hand_paths.png").write_bytes(b"")
    with open(report_lib.write_report(str(tmp_path), [shipped, local], [])) as f:
        report = f.read()
    assert "(baseline_pos_id3/seed_0/evaluation/hand_paths.png)" in report
    assert "(baseline_pos_id2/seed_0/evaluation/hand_paths.png)" not in report  # not shipped
