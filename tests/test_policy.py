"""The deterministic actions of a Gaussian policy whose samples the environment clips."""

import json

import numpy as np
import pytest

from agents import load_policy
from agents import training
from agents.config import TrainConfig
from agents.mpo import acting


def test_executed_mean_matches_monte_carlo_of_the_clipped_samples():
    mean = np.array([[-1.0, -0.2, 0.6, 1.0, -0.95]], np.float32)
    std = np.array([[0.5, 0.3, 0.8, 0.05, 1e-4]], np.float32)
    rng = np.random.default_rng(0)
    samples = np.clip(mean + std * rng.standard_normal((400_000, 5)), -1.0, 1.0)
    np.testing.assert_allclose(acting.executed_mean(mean, std)[0], samples.mean(axis=0), atol=4e-3)
    # A component at the lower bound with std 0.5 executes at -1 + 0.5 E[max(z, 0)] on average:
    # a muscle command of 0 becomes 0.25 / sqrt(2 pi) ~ 0.0997 of the command range.
    # (the upper bound, 4 std away, takes 4e-6 off)
    assert acting.executed_mean(mean, std)[0, 0] == pytest.approx(
        -1 + 0.5 / np.sqrt(2 * np.pi), abs=1e-5
    )


def test_executed_mean_is_the_mean_where_the_clip_never_acts():
    mean = np.array([[0.3, -0.4, 0.0]], np.float32)
    np.testing.assert_allclose(
        acting.executed_mean(mean, np.full_like(mean, 0.05)), mean, atol=1e-6
    )
    np.testing.assert_allclose(
        acting.executed_mean(mean, np.full_like(mean, 1e-4)), mean, atol=1e-6
    )
    with pytest.raises(ValueError, match=r"valid: \('mean', 'executed_mean'\)"):
        acting.greedy(mean, mean, "median")


@pytest.mark.slow
def test_a_runs_greedy_action_is_what_its_loaded_policy_and_evaluations_act_with(tmp_path):
    workdir = str(tmp_path / "run")
    training.train(
        workdir,
        env="optimality_principles_pos_id2",
        preset="tiny",
        progress=False,
        overrides=["greedy_action=executed_mean"],
    )
    with open(f"{workdir}/config.json") as f:
        assert json.load(f)["config"]["greedy_action"] == "executed_mean"
    policy = load_policy(workdir)
    assert policy.greedy_action == "executed_mean"
    obs = np.random.default_rng(1).standard_normal((8, policy.obs_dim)).astype(np.float32)
    mean, std = policy.mean_std(obs)
    np.testing.assert_array_equal(policy(obs), policy.action_map(acting.executed_mean(mean, std)))
    as_mean = load_policy(workdir, greedy_action="mean")
    np.testing.assert_array_equal(as_mean(obs), policy.action_map(mean))
    # The two differ where the policy's spread reaches past the box (a tiny net's std ~0.7).
    assert np.abs(policy(obs) - as_mean(obs)).max() > 0.01
    with pytest.raises(ValueError, match="unknown greedy_action 'mode'; valid"):
        load_policy(workdir, greedy_action="mode")
    # The evaluation acts as the run's criterion did and says so; an override is recorded too.
    from analysis.evaluate import evaluate_workdir

    for override, expected in ((None, "executed_mean"), ("mean", "mean")):
        record = evaluate_workdir(
            workdir, num_rollouts=2, video=False, progress=False, greedy_action=override
        )
        assert record["evaluation"]["greedy_action"] == expected


def test_a_bad_greedy_action_setting_lists_the_valid_ones():
    with pytest.raises(
        ValueError, match=r"greedy_action must be one of \('mean', 'executed_mean'\)"
    ):
        TrainConfig(greedy_action="argmax")


@pytest.mark.slow
def test_the_greedy_action_changes_evaluations_only_not_training(tmp_path):
    import csv

    logs, policies = {}, {}
    for action in ("mean", "executed_mean"):
        workdir = str(tmp_path / action)
        training.train(
            workdir,
            env="optimality_principles_pos_id2",
            preset="tiny",
            progress=False,
            overrides=[f"greedy_action={action}"],
        )
        with open(f"{workdir}/log.csv") as f:
            logs[action] = list(csv.DictReader(f))
        policies[action] = np.load(f"{workdir}/policy.npz")
    training_columns = ("step", "updates", "episodes", "train_return", "train_success")
    training_columns += ("critic_loss",)
    for a, b in zip(logs["mean"], logs["executed_mean"]):
        assert [a[k] for k in training_columns] == [b[k] for k in training_columns]
    # ...while the evaluations, which act with it, did differ.
    assert any(a["eval_return"] != b["eval_return"] for a, b in zip(*logs.values()))
    for name in policies["mean"].files:
        np.testing.assert_array_equal(policies["mean"][name], policies["executed_mean"][name])
