"""MPO learner: config, networks, normaliser, update rounds, vmap, numpy acting."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents import workdir
from agents.mpo import acting, learning, networks
from agents.mpo.config import MPOConfig
from agents.mpo.normalizer import MeanStd

OBS, ACT, B, ITERS = 5, 2, 16, 30
# Tiny nets and batches keep compiles and steps fast; the other values are the defaults.
CFG = MPOConfig(hidden_sizes=(16, 16), batch_size=B, num_samples=4)


@functools.lru_cache(maxsize=None)
def _round(cfg=CFG):
    return learning.make_update_round(cfg)


@functools.lru_cache(maxsize=None)
def _step(cfg=CFG):
    return jax.jit(learning.make_sgd_step(cfg))


def _batches(seed=0, iters=ITERS, discount=0.99):
    """Replay-shaped batches with a learnable reward r = obs_0 - obs_1 + a_0 (var ~ 8.3)."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((iters, B, OBS)).astype(np.float32) * 2 + 1
    act = rng.uniform(-1, 1, (iters, B, ACT)).astype(np.float32)
    return {
        "observation": obs,
        "action": act,
        "reward": (obs[..., 0] - obs[..., 1] + act[..., 0]).astype(np.float32),
        "discount": np.full((iters, B), discount, np.float32),
        "next_observation": rng.standard_normal((iters, B, OBS)).astype(np.float32),
    }


def _assert_trees_close(a, b, rtol=1e-5, atol=1e-6):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)


# --- config -------------------------------------------------------------------------------


def test_config_defaults_are_tonic_mpo_with_paper_overrides():
    c = MPOConfig()
    assert c.hidden_sizes == (256, 256) and c.actor_lr == c.critic_lr == 3e-4
    assert c.dual_lr == 1e-2 and c.num_samples == 20 and c.epsilon == 0.1
    assert (c.epsilon_penalty, c.epsilon_mean, c.epsilon_std) == (1e-3, 1e-3, 1e-6)
    assert (
        c.init_log_temperature,
        c.init_log_alpha_mean,
        c.init_log_alpha_std,
        c.init_log_penalty_temperature,
    ) == (1.0, 1.0, 10.0, 1.0)
    assert c.min_log_dual == -18 and c.per_dim_constraining and c.action_penalization
    assert (c.target_tau, c.discount, c.batch_size, c.batch_iterations) == (0.005, 0.99, 256, 30)
    assert (c.steps_before_batches, c.steps_between_batches) == (1_000_000, 50)
    assert (c.std_min, c.std_max, c.obs_std_floor, c.n_step, c.replay_size) == (
        1e-4,
        1.0,
        0.01,
        1,
        1_000_000,
    )
    hash(c)  # static-argument friendly


def test_config_replace_and_validation():
    assert MPOConfig().replace(n_step=5).n_step == 5
    with pytest.raises(ValueError, match=r"n_steps.*valid fields.*n_step"):
        MPOConfig().replace(n_steps=5)
    for bad in (
        dict(batch_size=0),
        dict(hidden_sizes=()),
        dict(num_samples=-1),
        dict(actor_lr=0.0),
        dict(target_tau=1.5),
        dict(discount=1.2),
        dict(std_min=2.0),
        dict(n_step=1.5),
    ):
        with pytest.raises(ValueError):
            MPOConfig(**bad)
    assert MPOConfig(hidden_sizes=[8, 8]).hidden_sizes == (8, 8)


# --- networks -----------------------------------------------------------------------------


def test_network_init_is_torch_linear_uniform():
    params = networks.init_critic(jax.random.PRNGKey(0), 56, 6, (256, 256))
    for name, fan_in in (("hidden_0", 62), ("hidden_1", 256), ("value", 256)):
        for leaf in params[name].values():
            bound = 1 / math.sqrt(fan_in)
            assert leaf.dtype == jnp.float32
            assert float(jnp.max(jnp.abs(leaf))) <= bound
            if leaf.size >= 256:
                assert float(jnp.max(jnp.abs(leaf))) > 0.95 * bound  # uses the whole range
    assert params["hidden_0"]["w"].shape == (62, 256)


