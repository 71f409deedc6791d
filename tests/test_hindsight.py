"""Hindsight goal relabelling (agents/hindsight.py, agents/replay.py) and the arm's goal space."""

import numpy as np
import pytest

from agents import environments, hindsight
from agents.config import apply_overrides
from agents.loop import Trainer
from agents.mpo.config import MPOConfig
from agents.presets import get_preset
from agents.replay import Replay
from arm_suite import rewards

G = 0.5


def _toy_success(next_observation, goal):
    """A 1-D world, observation (pos, vel, goal): success within 0.1 of the goal at |vel| <= 0.5."""
    return (np.abs(next_observation[:, 0] - goal[:, 0]) <= 0.1) & (
        np.abs(next_observation[:, 1]) <= 0.5
    )


TOY = hindsight.GoalSpace(
    goal=slice(2, 3), achieved=slice(0, 1), success=_toy_success, success_reward=1.0
)

# One env. Step k starts at pos k and ends at pos k + 1 with the velocity below; every stored
# reward is the toy task's own: -1 + 1 on success for the episode's goal.
# Episode A: steps 0-4, goal 10 (never reached), truncated at 4; still at steps 1 and 4.
# Episode B: steps 5-6, goal 7, still at both; step 6 ends at pos 7: success, terminated.
VELOCITY = [1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
GOALS = [10.0] * 5 + [7.0] * 2


def _toy_replay(n_step, fraction=1.0, seed=0, goal_space=TOY):
    replay = Replay(
        capacity=100,
        n_step=n_step,
        discount=G,
        obs_dim=3,
        act_dim=1,
        num_envs=1,
        seed=seed,
        goal_space=goal_space,
        hindsight_fraction=fraction,
        horizon=10,
    )
    for k, (v, goal) in enumerate(zip(VELOCITY, GOALS)):
        obs = np.array([[k, 0.0, goal]])
        next_obs = np.array([[k + 1, v, goal]])
        success = bool(_toy_success(next_obs, obs[:, 2:]))
        replay.add(
            obs,
            np.array([[k]]),
            np.array([-1.0 + success]),
            next_obs,
            np.array([success]),
            np.array([k == 4]),
        )
    return replay


def _outcomes(batch):
    """{start pos: {(goal, reward, discount, next pos, next goal)}} over a batch."""
    table = {}
    for o, r, d, n in zip(
        batch["observation"], batch["reward"], batch["discount"], batch["next_observation"]
    ):
        table.setdefault(float(o[0]), set()).add(
            (float(o[2]), round(float(r), 6), round(float(d), 6), float(n[0]), float(n[2]))
        )
    return table


def test_three_step_windows_relabelled_to_still_future_goals_hand_computed():
    table = _outcomes(_toy_replay(n_step=3).sample(3000))
    g2, g3 = G * G, G**3
    # Candidates of step k: the still steps j >= k of its episode (A: j = 1 ending at pos 2,
    # j = 4 at pos 5; B: j = 5 at pos 6, j = 6 at pos 7). Goal 5 from step 4 also lies in the
    # window of k = 2, 3, 4; goal 2 in those of k = 0, 1.
    expected = {
        0: {(2.0, -1.0, 0.0, 2.0, 2.0), (5.0, -1 - G - g2, g3, 3.0, 5.0)},
        1: {(2.0, 0.0, 0.0, 2.0, 2.0), (5.0, -1 - G - g2, g3, 4.0, 5.0)},
        2: {(5.0, -1 - G, 0.0, 5.0, 5.0)},
        3: {(5.0, -1.0, 0.0, 5.0, 5.0)},
        4: {(5.0, 0.0, 0.0, 5.0, 5.0)},
        # B: goal 6 succeeds at step 5 itself; goal 7 is the episode's own (success at 6).
        5: {(6.0, 0.0, 0.0, 6.0, 6.0), (7.0, -1.0, 0.0, 7.0, 7.0)},
        6: {(7.0, 0.0, 0.0, 7.0, 7.0)},
    }
    expected = {k: {tuple(round(x, 6) for x in e) for e in v} for k, v in expected.items()}
    assert table == expected


def test_one_step_relabelling_and_the_unrelabelled_share():
    batch = _toy_replay(n_step=1, fraction=0.5).sample(4000)
    table = _outcomes(batch)
    # k = 0 keeps its own goal (10: reward -1, bootstrap G) or takes goal 2 or 5 (its window is
    # one step: no success for either).
    assert table[0] == {
        (10.0, -1.0, G, 1.0, 10.0),
        (2.0, -1.0, G, 1.0, 2.0),
        (5.0, -1.0, G, 1.0, 5.0),
    }
    assert table[1] >= {(2.0, 0.0, 0.0, 2.0, 2.0), (10.0, -1.0, G, 2.0, 10.0)}
    relabelled = (
        batch["observation"][:, 2] != np.array(GOALS)[batch["observation"][:, 0].astype(int)]
    )
    # Rows whose relabelled goal happens to be their own (B's goal 7) hide among the kept.
    assert 0.35 < relabelled.mean() < 0.55


def test_rescore_windows_cuts_at_a_stored_termination_without_bootstrapping_it_away():
    # Two 3-step windows. Row 0: the stored episode terminated (old goal) at step 1, which is
    # no success for the new goal: the window ends there and bootstraps with G^2, the success
    # reward removed. Row 1: the new goal succeeds at step 0.
    next_obs = np.array(
        [[[1, 1, 0], [2, 0, 0], [3, 0, 0]], [[4, 0, 0], [5, 1, 0], [6, 1, 0]]], float
    )
    reward, discount, last = hindsight.rescore_windows(
        TOY,
        goal=np.array([[9.0], [4.0]]),
        reward=np.array([[-1.0, 0.0, -1.0], [-1.0, -1.0, -1.0]]),
        terminated=np.array([[False, True, False], [False] * 3]),
        done=np.array([[False, True, False], [False] * 3]),
        next_observation=next_obs,
        gammas=G ** np.arange(4),
    )
    np.testing.assert_allclose(reward, [-1 - G, 0.0])
    np.testing.assert_allclose(discount, [G**2, 0.0])
    np.testing.assert_array_equal(last, [1, 0])


def test_without_relabelling_the_sample_stream_is_unchanged():
    plain = _toy_replay(n_step=3, goal_space=None, fraction=0.0)
    off = _toy_replay(n_step=3, fraction=0.0)
    for _ in range(3):
        a, b = plain.sample(64), off.sample(64)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_a_loaded_replay_relabels_as_the_saved_one():
    saved = _toy_replay(n_step=3, seed=5)
    loaded = Replay(
        capacity=100,
        n_step=3,
        discount=G,
        obs_dim=3,
        act_dim=1,
        num_envs=1,
        seed=5,
        goal_space=TOY,
        hindsight_fraction=1.0,
        horizon=10,
    )
    loaded.load_state_dict(saved.state_dict())
    a, b = saved.sample(256), loaded.sample(256)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_bad_settings_say_what_is_valid():
    with pytest.raises(ValueError, match=r"hindsight_fraction must be a number in \[0, 1\]"):
        MPOConfig(hindsight_fraction=1.5)
    with pytest.raises(ValueError, match="needs a goal_space and a horizon"):
        Replay(capacity=10, obs_dim=3, hindsight_fraction=0.5)
    config = apply_overrides(get_preset("tiny"), ["mpo.hindsight_fraction=0.5", "use_dep=false"])
    with pytest.raises(ValueError, match="declares no goal space"):
        Trainer("dm_control/cartpole-balance", 0, config)


@pytest.mark.parametrize("requirement", rewards.REQUIREMENTS)
def test_arm_success_batch_is_the_scalar_test(requirement):
    rng = np.random.default_rng(0)
    n = 400
    goal = rng.uniform(-1, 1, (n, 3))
    hand = goal + rng.normal(0, 0.05, (n, 3))
    velocity = rng.normal(0, 0.15, (n, 3))
    acceleration = rng.normal(0, 0.7, (n, 3))
    batch = rewards.success_batch(hand, goal, 0.06, requirement, velocity, acceleration, 0.2, 1.0)
    scalar = [
        rewards.is_success(
            hand[i], goal[i], 0.06, requirement, velocity[i], acceleration[i], 0.2, 1.0
        )
        for i in range(n)
    ]
    np.testing.assert_array_equal(batch, scalar)
    assert 0 < batch.sum() < n


def test_arm_goal_space_reproduces_the_environments_success_and_reward():
    # A loose pos_vel task so that random commands reach successes in a few hundred steps.
    adapter = environments.get("baseline_pos_vel_id2")
    env = adapter.make(3, 3.0, position_tolerance=0.3, velocity_tolerance=1.0)
    interface, space = adapter.interface(env), adapter.goal_space(env)
    rng = np.random.default_rng(0)
    obs = interface.observation(env.reset().observation)
    seen = []
    for _ in range(1500):
        ts = env.step(rng.uniform(0, 1, 6) * (rng.random() < 0.5))
        next_obs = interface.observation(ts.observation)
        success = space.success(next_obs[None], obs[None, space.goal])[0]
        assert success == (ts.discount == 0.0)
        assert ts.reward == pytest.approx(-space.success_reward * (1 - success))
        np.testing.assert_array_equal(next_obs[space.goal], obs[space.goal])
        seen.append(success)
        obs = interface.observation(env.reset().observation) if ts.last() else next_obs
    assert 0 < sum(seen) < len(seen)
