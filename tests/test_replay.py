"""n-step ring-buffer replay (agents/replay.py)."""

import numpy as np
import pytest

from agents.replay import Replay

G = 0.5


def _fill(replay, steps, dones):
    """Env w, step k: obs = 100 w + k, next_obs = obs + 0.5 (the step's own final state),
    reward = k + 1, action = -obs. dones[w] = {k: 'term' | 'trunc'}."""
    w = replay.num_envs
    for k in range(steps):
        obs = (100.0 * np.arange(w) + k)[:, None]
        term = np.array([dones[e].get(k) == "term" for e in range(w)])
        trunc = np.array([dones[e].get(k) == "trunc" for e in range(w)])
        replay.add(obs, np.repeat(-obs, 2, axis=1), np.full(w, k + 1.0), obs + 0.5, term, trunc)


def _by_obs(batch):
    """{obs: (reward, discount, next_obs)} over a batch; checks that duplicates agree."""
    table = {}
    for o, a, r, d, n in zip(
        batch["observation"][:, 0],
        batch["action"],
        batch["reward"],
        batch["discount"],
        batch["next_observation"][:, 0],
    ):
        np.testing.assert_array_equal(a, [-o, -o])
        entry = (float(r), float(d), float(n))
        assert table.setdefault(float(o), entry) == entry
    return table


# env 0: episode A = steps 0-2 (terminated at 2), B = 3-6 (truncated at 6), C = 7-9 (running)
# env 1: one episode 0-9, terminated at 9
DONES = [{2: "term", 6: "trunc"}, {9: "term"}]


def test_one_step_is_the_plain_transition():
    replay = Replay(capacity=100, n_step=1, discount=G, obs_dim=1, act_dim=2, num_envs=2, seed=0)
    _fill(replay, 10, DONES)
    assert len(replay) == 20 and replay.num_sampleable() == 20
    table = _by_obs(replay.sample(4000))
    assert len(table) == 20
    for e in range(2):
        for k in range(10):
            term = DONES[e].get(k) == "term"
            assert table[100 * e + k] == (k + 1, 0.0 if term else G, 100 * e + k + 0.5)


def test_three_step_returns_hand_computed():
    replay = Replay(capacity=100, n_step=3, discount=G, obs_dim=1, act_dim=2, num_envs=2, seed=0)
    _fill(replay, 10, DONES)
    # (reward, discount, next_obs) written out by hand; r_k = k + 1, gamma = 0.5
    expected = {
        0: (1 + 0.5 * 2 + 0.25 * 3, 0.0, 2.5),  # terminated at 2 inside the window
        1: (2 + 0.5 * 3, 0.0, 2.5),
        2: (3.0, 0.0, 2.5),
        3: (4 + 0.5 * 5 + 0.25 * 6, 0.125, 5.5),  # full window, no end
        4: (5 + 0.5 * 6 + 0.25 * 7, 0.125, 6.5),  # ends (truncated) on its last step
        5: (6 + 0.5 * 7, 0.25, 6.5),  # truncated after 2 steps: gamma^2
        6: (7.0, 0.5, 6.5),  # truncated after 1 step: gamma
        7: (8 + 0.5 * 9 + 0.25 * 10, 0.125, 9.5),  # 8 and 9: window not complete yet
        100: (1 + 0.5 * 2 + 0.25 * 3, 0.125, 102.5),
        107: (8 + 0.5 * 9 + 0.25 * 10, 0.0, 109.5),
        108: (9 + 0.5 * 10, 0.0, 109.5),  # closed by the termination at 9
        109: (10.0, 0.0, 109.5),
    }
    for k in range(1, 7):
        expected[100 + k] = ((k + 1) + 0.5 * (k + 2) + 0.25 * (k + 3), 0.125, 100 + k + 2.5)
    assert replay.num_sampleable() == len(expected) == 18
    table = _by_obs(replay.sample(6000))
    assert set(table) == set(expected)  # 8, 9 never sampled
    for obs, value in expected.items():
        assert table[obs] == pytest.approx(value), obs
    # once the next step ends the episode, the open windows become sampleable
    obs = np.array([[10.0], [110.0]])
    replay.add(
        obs,
        -np.repeat(obs, 2, axis=1),
        np.array([11.0, 1.0]),
        obs + 0.5,
        np.array([True, False]),
        np.array([False, False]),
    )
    table = _by_obs(replay.sample(6000))
    assert table[8] == pytest.approx((9 + 0.5 * 10 + 0.25 * 11, 0.0, 10.5))
    assert table[9] == pytest.approx((10 + 0.5 * 11, 0.0, 10.5))
    assert 110 not in table  # new episode, window not complete


