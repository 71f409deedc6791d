"""The convergence criterion, stopping after convergence, and extending a finished run."""

import csv
import importlib.util
import json
import math
import os

import pytest

from agents import training
from agents import workdir as workdir_lib
from agents.config import TrainConfig

ENV = "baseline_pos_id2"


def _row(step, eval_success, target_success):
    return dict(step=str(step), eval_success=str(eval_success), target_success=str(target_success))


def _rows(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return list(csv.DictReader(f))


def test_convergence_needs_both_successes_at_consecutive_evaluations():
    rows = [
        _row(100, 0.95, 0.2),  # random targets met, the evaluation target not
        _row(200, 1.0, 1.0),
        _row(300, 0.9, 1.0),  # breaks the streak
        _row(400, 0.95, 0.95),
        _row(500, 1.0, 1.0),  # second in a row: converged here
        _row(600, 1.0, 1.0),
    ]
    assert workdir_lib.convergence(rows)["step"] == "500"
    assert workdir_lib.convergence(rows, consecutive=1)["step"] == "200"
    assert workdir_lib.convergence(rows, consecutive=3)["step"] == "600"
    assert workdir_lib.convergence(rows, success=1.0)["step"] == "600"
    assert workdir_lib.convergence(rows[:4]) is None


def _benchmark(name, folder="benchmarks"):
    path = os.path.join(os.path.dirname(os.path.dirname(__file__)), folder, name + ".py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _job(cell, finished, converged, cpu_min=None):
    return dict(
        cell=cell, finished=finished, converged=converged, converged_cpu_s=(cpu_min or 0) * 60
    )


def test_cell_medians_count_unconverged_seeds_as_never():
    rows = [
        _job("a", True, True, 63.0),
        _job("a", True, True, 84.0),
        _job("a", True, False),  # budget spent: never
        _job("b", True, True, 75.0),
        _job("b", True, False),
        _job("c", False, True, 40.0),  # converged, still running its margin: counts
        _job("c", False, False),  # running, not converged: not counted yet
        _job("d", False, False),
    ]
    medians = _benchmark("convergence").cell_medians(rows)
    assert list(medians) == ["a", "b", "c", "d"]
    assert medians["a"] == (3, 2, 0, 84.0)
    assert medians["b"][:3] == (2, 1, 0) and math.isinf(medians["b"][3])
    assert medians["c"] == (1, 1, 1, 40.0)
    assert medians["d"][:3] == (0, 0, 1) and math.isnan(medians["d"][3])


def test_convergence_treats_missing_values_as_not_met():
    rows = [
        _row(100, 1.0, 1.0),
        dict(step="200", eval_success="1.0", target_success=""),
        _row(300, 1.0, 1.0),
    ]
    assert workdir_lib.convergence(rows) is None
    assert workdir_lib.convergence([_row(1, 1.0, 1.0), _row(2, 1.0, 1.0)])["step"] == "2"


def test_config_rejects_bad_convergence_settings():
    for bad in (
        dict(converge_success=0.0),
        dict(converge_success=1.5),
        dict(converge_consecutive=0),
        dict(stop_after_converged=-1),
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TrainConfig(**bad)


def test_training_finished_by_budget_or_early_stop():
    config = TrainConfig(total_steps=1000)
    assert not workdir_lib.training_finished(None, config)
    assert not workdir_lib.training_finished(dict(steps=500), config)
    assert workdir_lib.training_finished(dict(steps=1000), config)
    assert workdir_lib.training_finished(dict(steps=500, stopped_early=True), config)


@pytest.mark.slow
def test_run_logs_convergence_columns_and_summary(tmp_path):
    workdir = str(tmp_path / "run")
    summary = training.train(workdir, env=ENV, preset="tiny", progress=False)
    rows = _rows(workdir)
    for row in rows:
        assert 0.0 <= float(row["target_success"]) <= 1.0
        assert row["converged"] in ("0", "1")
        assert float(row["cpu_s"]) > 0
    # The tiny preset does not learn: the run records that it did not converge.
    assert summary["converged"] is False and summary["converged_step"] is None
    assert summary["final_target_success"] == float(rows[-1]["target_success"])


@pytest.mark.slow
def test_stop_after_convergence_ends_the_run_early(tmp_path, monkeypatch):
    # The tiny preset never converges, so the criterion is replaced by one that the first
    # evaluation meets: what is tested is the stopping mechanism, not the criterion.
    monkeypatch.setattr(
        workdir_lib, "convergence", lambda rows, success, consecutive: rows[0] if rows else None
    )
    workdir = str(tmp_path / "run")
    overrides = ["total_steps=3000", "stop_after_converged=500"]
    summary = training.train(workdir, env=ENV, preset="tiny", progress=False, overrides=overrides)
    assert summary["stopped_early"] is True and summary["converged_step"] == 500
    # Converged at the first evaluation (step 500): stops 500 steps later, well before 3000.
    assert summary["steps"] == 1000
    assert workdir_lib.training_finished(summary, workdir_lib.resolve_run(workdir)[4])


@pytest.mark.slow
def test_extending_a_finished_run_continues_steps_and_log(tmp_path):
    workdir = str(tmp_path / "run")
    first = training.train(workdir, env=ENV, preset="tiny", progress=False)
    assert first["steps"] == 1000
    extended = training.train(workdir, overrides=["total_steps=2000"], progress=False)
    assert extended["steps"] == 2000 and extended["total_steps"] == 2000
    assert extended["updates"] > first["updates"]
    steps = [int(r["step"]) for r in _rows(workdir)]
    assert steps == [500, 1000, 1500, 2000]  # continued, no duplicate rows
    with open(os.path.join(workdir, "config.json")) as f:
        saved = json.load(f)
    assert saved["config"]["total_steps"] == 2000
    # Resuming with --workdir alone now uses the extended budget and changes nothing.
    assert training.train(workdir, progress=False)["steps"] == 2000


@pytest.mark.slow
def test_extension_refuses_other_changes_and_shorter_budgets(tmp_path):
    workdir = str(tmp_path / "run")
    training.train(workdir, env=ENV, preset="tiny", progress=False, overrides=["total_steps=500"])
    for bad in (["num_envs=3"], ["total_steps=1000", "mpo.batch_size=16"], ["total_steps=200"]):
        with pytest.raises(ValueError, match="already holds a run with different settings"):
            training.train(workdir, overrides=bad, progress=False)
    assert [int(r["step"]) for r in _rows(workdir)] == [500]


def _write_log(workdir, rows):
    os.makedirs(workdir)
    with open(os.path.join(workdir, "log.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_compare_runs_reads_cpu_rate_and_convergence_per_run(tmp_path, capsys):
    compare = _benchmark("compare_runs", "tools")
    # Warm-up rows (cheap) then learning rows at 120 CPU-s per 100k steps.
    cpu = {1_000_000: 200.0, 1_100_000: 320.0, 1_200_000: 440.0, 1_300_000: 560.0}
    a = [
        dict(_row(s, 1.0 if s >= 1_200_000 else 0.5, 1.0), cpu_s=str(c), train_success="0.5")
        for s, c in cpu.items()
    ]
    b = [dict(_row(s, 0.5, 1.0), cpu_s=str(c), train_success="0.4") for s, c in cpu.items()]
    _write_log(str(tmp_path / "a"), a)
    _write_log(str(tmp_path / "b"), b)
    rows = compare.load(str(tmp_path / "a"))
    assert compare.cpu_per_100k(rows, 1_100_000) == pytest.approx(120.0)
    assert compare.cpu_per_100k(rows, 1_300_000) is None  # one learning row: no rate
    compare.main([str(tmp_path / "a"), str(tmp_path / "b")])
    out = capsys.readouterr().out
    assert "[0] converged at step 1300000, 9.3 CPU-min" in out
    assert "[1] not converged by step 1300000" in out
    with pytest.raises(SystemExit):
        compare.main([str(tmp_path / "a"), str(tmp_path / "b"), "--columns", "nope"])
    assert "valid: step" in capsys.readouterr().err
    # A converged run whose log has no CPU time still gets its convergence step.
    for r in a:
        r["cpu_s"] = ""
    _write_log(str(tmp_path / "a2"), a)
    compare.main([str(tmp_path / "a2"), str(tmp_path / "b")])
    out = capsys.readouterr().out
    assert "[0] converged at step 1300000, CPU time not logged; no learning rows" in out