def test_critic_split_first_layer_equals_concat_mlp():
    key = jax.random.PRNGKey(1)
    params = networks.init_critic(key, OBS, ACT, (16, 16))
    mean, std = jnp.arange(OBS) * 0.1, jnp.full((OBS,), 2.0)
    obs = jax.random.normal(key, (3, OBS))
    act = jax.random.normal(key, (4, 3, ACT))
    x = jnp.concatenate([jnp.broadcast_to((obs - mean) / std, (4, 3, OBS)), act], -1)
    for i in range(2):
        x = jax.nn.relu(x @ params[f"hidden_{i}"]["w"] + params[f"hidden_{i}"]["b"])
    expected = (x @ params["value"]["w"] + params["value"]["b"])[..., 0]
    np.testing.assert_allclose(
        networks.critic_apply(params, mean, std, obs, act), expected, rtol=1e-5, atol=1e-6
    )


def test_per_sample_critic_scoring_equals_one_shot_scoring():
    key = jax.random.PRNGKey(2)
    params = networks.init_critic(key, OBS, ACT, (16, 16))
    mean, std = jnp.arange(OBS) * 0.1, jnp.full((OBS,), 2.0)
    obs = jax.random.normal(key, (5, OBS))
    act = jax.random.normal(jax.random.PRNGKey(3), (7, 5, ACT))
    one_shot = networks.critic_apply(params, mean, std, obs, act)
    for chunked in (True, False):
        scored = jax.jit(functools.partial(networks.critic_apply_samples, chunked=chunked))(
            params, mean, std, obs, act
        )
        assert scored.shape == (7, 5)
        np.testing.assert_allclose(scored, one_shot, rtol=1e-6, atol=1e-6)


