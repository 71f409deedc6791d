"""DEP controller and intervention schedule (agents/dep.py)."""

import numpy as np
import pytest

from agents.dep import DEP, DEPConfig, DEPSchedule


def _signal(steps, n, phase=0.0):
    """Hand-made sensor trajectory: sinusoids of different frequencies, lengths in [0.2, 0.4]."""
    t = np.arange(steps)[:, None]
    freqs = 0.07 + 0.05 * np.arange(n)
    return 0.3 + 0.1 * np.sin(freqs * t + phase + np.arange(n))


def _reference_run(lengths, cfg):
    """Independent DEP for one env, from the definition with plain Python lists."""
    lo = np.full(lengths.shape[1], np.inf)
    hi = np.full(lengths.shape[1], -np.inf)
    s = []  # smoothed inputs s_0, s_1, ...
    ys = []
    h = np.zeros(lengths.shape[1])
    cs = []
    for t, l in enumerate(lengths):
        lo, hi = np.minimum(lo, l), np.maximum(hi, l)
        x = 2 * (l - lo) / (hi - lo + cfg.input_range_eps) - 1
        s.append(x if t == 0 else s[-1] + (x - s[-1]) / cfg.s4avg)
        c = np.zeros((len(l), len(l)))
        c_norm = np.zeros_like(c)
        learning = min(t + 1, cfg.buffer_size) > 2 + cfg.time_dist
        if learning:
            for j in range(2, min(t - cfg.time_dist, cfg.tau)):
                chi = s[t - j + 1] - s[t - j]
                v = s[t - j + 1 - cfg.time_dist] - s[t - j - cfg.time_dist]
                c += np.outer(-np.eye(len(l)) @ chi, v)
            for i in range(len(l)):
                r = np.linalg.norm(c[i])
                c_norm[i] = c[i] * cfg.kappa / r if r > 0 else 0.0
            h = h - np.clip(cfg.bias_rate * ys[-1], -0.05, 0.05) - 0.001 * h
        q = c_norm @ s[-1]
        qn = np.linalg.norm(q)
        y = np.tanh(cfg.kappa * (q / qn if qn > 0 else q) + h)
        ys.append(y)
        cs.append(c_norm)
    return np.array(ys), cs, h


