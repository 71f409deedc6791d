"""tools/keep_run.py: what a kept experiment run holds."""

import importlib.util
import json
import os

import pytest

from agents.policy import snapshot_path

_SPEC = importlib.util.spec_from_file_location(
    "keep_run", os.path.join(os.path.dirname(__file__), "..", "tools", "keep_run.py")
)
keep_run = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(keep_run)


def _write(path, text="x"):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)


def _run(root):
    workdir = str(root / "run")
    _write(os.path.join(workdir, "config.json"), json.dumps({"env": "baseline_pos_id2", "seed": 2}))
    for name in ("log.csv", "policy.npz"):
        _write(os.path.join(workdir, name))
    _write(os.path.join(workdir, "checkpoints", "step_1.npz"))  # never kept
    _write(os.path.join(workdir, "evaluation_policy_200", "metrics.json"))
    _write(os.path.join(workdir, "evaluation_policy_200_sampled", "profiles.npz"))
    _write(os.path.join(workdir, "evaluation", "metrics.json"))
    _write(os.path.join(workdir, "evaluation_executed_mean", "profiles.npz"))
    _write(os.path.join(workdir, "evaluation_executed_mean", "rollouts.npz"))  # never kept
    _write(os.path.join(workdir, "drift.csv"), "step,action\n200,deterministic\n200,sampled\n")
    for step in (100, 200):
        _write(snapshot_path(workdir, step))
    return workdir


def test_a_kept_run_holds_its_small_files_and_the_snapshots_its_drift_names(tmp_path, capsys):
    workdir = _run(tmp_path)
    keep_run.main([workdir, str(tmp_path / "kept")])
    target = tmp_path / "kept" / "baseline_pos_id2" / "seed_2"
    kept = sorted(
        os.path.relpath(os.path.join(d, f), target) for d, _, fs in os.walk(target) for f in fs
    )
    assert kept == sorted(
        [
            "config.json",
            "drift.csv",
            "log.csv",
            "policy.npz",
            os.path.join("evaluation_policy_200", "metrics.json"),
            os.path.join("evaluation_policy_200_sampled", "profiles.npz"),
            os.path.join("evaluation", "metrics.json"),
            os.path.join("evaluation_executed_mean", "profiles.npz"),
            os.path.relpath(snapshot_path(workdir, 200), workdir),  # not step 100's
        ]
    )
    assert len(capsys.readouterr().out.splitlines()) == len(kept)


def test_a_drift_point_without_its_snapshot_is_named(tmp_path):
    workdir = _run(tmp_path)
    os.remove(snapshot_path(workdir, 200))
    with pytest.raises(SystemExit, match="step 200 but snapshots"):
        keep_run.main([workdir, str(tmp_path / "kept")])


def test_a_folder_without_a_run_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no readable config.json"):
        keep_run.main([str(tmp_path), str(tmp_path / "kept")])
