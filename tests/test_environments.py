"""agents.environments: the agent trains on any dm_env task with a bounded continuous action
spec; arm_suite runs stay numerically identical to the arm-only loop they replaced."""

import ast
import csv
import json
import os
import pathlib
import subprocess
import sys

import dm_env
import numpy as np
import pytest
from dm_env import specs

from agents import environments, load_policy
from agents import training
from agents.workdir import METRIC_KEYS
from agents.mpo.acting import to_env_action

AGENTS_DIR = pathlib.Path(__file__).resolve().parent.parent / "agents"

# log.csv of `python -m agents.train --env baseline_pos_id2 --preset tiny` (seed 0). First
# recorded with the arm-only loop (commit 9be0792) before the environment adapter existed; the
# loop columns (steps, updates, episodes, returns, successes, lengths) are still that loop's. The
# learner columns were re-recorded after the Box-Muller sampler of
# `agents.mpo.learning.standard_normal` replaced jax.random.normal (other draws, same
# distribution). Re-record them only for a change that is meant to alter the learner's draws or
# arithmetic, and say so in the commit. Timing columns are left out.
ARM_TINY_LOG = [
    dict(
        step="500",
        updates="14",
        episodes="10",
        train_return="-10",
        train_success="0",
        train_length="50",
        eval_return="-10",
        eval_success="0",
        eval_length="50",
        target_success="0",
        converged="0",
        critic_loss="0.0365101",
        actor_loss="25.0001",
        temperature="1.22357",
        alpha_mean="1.26076",
        alpha_std="10.0304",
        policy_std="0.715305",
        q_mean="0.0533159",
    ),
    dict(
        step="1000",
        updates="34",
        episodes="20",
        train_return="-10",
        train_success="0",
        train_length="50",
        eval_return="-10",
        eval_success="0",
        eval_length="50",
        target_success="0",
        converged="0",
        critic_loss="0.0331946",
        actor_loss="26.042",
        temperature="1.0884",
        alpha_mean="1.1732",
        alpha_std="10.0563",
        policy_std="0.715777",
        q_mean="0.0418659",
    ),
]


# The same with `--seed 3 --set use_dep=false` (Tonic's uniform warm-up): a few columns.
ARM_TINY_NO_DEP_LOG = [
    dict(
        step="500",
        train_return="-9.2",
        train_success="0.3",
        critic_loss="0.0397029",
        actor_loss="24.464",
        alpha_mean="1.27889",
        q_mean="-0.00521875",
    ),
    dict(
        step="1000",
        train_return="-9.82",
        train_success="0.1",
        critic_loss="0.0356684",
        actor_loss="24.4262",
        alpha_mean="1.21491",
        q_mean="-0.0207031",
    ),
]


# The learner's columns of log.csv (its metrics); the rest are the loop's.
LEARNER_COLUMNS = METRIC_KEYS


def _rows(workdir):
    with open(os.path.join(workdir, "log.csv"), newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    "seed, overrides, expected",
    [(0, [], ARM_TINY_LOG), (3, ["use_dep=false"], ARM_TINY_NO_DEP_LOG)],
    ids=["dep", "no_dep"],
)
@pytest.mark.slow
def test_arm_suite_tiny_run_reproduces_the_arm_only_loop(tmp_path, seed, overrides, expected):
    workdir = str(tmp_path / "arm")
    training.train(
        workdir,
        env="baseline_pos_id2",
        seed=seed,
        preset="tiny",
        overrides=overrides,
        progress=False,
    )
    rows = _rows(workdir)
    # The loop's columns exactly; the learner's to 1e-3: XLA's CPU numerics differ between
    # machines in the last printed digit (1.26076 here, 1.26077 there), a real change of the
    # learner moves them far more.
    got = [
        {k: float(row[k]) if k in LEARNER_COLUMNS else row[k] for k in expected[0]} for row in rows
    ]
    assert got == [
        {k: pytest.approx(float(v), rel=1e-3) if k in LEARNER_COLUMNS else v for k, v in e.items()}
        for e in expected
    ]