def test_box_muller_samples_are_standard_normal():
    z = np.asarray(learning.standard_normal(jax.random.PRNGKey(4), (20, 511, 3)))
    assert z.shape == (20, 511, 3) and np.isfinite(z).all()
    flat = z.ravel()
    # 30,660 samples: the standard errors of the mean and std are about 0.006 and 0.004.
    assert abs(flat.mean()) < 0.03 and abs(flat.std() - 1.0) < 0.02
    for q, expected in ((0.025, -1.96), (0.5, 0.0), (0.975, 1.96)):
        assert np.quantile(flat, q) == pytest.approx(expected, abs=0.05)
    # The two halves of the transform (cos and sin) are uncorrelated.
    assert abs(np.corrcoef(flat[: flat.size // 2], flat[flat.size // 2 :])[0, 1]) < 0.03
    assert not np.array_equal(z, learning.standard_normal(jax.random.PRNGKey(5), (20, 511, 3)))


def test_actor_std_is_clamped():
    params = networks.init_actor(jax.random.PRNGKey(0), OBS, ACT, (16,))
    params["std"]["b"] = jnp.array([-50.0, 50.0])
    _, std = networks.actor_apply(params, 0.0, 1.0, jnp.zeros((1, OBS)), 1e-4, 1.0)
    np.testing.assert_allclose(std, [[1e-4, 1.0]], rtol=1e-6)


# --- normaliser ---------------------------------------------------------------------------


def test_normalizer_tonic_semantics_and_checkpoint():
    norm = MeanStd(3, std_floor=0.01)
    np.testing.assert_array_equal(norm.mean, 0.0)
    np.testing.assert_array_equal(norm.std, 1.0)
    rng = np.random.default_rng(0)
    a = rng.normal(5, 2, (100, 3))
    a[:, 2] = 7.0  # constant column -> std floor
    norm.record(a)
    np.testing.assert_array_equal(norm.mean, 0.0)  # unchanged until update()
    norm.update()
    b = rng.normal(-1, 1, (50, 3))
    b[:, 2] = 7.0
    norm.record(b[:20])
    norm.record(b[20])  # batch and single observation
    saved = norm.state_dict()
    norm.record(b[21:])
    norm.update()
    allx = np.concatenate([a, b])
    np.testing.assert_allclose(norm.mean, allx.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.std[:2], allx.std(0)[:2], rtol=1e-4)
    assert norm.std[2] == pytest.approx(0.01) and norm.mean.dtype == np.float32
    restored = MeanStd(3)
    restored.load_state_dict(saved)
    restored.record(b[21:])
    restored.update()
    np.testing.assert_allclose(restored.mean, norm.mean)
    np.testing.assert_allclose(restored.std, norm.std)
    before = norm.mean.copy()
    norm.update()  # nothing recorded: no-op
    np.testing.assert_array_equal(norm.mean, before)


# --- learner ------------------------------------------------------------------------------


def test_init_learner_structure():
    state = learning.init_learner(0, OBS, ACT, CFG)
    _assert_trees_close(state.actor_params, state.target_actor_params, 0, 0)
    _assert_trees_close(state.critic_params, state.target_critic_params, 0, 0)
    assert state.duals["log_alpha_mean"].shape == (ACT,)
    assert float(state.duals["log_alpha_std"][0]) == 10.0 and int(state.steps) == 0
    assert all(x.dtype in (jnp.float32, jnp.int32, jnp.uint32) for x in jax.tree.leaves(state))
    not_per_dim = learning.init_learner(0, OBS, ACT, CFG.replace(per_dim_constraining=False))
    assert not_per_dim.duals["log_alpha_mean"].shape == (1,)


@pytest.mark.slow
def test_same_seed_same_metrics_and_round_equals_python_loop_of_sgd_steps():
    batches = _batches()
    s1, m1 = _round()(learning.init_learner(7, OBS, ACT, CFG), batches)
    s2, m2 = _round()(learning.init_learner(7, OBS, ACT, CFG), batches)
    for k in m1:
        assert float(m1[k]) == float(m2[k]), k
    _, m3 = _round()(learning.init_learner(8, OBS, ACT, CFG), batches)
    assert float(m3["critic_loss"]) != float(m1["critic_loss"])
    assert set(m1) >= set(workdir.METRIC_KEYS)  # every metric the log records

    state, per_step = learning.init_learner(7, OBS, ACT, CFG), []
    for i in range(ITERS):
        state, m = _step()(state, jax.tree.map(lambda x: x[i], batches))
        per_step.append(m)
    assert int(state.steps) == int(s1.steps) == ITERS
    _assert_trees_close(state, s1, rtol=1e-4, atol=1e-5)
    for k in m1:
        assert np.mean([float(m[k]) for m in per_step]) == pytest.approx(
            float(m1[k]), rel=1e-4, abs=1e-6
        )


@pytest.mark.slow
def test_vmap_over_two_agents_matches_separate_runs():
    states = [learning.init_learner(s, OBS, ACT, CFG) for s in (1, 2)]
    batches = [_batches(s) for s in (1, 2)]
    stack = lambda xs: jax.tree.map(lambda *x: jnp.stack(x), *xs)
    vstate, vmetrics = jax.jit(jax.vmap(_round()))(stack(states), stack(batches))
    for i in range(2):
        s, m = _round()(states[i], batches[i])
        _assert_trees_close(jax.tree.map(lambda x: x[i], vstate), s, rtol=1e-4, atol=1e-5)
        for k in m:
            assert float(vmetrics[k][i]) == pytest.approx(float(m[k]), rel=1e-4, abs=1e-6)


@pytest.mark.slow
def test_polyak_target_moves_by_exactly_tau_and_duals_are_clamped():
    state = learning.init_learner(0, OBS, ACT, CFG)
    zeros = lambda t: jax.tree.map(jnp.zeros_like, t)
    state = state._replace(
        target_actor_params=zeros(state.actor_params),
        duals={**state.duals, "log_alpha_std": jnp.full((ACT,), -30.0)},
    )
    old_critic_target = state.target_critic_params
    new, _ = _step()(state, jax.tree.map(lambda x: x[0], _batches()))
    tau = CFG.target_tau
    # From a zero target: target' = tau * online'.
    _assert_trees_close(
        new.target_actor_params,
        jax.tree.map(lambda o: tau * o, new.actor_params),
        rtol=1e-6,
        atol=1e-9,
    )
    _assert_trees_close(
        new.target_critic_params,
        jax.tree.map(lambda t, o: (1 - tau) * t + tau * o, old_critic_target, new.critic_params),
        rtol=1e-6,
        atol=1e-9,
    )
    np.testing.assert_array_equal(new.duals["log_alpha_std"], CFG.min_log_dual)


def test_critic_loss_decreases_on_a_fixed_regression_batch():
    # discount 0: the critic target is the reward, a fixed regression problem.
    batches = _batches(discount=0.0)
    state = learning.init_learner(0, OBS, ACT, CFG)
    losses = []
    for _ in range(6):
        state, metrics = _round()(state, batches)
        losses.append(float(metrics["critic_loss"]))
    # Adam at 3e-4 on a 16-16 net: ~20 % lower after 6 rounds, falling every round.
    assert all(l1 < l0 for l0, l1 in zip(losses, losses[1:])), losses
    assert losses[-1] < 0.9 * losses[0], losses
    assert np.isfinite(jax.tree.leaves(state)[0]).all()


def test_set_normalizer_and_round_input_checks():
    state = learning.init_learner(0, OBS, ACT, CFG)
    state = learning.set_normalizer(state, np.ones(OBS), np.full(OBS, 2.0))
    assert state.obs_mean.dtype == jnp.float32 and float(state.obs_std[0]) == 2.0
    with pytest.raises(ValueError, match="batch_iterations"):
        _round()(state, _batches(iters=3))
    bad = _batches()
    del bad["discount"]
    with pytest.raises(ValueError, match="discount"):
        _round()(state, bad)


# --- numpy acting -------------------------------------------------------------------------


def test_numpy_actor_matches_jax_apply():
    state = learning.init_learner(3, OBS, ACT, CFG)
    state, _ = _round()(state, _batches())  # trained params, non-trivial stats below
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=OBS).astype(np.float32), rng.uniform(0.5, 2, OBS).astype(np.float32)
    state = learning.set_normalizer(state, mean, std)
    obs = rng.normal(size=(10, OBS)).astype(np.float32) * 3
    np_params = acting.numpy_actor_params(state)
    mu, sigma = acting.policy_mean_std(np_params, mean, std, obs, CFG.std_min, CFG.std_max)
    mu_j, sigma_j = networks.actor_apply(
        state.actor_params, state.obs_mean, state.obs_std, obs, CFG.std_min, CFG.std_max
    )
    np.testing.assert_allclose(mu, mu_j, atol=1e-5)
    np.testing.assert_allclose(sigma, sigma_j, atol=1e-5)
    assert mu.dtype == np.float32 and mu.shape == (10, ACT)
    draws = np.stack([acting.sample(mu, sigma, np.random.default_rng(i)) for i in range(400)])
    assert draws.dtype == np.float32
    np.testing.assert_allclose(draws.mean(0), mu, atol=4 * sigma.max() / math.sqrt(400) + 1e-3)


# --- behaviour: which networks and which data the update uses ------------------------------
# Each test pins wiring that self-consistency checks cannot see (a swapped target pass, the
# online critic or actor where the targets belong, the replay's discount, Q in the E-step).


def _distinct_targets(state, seed=100):
    """Targets far from the online nets: a near-deterministic target actor (std = std_min)
    whose mean differs from the online actor's, and an action-sensitive target critic offset
    by +5, so scoring with the wrong network or at the wrong state changes the critic target."""
    k_actor, k_critic = jax.random.split(jax.random.PRNGKey(seed))
    actor = networks.init_actor(k_actor, OBS, ACT, CFG.hidden_sizes)
    actor["std"]["b"] = jnp.full((ACT,), -50.0)
    actor["mean"]["b"] = jnp.array([0.8, -0.8])
    critic = networks.init_critic(k_critic, OBS, ACT, CFG.hidden_sizes)
    critic["hidden_0"]["w"] = critic["hidden_0"]["w"].at[OBS:].multiply(10.0)
    critic["value"]["b"] = critic["value"]["b"] + 5.0
    return state._replace(target_actor_params=actor, target_critic_params=critic)


def _replay_batch(seed=0):
    """A batch sampled from a 2-step replay (gamma 0.9, not the config's 0.99) whose episodes
    end by termination (discount 0) and by truncation (bootstrapped, gamma^k)."""
    from agents.replay import Replay

    rng = np.random.default_rng(seed)
    replay = Replay(capacity=64, n_step=2, discount=0.9, obs_dim=OBS, act_dim=ACT, num_envs=2)
    replay.rng = np.random.default_rng(seed)
    for t in range(12):
        replay.add(
            rng.standard_normal((2, OBS)).astype(np.float32) * 2 + 1,
            rng.uniform(-1, 1, (2, ACT)).astype(np.float32),
            rng.standard_normal(2).astype(np.float32),
            rng.standard_normal((2, OBS)).astype(np.float32) * 2 - 1,
            np.array([t % 4 == 3, False]),
            np.array([False, t % 5 == 4]),
        )
    batch = replay.sample(B)
    gaps = np.abs(batch["discount"][:, None] - np.array([0.0, 0.9, 0.81]))
    assert (gaps.min(axis=1) < 1e-6).all(), batch["discount"]
    assert (batch["discount"] == 0).any() and (batch["discount"] > 0.85).any()
    return batch


@pytest.mark.slow
def test_critic_target_is_target_critic_on_target_actor_at_next_state_with_replay_discount():
    state = _distinct_targets(learning.init_learner(0, OBS, ACT, CFG))
    batch = _replay_batch()
    _, metrics = _step()(state, batch)
    # Expected SARSA by hand: samples of the near-deterministic target actor at s' are its mean.
    norm = (state.obs_mean, state.obs_std)
    next_mean, next_std = networks.actor_apply(
        state.target_actor_params, *norm, batch["next_observation"], CFG.std_min, CFG.std_max
    )
    np.testing.assert_allclose(next_std, CFG.std_min)
    next_q = networks.critic_apply(
        state.target_critic_params, *norm, batch["next_observation"], next_mean
    )
    returns = batch["reward"] + batch["discount"] * next_q
    q = networks.critic_apply(state.critic_params, *norm, batch["observation"], batch["action"])
    expected = float(jnp.mean(jnp.square(q - returns)))
    assert float(metrics["critic_loss"]) == pytest.approx(expected, rel=1e-3)


def test_e_step_weights_use_the_target_critics_q():
    # A target critic whose Q varies across the sampled actions by far more than the
    # temperature: the E-step weights are then peaked, their KL to uniform exceeds epsilon and
    # the temperature must rise. Without Q (uniform weights) its gradient is +epsilon: it falls.
    state = learning.init_learner(0, OBS, ACT, CFG)
    critic = jax.tree.map(jnp.array, state.critic_params)
    critic["value"]["w"] = critic["value"]["w"] * 300.0
    state = state._replace(target_critic_params=critic)
    new, _ = _step()(state, jax.tree.map(lambda x: x[0], _batches()))
    assert float(new.duals["log_temperature"][0]) > float(state.duals["log_temperature"][0])


def _bandit_batches(rng):
    """One-step episodes (discount 0): reward -|a - a*(s)|^2, a*(s) = 0.6 (s_0, -s_1)."""
    obs = rng.uniform(-1, 1, (ITERS, B, OBS)).astype(np.float32)
    act = rng.uniform(-1, 1, (ITERS, B, ACT)).astype(np.float32)
    return {
        "observation": obs,
        "action": act,
        "reward": -np.sum((act - _bandit_best(obs)) ** 2, -1).astype(np.float32),
        "discount": np.zeros((ITERS, B), np.float32),
        "next_observation": rng.uniform(-1, 1, (ITERS, B, OBS)).astype(np.float32),
    }


def _bandit_best(obs):
    return 0.6 * np.stack([obs[..., 0], -obs[..., 1]], -1)


def test_learner_solves_a_contextual_bandit():
    # ~1 s of updates. Targets are synchronised after each round so that the default trust
    # regions (KL 1e-3 to the target, Polyak 0.005) let the policy move within the test.
    rng = np.random.default_rng(0)
    state = learning.init_learner(0, OBS, ACT, CFG)
    probe = rng.uniform(-1, 1, (200, OBS)).astype(np.float32)

    def error(state):
        mean, _ = networks.actor_apply(state.actor_params, state.obs_mean, state.obs_std, probe)
        return float(np.mean(np.sum((np.asarray(mean) - _bandit_best(probe)) ** 2, -1)))

    for _ in range(80):
        state, _ = _round()(state, _bandit_batches(rng))
        state = state._replace(
            target_actor_params=state.actor_params, target_critic_params=state.critic_params
        )
    # The best state-independent action (0) scores 0.24: the policy must use the context.
    assert error(state) < 0.12, error(state)