def test_windows_never_cross_episodes():
    rng = np.random.default_rng(3)
    n, w, steps = 4, 3, 300
    replay = Replay(
        capacity=10_000, n_step=n, discount=0.9, obs_dim=2, act_dim=6, num_envs=w, seed=1
    )
    episode = np.zeros(w, int)
    for k in range(steps):
        obs = np.stack([episode, np.full(w, k)], axis=1).astype(np.float32)
        term = rng.random(w) < 0.05
        trunc = ~term & (rng.random(w) < 0.05)
        replay.add(obs, np.zeros((w, 6)), np.ones(w), obs + [0, 1], term, trunc)
        episode = episode + (term | trunc) * 1000
    batch = replay.sample(20_000)
    start_ep, start_k = batch["observation"].T
    end_ep, end_k = batch["next_observation"].T
    np.testing.assert_array_equal(start_ep, end_ep)  # same episode
    span = end_k - start_k  # steps in the window
    assert span.min() >= 1 and span.max() <= n and (span == n).mean() > 0.5
    # reward is the discounted count of steps; discount is 0 or gamma^span
    np.testing.assert_allclose(batch["reward"], (1 - 0.9**span) / (1 - 0.9), rtol=1e-5)
    ok = np.isclose(batch["discount"], 0.9**span) | (batch["discount"] == 0)
    assert ok.all()


def test_ring_wraps_and_overwrites_oldest():
    replay = Replay(capacity=10, n_step=1, discount=G, obs_dim=1, act_dim=2, num_envs=2, seed=0)
    _fill(replay, 8, [{}, {}])
    assert replay.capacity == 10 and len(replay) == 10
    table = _by_obs(replay.sample(2000))
    assert set(table) == {k + 100 * e for e in range(2) for k in range(3, 8)}
    # n-step windows across the physical wrap (rows 4 -> 0 -> 1)
    replay = Replay(capacity=10, n_step=3, discount=G, obs_dim=1, act_dim=2, num_envs=2, seed=0)
    _fill(replay, 7, [{}, {6: "term"}])
    table = _by_obs(replay.sample(3000))
    assert set(table) == {2, 3, 4, 102, 103, 104, 105, 106}
    assert table[4] == pytest.approx((5 + 0.5 * 6 + 0.25 * 7, 0.125, 6.5))
    assert table[105] == pytest.approx((6 + 0.5 * 7, 0.0, 106.5))


def test_sample_many_shapes_and_errors():
    replay = Replay(
        capacity=1000, n_step=2, discount=0.99, obs_dim=5, act_dim=6, num_envs=4, seed=0
    )
    with pytest.raises(ValueError, match="empty"):
        replay.sample(3)
    obs = np.zeros((4, 5))
    replay.add(obs, np.zeros((4, 6)), np.zeros(4), obs, np.zeros(4, bool), np.zeros(4, bool))
    with pytest.raises(ValueError, match="no complete 2-step window"):
        replay.sample(3)
    replay.add(obs, np.zeros((4, 6)), np.zeros(4), obs, np.zeros(4, bool), np.zeros(4, bool))
    many = replay.sample_many(30, 16)
    shapes = {
        "observation": (30, 16, 5),
        "action": (30, 16, 6),
        "reward": (30, 16),
        "discount": (30, 16),
        "next_observation": (30, 16, 5),
    }
    assert {k: v.shape for k, v in many.items()} == shapes
    assert all(v.dtype == np.float32 for v in many.values())
    with pytest.raises(ValueError, match="obs must have shape"):
        replay.add(
            np.zeros((3, 5)),
            np.zeros((4, 6)),
            np.zeros(4),
            obs,
            np.zeros(4, bool),
            np.zeros(4, bool),
        )


@pytest.mark.parametrize("steps", [7, 23])  # partly filled, wrapped
def test_state_dict_round_trip(steps):
    make = lambda: Replay(
        capacity=20, n_step=3, discount=G, obs_dim=1, act_dim=2, num_envs=2, seed=5
    )
    a = make()
    _fill(a, steps, DONES)
    state = a.state_dict()
    assert state["observation"].shape[0] == min(steps, 10)  # only the filled rows
    b = make()
    b.load_state_dict(state)
    assert len(b) == len(a)
    for x, y in zip(a.sample_many(3, 50).values(), b.sample_many(3, 50).values()):
        np.testing.assert_array_equal(x, y)
    obs = np.array([[50.0], [150.0]])
    for r in (a, b):  # adds continue identically
        r.add(obs, np.zeros((2, 2)), np.ones(2), obs, np.array([True, True]), np.zeros(2, bool))
    for x, y in zip(a.sample(64).values(), b.sample(64).values()):
        np.testing.assert_array_equal(x, y)
