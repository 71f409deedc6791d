"""A study's results folder: finished jobs published as they finish (and committed), a lost
study directory rebuilt from it, and finished jobs' disk.

Jobs use study tests' 'tiny' preset with no learner updates (seconds each)."""

import json
import os
import subprocess

import numpy as np
import pytest

from agents import load_policy
from study import jobs, results, run
from tests.test_study import RUN

CELL = "baseline_pos_id2"


def _git(cwd, *args):
    return subprocess.run(
        ["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True
    )


def _repo(tmp_path):
    """An empty git work tree with a committer."""
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    _git(repo, "config", "user.email", "study@example.org")
    _git(repo, "config", "user.name", "study")
    return repo


@pytest.mark.slow
def test_published_results_rebuild_a_lost_study_and_its_report(tmp_path):
    repo = _repo(tmp_path)
    results_dir, first = repo / "results", tmp_path / "first"
    out = run.run_study(first, [CELL], results_dir=results_dir, commit_results=True, **RUN)
    assert out["ran"] == [f"{CELL}/seed_0"]
    published = results_dir / CELL / "seed_0"
    for name in results.RESULT_FILES:
        if name != "drift.csv":  # made by analysis.drift, not by the study
            assert (published / name).is_file(), name
    assert (results_dir / "study.json").is_file() and (results_dir / "report.md").is_file()
    assert not (published / "checkpoints").exists()
    log = _git(repo, "log", "--format=%s").stdout.split("\n")
    assert log[:2] == ["results: report", f"results: {CELL} seed 0"]
    assert "results/report.md" in _git(repo, "show", "--name-only", "--format=", "HEAD").stdout
    committed = _git(repo, "show", "--name-only", "--format=", "HEAD~1").stdout.split()
    assert f"results/{CELL}/seed_0/policy.npz" in committed
    assert f"results/{CELL}/seed_0/evaluation/metrics.json" in committed
    # The published policy is the trained one, loadable from the results folder alone.
    trained, shipped = load_policy(jobs.job_dir(first, CELL, 0)), load_policy(published)
    obs = np.random.default_rng(0).normal(size=(3, shipped.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(trained(obs), shipped(obs))

    # The results folder's report from its files alone, nothing trained.
    # The same files give the same report, byte for byte, so re-running the study over a
    # finished results folder commits nothing new.
    table = (results_dir / "report.csv").read_text()
    report = (results_dir / "report.md").read_text()
    (results_dir / "report.md").unlink()
    assert run.report_of(str(results_dir), log=print) == str(results_dir / "report.md")
    assert (results_dir / "report.csv").read_text() == table
    assert (results_dir / "report.md").read_text() == report

    # A new machine: an empty study directory resumes from the results folder, and the job
    # counts as finished (not retrained); the report is the same.
    second = tmp_path / "second"
    again = run.run_study(second, [CELL], results_dir=results_dir, **RUN)
    assert again["ran"] == [] and again["skipped"] == [f"{CELL}/seed_0"]
    assert (second / "report.csv").read_text() == (first / "report.csv").read_text()
    assert [r["steps"] for r in again["results"]] == [r["steps"] for r in out["results"]]

    # One results folder, one protocol.
    with pytest.raises(ValueError, match="one results folder holds one protocol"):
        run.run_study(tmp_path / "third", [CELL], results_dir=results_dir, **dict(RUN, rollouts=6))


@pytest.mark.slow
def test_finished_jobs_drop_their_replay_by_default(tmp_path):
    workdir = jobs.job_dir(tmp_path / "study", CELL, 0)
    run.run_study(tmp_path / "study", [CELL], **dict(RUN, overrides=RUN["overrides"]))
    # Not converged (DEP alone): only the newest checkpoint stays, for --extend_to.
    assert sorted(os.listdir(os.path.join(workdir, "checkpoints"))) == ["LATEST", "step_1000"]
    kept = jobs.job_dir(tmp_path / "kept", CELL, 0)
    run.run_study(tmp_path / "kept", [CELL], keep_checkpoints=True, **RUN)
    assert {"step_500", "step_1000"} <= set(os.listdir(os.path.join(kept, "checkpoints")))
    # A converged job keeps no checkpoint at all; its policy and evaluation stay.
    summary = json.load(open(os.path.join(kept, "summary.json")))
    assert jobs.drop_checkpoints(kept, dict(summary, converged=True)) == ["checkpoints/"]
    assert not os.path.exists(os.path.join(kept, "checkpoints"))
    assert jobs.drop_checkpoints(kept, dict(summary, converged=True)) == []
    for name in ("policy.npz", "log.csv", os.path.join("evaluation", "metrics.json")):
        assert os.path.exists(os.path.join(kept, name))


def test_publish_and_restore_refuse_what_is_not_a_finished_job(tmp_path):
    with pytest.raises(results.ResultsError, match="not a finished, evaluated job"):
        results.publish(tmp_path, tmp_path / "results")
    (tmp_path / "results").mkdir()
    assert results.published_jobs(tmp_path / "results") == []
    with pytest.raises(ValueError, match="commit_results needs results_dir"):
        run.run_study(tmp_path / "s", [CELL], commit_results=True, **RUN)
    with pytest.raises(ValueError, match="not inside a git work tree"):
        run.run_study(
            tmp_path / "s", [CELL], results_dir=tmp_path / "results", commit_results=True, **RUN
        )


def _repo_with_file(tmp_path):
    repo = _repo(tmp_path)
    path = repo / "summary.json"
    path.write_text("{}")
    return repo, path


def test_commit_waits_out_another_writers_index_lock(tmp_path, monkeypatch):
    # A second study driver committing at the same moment holds .git/index.lock briefly.
    import threading

    repo, path = _repo_with_file(tmp_path)
    lock = repo / ".git" / "index.lock"
    lock.write_text("")
    monkeypatch.setattr(results, "LOCK_WAITS_S", (0.2,) * 20)
    threading.Timer(0.5, lock.unlink).start()
    assert results.commit([str(path)], "results: one job")
    assert _git(repo, "log", "--format=%s").stdout.strip() == "results: one job"


def test_commit_reports_a_lock_that_is_never_released(tmp_path, monkeypatch):
    repo, path = _repo_with_file(tmp_path)
    (repo / ".git" / "index.lock").write_text("")
    monkeypatch.setattr(results, "LOCK_WAITS_S", (0.01, 0.01))
    with pytest.raises(results.ResultsError, match="index.lock"):
        results.commit([str(path)], "results: one job")


@pytest.mark.slow
def test_a_job_killed_before_its_drift_points_or_its_publication_completes_on_rerun(tmp_path):
    from agents.files import write_json_atomic
    from analysis import drift

    study, results_dir = tmp_path / "study", tmp_path / "results"
    setting = dict(RUN, overrides=RUN["overrides"] + ["snapshot_every=500"], drift=(0, 500))
    run.run_study(study, [CELL], results_dir=results_dir, **setting)
    workdir = jobs.job_dir(study, CELL, 0)
    assert results.unpublished(workdir, results_dir) == []
    # DEP alone does not converge; as if it had at step 500 and the job was killed after its
    # evaluation, before its drift points and its publication.
    summary_path = os.path.join(workdir, "summary.json")
    summary = json.load(open(summary_path))
    write_json_atomic(summary_path, dict(summary, converged=True, converged_step=500))
    assert jobs.is_finished(workdir) and jobs.drift_pending(workdir, (0, 500)) == [500, 1000]
    metrics = os.path.join(workdir, "evaluation", "metrics.json")
    evaluated = os.stat(metrics).st_mtime_ns

    out = run.run_study(study, [CELL], results_dir=results_dir, **setting)
    assert out["ran"] == [f"{CELL}/seed_0"]
    assert os.stat(metrics).st_mtime_ns == evaluated  # its evaluation is not repeated
    assert {(r["step"], r["action"]) for r in drift.read_drift(workdir)} == {
        (s, a) for s in ("500", "1000") for a in jobs.DRIFT_ACTIONS
    }
    assert jobs.drift_pending(workdir, (0, 500)) == []
    published = results_dir / CELL / "seed_0"
    assert (published / "drift.csv").read_bytes() == open(
        os.path.join(workdir, "drift.csv"), "rb"
    ).read()
    assert json.load(open(published / "summary.json"))["converged_step"] == 500

    # Killed between its drift points and its publication: the rerun publishes what the
    # results folder lacks, and keeps what it holds (here an amended summary).
    (published / "drift.csv").unlink()
    amended = dict(json.load(open(published / "summary.json")), note="amended")
    write_json_atomic(str(published / "summary.json"), amended)
    assert results.unpublished(workdir, results_dir) == ["drift.csv"]
    out = run.run_study(study, [CELL], results_dir=results_dir, **setting)
    assert out["ran"] == [] and out["skipped"] == [f"{CELL}/seed_0"]
    assert results.unpublished(workdir, results_dir) == []
    assert json.load(open(published / "summary.json")) == amended


@pytest.mark.slow
def test_a_job_another_driver_finished_meanwhile_is_restored_not_trained(
    tmp_path, monkeypatch, capsys
):
    # Two drivers share one results folder. The second computed its queue before the first
    # published the job (here: its start-up restore found nothing); when the job's turn comes
    # it is taken from the results folder instead of being trained a second time.
    results_dir = tmp_path / "results"
    first = run.run_study(tmp_path / "first", [CELL], results_dir=results_dir, **RUN)
    assert first["ran"] == [f"{CELL}/seed_0"]
    monkeypatch.setattr(results, "restore", lambda *a, **k: [])
    capsys.readouterr()
    second = run.run_study(tmp_path / "second", [CELL], results_dir=results_dir, **RUN)
    assert second["ran"] == [] and second["skipped"] == [f"{CELL}/seed_0"]
    assert f"skip {CELL}/seed_0: finished meanwhile" in capsys.readouterr().out
    workdir = tmp_path / "second" / CELL / "seed_0"
    assert not (workdir / "checkpoints").exists()
    assert (workdir / "policy.npz").read_bytes() == (
        results_dir / CELL / "seed_0" / "policy.npz"
    ).read_bytes()
    assert [r["steps"] for r in second["results"]] == [r["steps"] for r in first["results"]]
