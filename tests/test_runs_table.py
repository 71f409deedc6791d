"""tools/runs_table.py: a run's row in the table of kept experiment runs."""

import importlib.util
import os

import pytest

from agents import training

_SPEC = importlib.util.spec_from_file_location(
    "runs_table", os.path.join(os.path.dirname(__file__), "..", "tools", "runs_table.py")
)
runs_table = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(runs_table)


@pytest.mark.slow
def test_a_run_row_states_its_settings_against_the_study_preset(tmp_path):
    workdir = str(tmp_path / "run")
    training.train(
        workdir,
        env="baseline_pos_id2",
        preset="study",
        progress=False,
        overrides=[
            "total_steps=300",
            "num_envs=2",
            "mpo.hindsight_fraction=0",
            "eval_every=300",
            "eval_episodes=2",
        ],
    )
    row = runs_table.describe(workdir, "hindsight_0/baseline_pos_id2", "test CPU", "2026-01-02")
    assert row["settings_vs_study"] == (
        "eval_episodes=2; eval_every=300; mpo.hindsight_fraction=0.0; num_envs=2; total_steps=300"
    )
    assert (row["cell"], row["seed"], row["steps"], row["finished"]) == (
        "baseline_pos_id2",
        0,
        300,
        True,
    )
    assert row["converged_step"] == ""  # not converged: an empty cell in the table
    table = str(tmp_path / "runs.csv")
    runs_table.add(row, table)
    runs_table.add(dict(row, cpu_kind="other CPU"), table)  # the same name replaces its row
    rows = runs_table.read_table(table)
    assert [(r["name"], r["cpu_kind"]) for r in rows] == [
        ("hindsight_0/baseline_pos_id2", "other CPU")
    ]
    assert list(rows[0]) == list(runs_table.COLUMNS)
