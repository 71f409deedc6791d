"""Hand-computed checks of the MPO / expected-SARSA losses (agents/mpo/losses.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from agents.mpo import losses, networks


def _logsumexp(xs):
    m = max(xs)
    return m + math.log(sum(math.exp(x - m) for x in xs))


def test_e_step_weights_and_temperature_loss_by_hand():
    q = [[1.0, 2.0], [3.0, 0.0], [0.5, 1.0]]  # (N=3, B=2)
    eps, temp = 0.1, 2.0
    weights, loss = losses.weights_and_temperature_loss(jnp.array(q), eps, jnp.float32(temp))
    for b in range(2):
        col = [q[n][b] / temp for n in range(3)]
        z = sum(math.exp(c) for c in col)
        for n in range(3):
            assert weights[n, b] == pytest.approx(math.exp(col[n]) / z, rel=1e-6)
    lse_mean = (
        _logsumexp([q[n][0] / temp for n in range(3)])
        + _logsumexp([q[n][1] / temp for n in range(3)])
    ) / 2
    assert float(loss) == pytest.approx(temp * (eps + lse_mean - math.log(3)), rel=1e-6)
    np.testing.assert_allclose(weights.sum(axis=0), [1.0, 1.0], rtol=1e-6)


def test_e_step_weights_are_stop_gradient_and_temperature_gradient_is_eps_minus_kl():
    q = jnp.array([[1.0, -2.0], [0.0, 0.5]])  # (N=2, B=2)
    eps = 0.05
    # Weights carry no gradient into q.
    g_q = jax.grad(lambda q_: losses.weights_and_temperature_loss(q_, eps, 1.0)[0].sum())(q)
    np.testing.assert_array_equal(g_q, 0.0)
    # d loss / d eta = eps - mean_B KL(w || uniform): the dual's stationarity condition.
    for temp in (0.3, 1.0, 5.0):
        w, _ = losses.weights_and_temperature_loss(q, eps, temp)
        w = np.asarray(w)
        kl = float(np.mean(np.sum(w * np.log(2 * w), axis=0)))
        g = jax.grad(lambda t: losses.weights_and_temperature_loss(q, eps, t)[1])(temp)
        assert float(g) == pytest.approx(eps - kl, rel=1e-5, abs=1e-7)
    # Greedy weights (low temperature) overshoot the bound, so descent raises the temperature.
    assert float(jax.grad(lambda t: losses.weights_and_temperature_loss(q, eps, t)[1])(0.3)) < 0


def test_action_penalty_cost_and_weights_favour_in_box_actions():
    actions = jnp.array([[[0.5, -0.2]], [[1.5, -3.0]], [[-1.0, 1.0]]])  # (N=3, B=1, A=2)
    cost = losses.action_penalty_cost(actions)
    np.testing.assert_allclose(cost[:, 0], [0.0, -math.sqrt(0.25 + 4.0), 0.0], rtol=1e-6)
    w, _ = losses.weights_and_temperature_loss(cost, 1e-3, 1.0)
    assert w[0, 0] == pytest.approx(w[2, 0]) and w[1, 0] < w[0, 0]
    e = math.exp(-math.sqrt(4.25))
    assert float(w[1, 0]) == pytest.approx(e / (2 + e), rel=1e-6)


def test_gaussian_kl_closed_form_1d():
    m1, s1, m2, s2 = 0.3, 0.5, -0.1, 0.8
    expected = math.log(s2 / s1) + (s1**2 + (m1 - m2) ** 2) / (2 * s2**2) - 0.5
    assert float(losses.gaussian_kl(m1, s1, m2, s2)) == pytest.approx(expected, rel=1e-6)
    assert float(losses.gaussian_kl(m1, s1, m1, s1)) == pytest.approx(0.0, abs=1e-7)


def test_gaussian_log_prob_by_hand():
    x, m, s = 0.7, 0.2, 0.4
    expected = -0.5 * ((x - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
    assert float(losses.gaussian_log_prob(x, m, s)) == pytest.approx(expected, rel=1e-6)


def test_decoupled_kl_per_dimension_and_total():
    # B=2, A=2; target vs online.
    tm = jnp.array([[0.0, 0.5], [0.2, -0.3]])
    ts = jnp.array([[0.5, 0.2], [0.4, 0.3]])
    om = jnp.array([[0.1, 0.4], [0.0, -0.3]])
    os_ = jnp.array([[0.6, 0.2], [0.4, 0.5]])
    kl_mean, kl_std = losses.decoupled_kl(om, os_, tm, ts, per_dim=True)
    assert kl_mean.shape == (2,) and kl_std.shape == (2,)
    # KL(N(tm, ts) || N(om, ts)) = (tm - om)^2 / (2 ts^2); averaged over the batch.
    exp_mean = np.mean((np.array(tm) - np.array(om)) ** 2 / (2 * np.array(ts) ** 2), axis=0)
    r = np.array(ts) / np.array(os_)
    exp_std = np.mean(-np.log(r) + r**2 / 2 - 0.5, axis=0)
    np.testing.assert_allclose(kl_mean, exp_mean, rtol=1e-5)
    np.testing.assert_allclose(kl_std, exp_std, rtol=1e-5, atol=1e-8)
    tot_mean, tot_std = losses.decoupled_kl(om, os_, tm, ts, per_dim=False)
    assert tot_mean.shape == (1,)
    np.testing.assert_allclose(tot_mean, [exp_mean.sum()], rtol=1e-5)
    np.testing.assert_allclose(tot_std, [exp_std.sum()], rtol=1e-5)


def test_decoupled_policy_losses_by_hand():
    actions = jnp.array([[[0.2]], [[-0.4]]])  # (N=2, B=1, A=1)
    weights = jnp.array([[0.7], [0.3]])
    om, os_, tm, ts = 0.1, 0.5, 0.0, 0.3
    lp = lambda x, m, s: -0.5 * ((x - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
    mean_loss, std_loss = losses.decoupled_policy_losses(
        jnp.array([[om]]),
        jnp.array([[os_]]),
        jnp.array([[tm]]),
        jnp.array([[ts]]),
        actions,
        weights,
    )
    assert float(mean_loss) == pytest.approx(
        -(0.7 * lp(0.2, om, ts) + 0.3 * lp(-0.4, om, ts)), rel=1e-6
    )
    assert float(std_loss) == pytest.approx(
        -(0.7 * lp(0.2, tm, os_) + 0.3 * lp(-0.4, tm, os_)), rel=1e-6
    )


def test_kl_and_dual_losses_values_and_stop_gradients():
    kl, alpha, eps = jnp.array([0.2, 0.01]), jnp.array([2.0, 3.0]), 0.05
    kl_loss, dual_loss = losses.kl_and_dual_losses(kl, alpha, eps)
    assert float(kl_loss) == pytest.approx(2.0 * 0.2 + 3.0 * 0.01, rel=1e-6)
    assert float(dual_loss) == pytest.approx(2.0 * (0.05 - 0.2) + 3.0 * (0.05 - 0.01), rel=1e-6)
    np.testing.assert_array_equal(
        jax.grad(lambda a: losses.kl_and_dual_losses(kl, a, eps)[0])(alpha), 0.0
    )
    np.testing.assert_array_equal(
        jax.grad(lambda k: losses.kl_and_dual_losses(k, alpha, eps)[1])(kl), 0.0
    )


def test_dual_grows_when_kl_exceeds_bound_and_shrinks_otherwise():
    eps = 1e-3
    kl = jnp.array([10 * eps, 0.1 * eps])  # dim 0 violates its bound, dim 1 is inside it
    raw = jnp.array([1.0, 1.0])
    opt = optax.adam(1e-2)
    opt_state = opt.init(raw)
    dual_loss = lambda r: losses.kl_and_dual_losses(kl, losses.dual_from_raw(r), eps)[1]
    for _ in range(3):
        updates, opt_state = opt.update(jax.grad(dual_loss)(raw), opt_state)
        raw = optax.apply_updates(raw, updates)
    assert raw[0] > 1.0 and raw[1] < 1.0


def test_dual_from_raw_is_softplus_plus_epsilon():
    assert float(losses.dual_from_raw(jnp.float32(1.0))) == pytest.approx(
        math.log1p(math.e) + 1e-8, rel=1e-6
    )
    assert float(losses.dual_from_raw(jnp.float32(-18.0))) > 0


def test_expected_sarsa_target_with_constant_target_critic():
    obs_dim, act_dim, c = 3, 2, 1.7
    params = networks.init_critic(jax.random.PRNGKey(0), obs_dim, act_dim, (4, 4))
    params = jax.tree.map(jnp.zeros_like, params)
    params["value"]["b"] = jnp.array([c])  # Q(s, a) == c everywhere
    next_obs = jax.random.normal(jax.random.PRNGKey(1), (2, obs_dim))
    next_actions = jax.random.normal(jax.random.PRNGKey(2), (5, 2, act_dim))  # (N=5, B=2)
    next_q = networks.critic_apply(
        params, jnp.zeros(obs_dim), jnp.ones(obs_dim), next_obs, next_actions
    )
    assert next_q.shape == (5, 2)
    reward, discount = jnp.array([0.5, -1.0]), jnp.array([0.99, 0.0])  # second terminated
    target = losses.expected_sarsa_target(reward, discount, next_q)
    np.testing.assert_allclose(target, [0.5 + 0.99 * c, -1.0], rtol=1e-6)
    # Mean over samples (expected SARSA), not max.
    target = losses.expected_sarsa_target(jnp.zeros(1), jnp.ones(1), jnp.array([[1.0], [3.0]]))
    assert float(target[0]) == pytest.approx(2.0)


def test_critic_loss_is_mse():
    q, y = jnp.array([1.0, 2.0, 0.0]), jnp.array([0.0, 2.5, -1.0])
    assert float(losses.critic_loss(q, y)) == pytest.approx((1 + 0.25 + 1) / 3, rel=1e-6)


def test_mpo_loss_combines_parts_like_tonic():
    key = jax.random.PRNGKey(3)
    k1, k2, k3, k4 = jax.random.split(key, 4)
    B, A, N = 2, 3, 4
    tm = jnp.tanh(jax.random.normal(k1, (B, A)))
    ts = jnp.full((B, A), 0.5)
    om = tm + 0.05
    os_ = ts * 1.1
    actions = tm + ts * jax.random.normal(k2, (N, B, A)) * 3  # some outside the box
    q = jax.random.normal(k3, (N, B))
    duals = {
        "log_temperature": jnp.array([1.0]),
        "log_alpha_mean": jnp.full((A,), 1.0),
        "log_alpha_std": jnp.full((A,), 10.0),
        "log_penalty_temperature": jnp.array([1.0]),
    }
    eps = dict(epsilon=0.1, epsilon_penalty=1e-3, epsilon_mean=1e-3, epsilon_std=1e-6)
    # jit: one compile instead of dozens of eagerly compiled ops (keeps the suite fast).
    loss, aux = jax.jit(lambda *a: losses.mpo_loss(*a, **eps))(om, os_, tm, ts, actions, q, duals)

    sp = lambda x: math.log1p(math.exp(x)) + 1e-8
    w, t_loss = losses.weights_and_temperature_loss(q, 0.1, sp(1.0))
    pw, p_loss = losses.weights_and_temperature_loss(
        losses.action_penalty_cost(actions), 1e-3, sp(1.0)
    )
    ml, sl = losses.decoupled_policy_losses(om, os_, tm, ts, actions, w + pw)
    klm, kls = losses.decoupled_kl(om, os_, tm, ts)
    expected = (
        ml
        + sl
        + jnp.sum(sp(1.0) * klm)
        + jnp.sum(sp(10.0) * kls)
        + jnp.sum(sp(1.0) * (1e-3 - klm))
        + jnp.sum(sp(10.0) * (1e-6 - kls))
        + t_loss
        + p_loss
    )
    assert float(loss) == pytest.approx(float(expected), rel=1e-5)
    assert aux.kl_mean.shape == (A,) and float(aux.temperature) == pytest.approx(sp(1.0))
    # Without penalisation the penalty temperature gets no gradient.
    g = jax.jit(
        jax.grad(
            lambda d: losses.mpo_loss(
                om, os_, tm, ts, actions, q, d, **eps, action_penalization=False
            )[0]
        )
    )(duals)
    assert float(g["log_penalty_temperature"][0]) == 0.0