def test_arm_action_map_is_tonics_half_shift_bit_for_bit():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.6, 1.6, (1000, 6)).astype(np.float32)
    mapped = environments.ActionMap(np.zeros(6), np.ones(6))(actions)
    expected = to_env_action(actions)
    assert mapped.dtype == expected.dtype == np.float32
    assert np.array_equal(mapped, expected)


def test_action_map_is_linear_onto_the_bounds_and_clips():
    action_map = environments.ActionMap([-2.0, 0.0], [4.0, 0.5])
    out = action_map(np.array([[-1, -1], [0, 0], [1, 1], [3, -3]], np.float32))
    np.testing.assert_allclose(out, [[-2, 0], [1, 0.25], [4, 0.5], [4, 0]])


class _SpecOnlyEnv(dm_env.Environment):
    """Specs without dynamics: enough for `Interface`."""

    def __init__(self, observation_spec, action_spec):
        self._obs, self._act = observation_spec, action_spec

    def observation_spec(self):
        return self._obs

    def action_spec(self):
        return self._act

    def reset(self):
        raise NotImplementedError

    def step(self, action):
        raise NotImplementedError


BOX = specs.BoundedArray((2,), np.float64, -1.0, 1.0)


def test_dict_observations_flatten_in_sorted_key_order_to_float32():
    obs_spec = {
        "velocity": specs.Array((2,), np.float64),
        "height": specs.Array((), np.float64),
        "angles": specs.Array((2, 2), np.float64),
    }
    interface = environments.Interface(_SpecOnlyEnv(obs_spec, BOX))
    assert interface.obs_dim == 7 and interface.action_dim == 2 and interface.dep_dim == 0
    vector = interface.observation(
        {"velocity": np.array([5.0, 6.0]), "height": 7.0, "angles": np.array([[1, 2], [3, 4]])}
    )
    assert vector.dtype == np.float32
    np.testing.assert_array_equal(vector, [1, 2, 3, 4, 7, 5, 6])


@pytest.mark.parametrize(
    "action_spec",
    [
        specs.Array((2,), np.float64),  # unbounded
        specs.BoundedArray((2,), np.float64, -np.inf, 1.0),
        specs.DiscreteArray(3),
        specs.BoundedArray((2, 2), np.float64, -1.0, 1.0),
    ],
)
def test_actions_must_be_bounded_continuous_vectors(action_spec):
    env = _SpecOnlyEnv(specs.Array((3,), np.float64), action_spec)
    with pytest.raises(ValueError, match="bounded continuous"):
        environments.Interface(env)


def test_unknown_names_say_which_forms_are_valid():
    with pytest.raises(ValueError, match="dm_control/<domain>-<task>"):
        environments.get("dm_control/cartpole-juggle")
    with pytest.raises(ValueError, match="unknown environment.*dm_control/cartpole-balance"):
        environments.get("cartpole")


