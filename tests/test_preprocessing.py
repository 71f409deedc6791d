"""Tests of analysis.preprocessing."""

import math

import numpy as np
import pytest

from analysis import preprocessing as P


def test_movement_window_gaussian():
    t = np.linspace(0, 1, 101)
    v = np.exp(-((t - 0.5) ** 2) / (2 * 0.1**2))
    on, off = P.movement_window(v)
    assert v[on] > 0.1 and v[on - 1] <= 0.1
    assert v[off] > 0.1 and v[off + 1] <= 0.1
    # exp(-x^2/2) = 0.1 at |x| = 2.146 sigma
    assert t[on] == pytest.approx(0.5 - 0.2146, abs=0.011)
    assert t[off] == pytest.approx(0.5 + 0.2146, abs=0.011)
    assert P.movement_window(v, threshold=0.5)[0] > on


def test_movement_window_no_offset_and_degenerate():
    v = np.linspace(0, 1, 20)
    assert P.movement_window(v) == (2, 19)
    with pytest.warns(P.PreprocessingWarning):
        assert P.movement_window(np.zeros(5)) == (0, 4)


def test_time_normalise_linear_signal():
    T = 37
    sig = np.c_[2.0 + 3.0 * np.arange(T), -np.arange(T)]  # (T, 2), linear in the index
    out = P.time_normalise(sig, num_points=100)
    assert out.shape == (100, 2)
    tau = np.linspace(0, 1, 100)
    np.testing.assert_allclose(out[:, 0], 2.0 + 3.0 * (T - 1) * tau, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], -(T - 1) * tau, atol=1e-12)
    # a window
    out = P.time_normalise(sig, 5, 25, num_points=11)
    np.testing.assert_allclose(out[:, 0], 2.0 + 3.0 * np.linspace(5, 25, 11), atol=1e-12)
    assert out[0, 0] == sig[5, 0] and out[-1, 0] == sig[25, 0]
    # (T,) and (T, a, b) shapes
    assert P.time_normalise(np.arange(10.0), num_points=4).shape == (4,)
    assert P.time_normalise(np.zeros((10, 2, 3)), num_points=5).shape == (5, 2, 3)


def test_time_normalise_errors_and_degenerate():
    with pytest.raises(ValueError):
        P.time_normalise(np.zeros(10), 5, 20)
    with pytest.raises(ValueError):
        P.time_normalise(np.zeros(10), num_points=1)
    with pytest.warns(P.PreprocessingWarning):
        out = P.time_normalise(np.arange(10.0), 3, 3, num_points=4)
    np.testing.assert_array_equal(out, [3.0] * 4)


def test_normalise_rollouts_different_lengths():
    rollouts = [np.c_[np.linspace(0, 1, n), np.linspace(1, 0, n)] for n in (12, 50, 300)]
    out = P.normalise_rollouts(rollouts, num_points=20)
    assert out.shape == (3, 20, 2)
    for row in out:
        np.testing.assert_allclose(row[:, 0], np.linspace(0, 1, 20), atol=1e-12)
    with pytest.raises(ValueError, match="expected"):
        P.normalise_rollouts([np.zeros((5, 2)), np.zeros((5, 3))])
    assert P.normalise_rollouts([], 10).shape == (0, 10)


def test_speed_integral():
    dt = 0.01
    v = np.full(101, 0.5)
    assert P.speed_integral(v, dt) == pytest.approx(0.5)
    t = np.arange(0, 1 + 1e-9, dt)
    assert P.speed_integral(np.sin(np.pi * t), dt) == pytest.approx(2 / np.pi, rel=1e-4)
    out = P.speed_integrals([v, v[:51]], dt)
    np.testing.assert_allclose(out, [0.5, 0.25])
    with pytest.warns(P.PreprocessingWarning):
        assert math.isnan(P.speed_integral([1.0], dt))
    with pytest.warns(P.PreprocessingWarning):
        assert math.isnan(P.speed_integral([1.0, np.nan], dt))


def test_remove_outliers_planted():
    rng = np.random.default_rng(0)
    values = rng.uniform(0.0, 1.0, 200)  # Tukey fences of U(0,1): about [-0.5, 1.5]
    planted = [3, 50, 120, 199]
    values[planted] = [5.0, -3.0, 10.0, 2.2]
    keep = P.remove_outliers(values)
    assert set(np.nonzero(~keep)[0]) == set(planted)
    # a wider fence keeps the 2.2
    keep3 = P.remove_outliers(values, factor=3.0)
    assert set(np.nonzero(~keep3)[0]) == {3, 50, 120}


def test_remove_outliers_literal_iqr_keeps_half():
    values = np.arange(101.0)
    keep = P.remove_outliers(values, method="iqr_literal")
    np.testing.assert_array_equal(np.nonzero(keep)[0], np.arange(25, 76))
    assert P.remove_outliers(values).all()


def test_remove_outliers_degenerate():
    with pytest.warns(P.PreprocessingWarning):
        keep = P.remove_outliers([1.0, np.nan, 1.0, 1.1])
    assert keep.tolist() == [True, False, True, True]
    with pytest.warns(P.PreprocessingWarning):
        assert P.remove_outliers([np.nan, np.nan]).tolist() == [False, False]
    with pytest.raises(ValueError):
        P.remove_outliers([1.0, 2.0], method="zscore")


def test_mean_of_kept_and_pipeline():
    data = np.array([[1.0, 2.0], [3.0, 4.0], [100.0, 100.0]])
    keep = np.array([True, True, False])
    np.testing.assert_allclose(P.mean_of_kept(data, keep), [2.0, 3.0])
    mean, std = P.mean_of_kept(data, keep, return_std=True)
    np.testing.assert_allclose(std, [1.0, 1.0])
    with pytest.warns(P.PreprocessingWarning):
        assert np.isnan(P.mean_of_kept(data, np.zeros(3, bool))).all()
    with pytest.raises(ValueError, match=r"\(N,\)"):
        P.mean_of_kept(data, np.ones(2, bool))

    # pipeline: 20 equal rollouts of different lengths plus one that wanders far
    dt = 0.01
    rollouts, speeds = [], []
    for n in range(40, 60):
        rollouts.append(np.c_[np.linspace(0, 1, n), np.zeros(n)])
        speeds.append(np.full(n, 1.0 / ((n - 1) * dt)))
    rollouts.append(np.c_[np.linspace(0, 1, 50), np.full(50, 9.0)])
    speeds.append(np.full(50, 30.0))
    mean, keep = P.mean_normalised_rollouts(rollouts, speeds, dt, num_points=10)
    assert keep[:-1].all() and not keep[-1]
    np.testing.assert_allclose(mean, np.c_[np.linspace(0, 1, 10), np.zeros(10)], atol=1e-12)
