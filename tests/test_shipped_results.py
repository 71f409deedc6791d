"""The study's shipped results (`results/`): every agent in it is a converged agent of the
one protocol, on target in its evaluation, with the files a user needs, in a folder that
stays small. Checked on what is committed, so a job published by mistake fails here."""

import os

import pytest

from agents import files
from study import layout
from study import results as results_lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "results")
MIN_SUCCESS = 0.95  # evaluation rollouts on the paper's target
MAX_BYTES_PER_JOB = 20 * 2**20 / 144  # ~20 MB for the full 48 x 3 study

JOBS = results_lib.published_jobs(RESULTS) if os.path.isdir(RESULTS) else []  # '<cell>/seed_<s>'


def _job(rel):
    workdir = os.path.join(RESULTS, rel)
    return (
        workdir,
        files.read_json(os.path.join(workdir, "config.json")),
        files.read_json(os.path.join(workdir, "summary.json")),
        files.read_json(os.path.join(workdir, "evaluation", "metrics.json")),
    )


def test_the_results_folder_holds_one_protocol():
    if not JOBS:
        pytest.skip("no shipped results in this checkout")
    settings = files.read_json(os.path.join(RESULTS, layout.SETTINGS_FILE))
    assert settings is not None, "results/ has jobs but no study settings file"
    for rel in JOBS:
        _, config, _, metrics = _job(rel)
        assert (config["preset"], config["overrides"]) == (
            settings["preset"],
            settings["overrides"],
        ), f"{rel} was trained under other settings than results/ holds"
        assert metrics["num_rollouts"] == settings["rollouts"], rel


@pytest.mark.parametrize("rel", JOBS or ["(none)"])
def test_every_shipped_agent_converged_and_reaches_the_target(rel):
    if not JOBS:
        pytest.skip("no shipped results in this checkout")
    workdir, config, summary, metrics = _job(rel)
    for name in results_lib.REQUIRED_FILES:
        assert os.path.exists(os.path.join(workdir, name)), f"{rel} lacks {name}"
    assert summary["converged"] and summary["converged_step"] is not None, f"{rel}: not converged"
    assert metrics["success_rate"] >= MIN_SUCCESS, f"{rel}: success {metrics['success_rate']}"
    assert metrics["env"] == config["env"] and metrics["train_seed"] == config["seed"], rel


def test_the_results_folder_stays_small():
    if not JOBS:
        pytest.skip("no shipped results in this checkout")
    size = sum(
        os.path.getsize(os.path.join(d, f)) for d, _, names in os.walk(RESULTS) for f in names
    )
    assert size <= MAX_BYTES_PER_JOB * max(len(JOBS), 1) + 10 * 2**20, (
        f"results/ takes {size / 2**20:.1f} MB for {len(JOBS)} job(s)"
    )