@pytest.mark.slow
def test_only_the_adapter_imports_arm_suite():
    importers = []
    for path in AGENTS_DIR.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == "arm_suite" or n.startswith("arm_suite.") for n in names):
                importers.append(path.name)
    assert set(importers) == {"environments.py"}
    # And a dm_control suite run does not load it at all.
    code = (
        "import sys\n"
        "from agents import environments, loop, policy, train, training, workdir\n"
        "e = environments.get('dm_control/cartpole-balance')\n"
        "e.interface(e.make(0, 1.0))\n"
        "assert 'arm_suite' not in sys.modules, 'arm_suite imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600)


def test_use_dep_on_an_env_without_a_dep_sensor_fails_before_writing(tmp_path):
    workdir = tmp_path / "cartpole"
    with pytest.raises(ValueError, match="DEP sensor"):
        training.train(
            str(workdir),
            env="dm_control/cartpole-balance",
            preset="tiny",
            overrides=["use_dep=true"],
            progress=False,
        )
    assert not (workdir / "config.json").exists()


@pytest.mark.slow
def test_dm_control_cartpole_trains_at_the_tiny_preset(tmp_path):
    workdir = str(tmp_path / "cartpole")
    summary = training.train(
        workdir,
        env="dm_control/cartpole-balance",
        preset="tiny",
        overrides=["total_steps=600", "eval_every=300"],
        progress=False,
    )
    assert summary["steps"] == 600 and summary["updates"] > 0
    assert summary["converged"] is False and summary["final_target_success"] is None
    with open(os.path.join(workdir, "config.json")) as f:
        assert json.load(f)["config"]["use_dep"] is False  # the preset's DEP is switched off
    rows = _rows(workdir)
    assert [int(r["step"]) for r in rows] == [300, 600]
    for row in rows:
        # No fixed target and no success notion: those columns stay empty.
        for key in ("target_success", "converged", "eval_success", "train_success"):
            assert row[key] == "", (key, row[key])
        # time_limit 0.5 s = 50 control steps of 10 ms; cartpole's reward is in [0, 1].
        assert float(row["eval_length"]) == 50
        assert 0 < float(row["eval_return"]) <= 50
    assert np.isfinite(float(rows[-1]["critic_loss"]))
    policy = load_policy(workdir)
    assert policy.env_name == "dm_control/cartpole-balance"
    assert (policy.obs_dim, policy.action_dim) == (5, 1)  # position (3) + velocity (2)
    obs = np.random.default_rng(0).normal(size=(4, 5)).astype(np.float32) * 3
    actions = policy(obs)
    assert actions.shape == (4, 1)
    # cartpole's box is [-1, 1]: the map onto it is the identity inside it.
    np.testing.assert_allclose(actions, np.clip(policy.mean_std(obs)[0], -1, 1), atol=1e-7)


def test_the_target_joint_margin_reaches_training_and_evaluation_envs():
    from agents.config import apply_overrides
    from agents.loop import Trainer
    from agents.presets import get_preset
    from arm_suite import arm as arm_lib, reach

    config = apply_overrides(
        get_preset("tiny"), ["target_distribution=joint", "target_joint_margin_deg=15"]
    )
    trainer = Trainer("baseline_pos_id2", 0, config)
    trainer._make_evaluation_envs("eval", 2)
    goals = []
    for env in trainer.envs + trainer._evaluation_envs["eval"]:
        for _ in range(20):
            env.reset()
            goals.append(env.task.goal)
    goals = np.array(goals)
    angles = np.rad2deg(arm_lib.inverse_kinematics(goals[:, 0], goals[:, 1]))
    assert angles.min() >= 15 - 1e-6 and angles.max() <= 105 + 1e-6
    # The paper's fixed evaluation target is not a training target: the margin leaves it alone.
    trainer._make_evaluation_envs("fixed_target", 1)
    env = trainer._evaluation_envs["fixed_target"][0]
    env.reset()
    np.testing.assert_allclose(env.task.goal, reach.EVALUATION_TARGET)


def test_every_environment_keeps_its_own_episode_length(tmp_path):
    from agents import workdir as workdir_lib

    def recorded(env, overrides=()):
        workdir = str(tmp_path / env.replace("/", "_") / str(len(overrides)))
        workdir_lib.resolve_run(workdir, env=env, preset="paper", overrides=list(overrides))
        with open(os.path.join(workdir, "config.json")) as f:
            return json.load(f)["config"]["time_limit"]

    assert recorded("dm_control/point_mass-easy") == 20.0  # the suite task's own 1000 steps
    assert recorded("dm_control/cartpole-balance") == 10.0
    assert recorded("baseline_pos_id2") == 3.0  # the arm's tasks: the paper's 3 s
    assert recorded("dm_control/point_mass-easy", ["time_limit=2"]) == 2.0
    env = environments.get("dm_control/point_mass-easy").make(0, None)
    assert env._step_limit == 1000  # left unset, the task's own limit is not overridden