def test_controller_matches_definition():
    cfg = DEPConfig(
        kappa=3.0, tau=7, time_dist=3, bias_rate=0.2, s4avg=2, buffer_size=12, input_range_eps=0.05
    )
    lengths = _signal(60, 3)
    dep = DEP(cfg, num_envs=1, num_inputs=3)
    ys = np.array([dep.step(l[None])[0] for l in lengths])
    ref_y, ref_c, ref_h = _reference_run(lengths, cfg)
    np.testing.assert_allclose(dep.C_norm[0], ref_c[-1], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dep.C_norm[0], axis=1), cfg.kappa)
    np.testing.assert_allclose(dep.bias[0], ref_h, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(ys, ref_y, rtol=1e-5, atol=1e-6)
    # the bias clip is active with bias_rate 0.2 and |y| near 1: not every update is linear
    assert np.any(np.abs(0.2 * ref_y) > 0.05)
    # nothing learned before more than 2 + time_dist inputs were buffered
    assert np.all(ys[: 2 + cfg.time_dist] == 0)


@pytest.mark.parametrize("normalization", ["global", "none"])
def test_other_normalizations(normalization):
    cfg = DEPConfig(kappa=2.0, tau=6, time_dist=2, buffer_size=8, normalization=normalization)
    dep = DEP(cfg, num_envs=1, num_inputs=3)
    for l in _signal(30, 3):
        dep.step(l[None])
    if normalization == "global":
        assert np.linalg.norm(dep.C_norm[0]) == pytest.approx(2.0)
    else:
        np.testing.assert_array_equal(dep.C_norm, dep.C)


def test_output_bounded_and_shape():
    cfg = DEPConfig(kappa=1e4, tau=5, time_dist=1, bias_rate=0.5, buffer_size=8)
    dep = DEP(cfg, num_envs=4, num_inputs=6)
    rng = np.random.default_rng(0)
    for _ in range(200):
        y = dep.step(rng.normal(size=(4, 6)) * 10)
        assert y.shape == (4, 6) and y.dtype == np.float32
        assert np.all(np.isfinite(y)) and np.all(np.abs(y) <= 1)


def test_running_min_max_rescaling():
    cfg = DEPConfig(s4avg=1, input_range_eps=0.01)
    dep = DEP(cfg, num_envs=2, num_inputs=2)
    dep.step(np.array([[0.2, 1.0], [5.0, 5.0]]))
    np.testing.assert_allclose(dep.smoothed, -1.0)  # min == max == first value
    dep.step(np.array([[0.4, 3.0], [4.0, 6.0]]))
    np.testing.assert_allclose(dep.length_min, [[0.2, 1.0], [4.0, 5.0]])
    np.testing.assert_allclose(dep.length_max, [[0.4, 3.0], [5.0, 6.0]])
    expected = (
        2
        * (np.array([[0.4, 3.0], [4.0, 6.0]]) - dep.length_min)
        / (dep.length_max - dep.length_min + 0.01)
        - 1
    )
    np.testing.assert_allclose(dep.smoothed, expected)
    # later values inside the range are rescaled with the remembered extremes
    dep.step(np.array([[0.3, 2.0], [4.5, 5.5]]))
    np.testing.assert_allclose(
        dep.smoothed,
        [[2 * 0.1 / 0.21 - 1, 2 * 1 / 2.01 - 1], [2 * 0.5 / 1.01 - 1, 2 * 0.5 / 1.01 - 1]],
    )
    assert np.all(dep.smoothed >= -1) and np.all(dep.smoothed < 1)
    # a non-finite reading does not touch the range and keeps the previous input
    before = dep.smoothed.copy()
    dep.step(np.array([[np.nan, 100.0], [4.5, 5.5]]))
    np.testing.assert_allclose(dep.length_max[0], [0.4, 3.0])
    np.testing.assert_allclose(dep.smoothed[0, 0], before[0, 0])


def test_zero_velocity_gives_no_nan():
    dep = DEP(DEPConfig(tau=5, time_dist=1, buffer_size=6), num_envs=2, num_inputs=3)
    for _ in range(40):
        y = dep.step(np.full((2, 3), 0.3))
        assert np.all(np.isfinite(y))
    np.testing.assert_array_equal(dep.C_norm, 0.0)
    np.testing.assert_array_equal(y, 0.0)  # tanh(0 + h), h stays 0
    assert np.all(np.isfinite(dep.state_dict()["C"]))


def test_vectorised_equals_single_env():
    cfg = DEPConfig(tau=8, time_dist=2, buffer_size=10, bias_rate=0.01)
    signals = [_signal(80, 6, phase=p) for p in (0.0, 1.3, 2.9)]
    batch = DEP(cfg, num_envs=3)
    singles = [DEP(cfg, num_envs=1) for _ in range(3)]
    for t in range(80):
        y = batch.step(np.stack([s[t] for s in signals]))
        for i, single in enumerate(singles):
            np.testing.assert_allclose(y[i], single.step(signals[i][t][None])[0], atol=1e-7)
    for i, single in enumerate(singles):
        np.testing.assert_allclose(batch.C_norm[i], single.C_norm[0], atol=1e-9)


def test_state_dict_round_trip():
    cfg = DEPConfig(tau=8, time_dist=3, buffer_size=12, bias_rate=0.01)
    sig = np.stack([_signal(100, 6, phase=p) for p in (0.0, 0.5)], axis=1)  # (T, 2, 6)
    a = DEP(cfg, num_envs=2)
    for t in range(50):
        a.step(sig[t])
    b = DEP(cfg, num_envs=2)
    b.load_state_dict(a.state_dict())
    for t in range(50, 100):
        np.testing.assert_array_equal(a.step(sig[t]), b.step(sig[t]))
    with pytest.raises(ValueError, match="shape"):
        DEP(cfg, num_envs=3).load_state_dict(a.state_dict())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(buffer_size=10, tau=20, time_dist=5), "buffer_size must be an integer >= tau"),
        (dict(tau=2), "tau must be an integer >= 3"),
        (dict(kappa=0), "kappa must be a finite number > 0"),
        (dict(s4avg=0.5), "s4avg must be"),
        (dict(normalization="independent"), "normalization must be one of"),
        (dict(intervention_proba=1.5), "intervention_proba must be in"),
        (dict(intervention_length=0), "intervention_length must be an integer >= 1"),
        (dict(bias_rate=-1.0), "bias_rate must be"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DEPConfig(**kwargs)


def test_input_shape_checked():
    with pytest.raises(ValueError, match=r"\(num_envs, num_inputs\)"):
        DEP(DEPConfig(), num_envs=2).step(np.zeros((3, 6)))


# ------------------------------------------------------------------- schedule
def _run_schedule(sched, w, steps_before, calls, evaluation=False):
    masks, total = [], 0
    for _ in range(calls):
        masks.append(sched.step(total, evaluation=evaluation))
        total += w
    return np.array(masks)  # (calls, W)


def test_schedule_warmup_then_interventions():
    p, length, w, sbb = 0.01, 20, 50, 1000
    cfg = DEPConfig(intervention_proba=p, intervention_length=length)
    sched = DEPSchedule(cfg, steps_before_batches=sbb, rng=np.random.default_rng(1), num_envs=w)
    warm = sbb // w
    masks = _run_schedule(sched, w, sbb, warm + 20000)
    assert masks[:warm].all()  # DEP only for the first sbb steps
    after = masks[warm:]
    assert not after[0].any()  # the policy acts first
    # Renewal argument: a cycle is G policy steps (G ~ Geometric(p), mean 1/p, variance
    # (1-p)/p^2) followed by exactly L DEP steps, so the DEP fraction is
    # f = L / (1/p + L) = pL / (1 + pL). Over N cycles the delta method gives
    # sd(f_hat) ~ f * sqrt((1-p)/p^2 / N) / (1/p + L); here N ~ 50 * 20000 / 120 = 8300 and
    # sd ~ 0.0015, so 0.01 is about 6.5 sd (start and end effects are < 0.002).
    f = p * length / (1 + p * length)
    assert after.mean() == pytest.approx(f, abs=0.01)
    # every completed intervention lasts exactly L steps
    runs = []
    for e in range(w):
        col = np.concatenate([[False], after[:, e], [False]]).astype(np.int8)
        starts = np.flatnonzero(np.diff(col) == 1)
        ends = np.flatnonzero(np.diff(col) == -1)
        complete = ends < after.shape[0]
        runs.extend((ends - starts)[complete])
    runs = np.array(runs)
    assert runs.size > 5000 and np.all(runs == length)


def test_schedule_evaluation_never_uses_dep():
    cfg = DEPConfig(intervention_proba=0.5, intervention_length=3)
    sched = DEPSchedule(cfg, steps_before_batches=10, rng=np.random.default_rng(0), num_envs=4)
    assert not _run_schedule(sched, 4, 10, 50, evaluation=True).any()
    mask = np.array([True, False, True, False])
    masks = _run_schedule(sched, 4, 10, 200, evaluation=mask)
    assert not masks[:, mask].any() and masks[:, ~mask].any()
    state = sched.state_dict()
    other = DEPSchedule(cfg, 10, np.random.default_rng(0), num_envs=4)
    other.load_state_dict(state)
    np.testing.assert_array_equal(other.since_switch, sched.since_switch)
