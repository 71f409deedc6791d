"""Tests of analysis.figures: each function writes a non-empty PNG."""

import numpy as np
import pytest

from analysis import figures, metrics

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_MAGIC


def test_plot_frame():
    # model frame: +x down, +y forward -> plot (forward, up) = (y, -x)
    np.testing.assert_allclose(figures.to_plot_frame([0.5, 0.5]), [0.5, -0.5])
    np.testing.assert_allclose(figures.to_plot_frame([[0.5, 0.2, 0.0]], raw=True), [[0.5, 0.2]])
    with pytest.raises(ValueError):
        figures.to_plot_frame(np.zeros(4))


def test_figures_write_pngs(tmp_path):
    rng = np.random.default_rng(0)
    start, target = np.array([0.5, 0.5, 0.0]), np.array([-0.057, 0.795, 0.0])
    lam = np.linspace(0, 1, 60)[:, None]
    paths = [start + lam * (target - start) + 0.01 * rng.standard_normal((60, 3)) for _ in range(5)]
    out = figures.plot_hand_paths(
        paths,
        start,
        target,
        tmp_path / "a" / "paths.png",
        mean_path=np.mean(paths, axis=0),
        target_radius=0.0101,
    )
    assert _is_png(out)
    assert _is_png(figures.plot_hand_paths(paths, start, target, tmp_path / "raw.png", raw=True))

    t = np.linspace(0, 1, 100)
    speeds = np.exp(-((t - 0.45) ** 2) / (2 * 0.12**2))[None, :] * rng.uniform(0.8, 1.2, (6, 1))
    mean = speeds.mean(axis=0)
    fit = metrics.fit_gaussian_profile(mean, 1.0 / 99)
    assert _is_png(figures.plot_velocity_profiles(speeds, tmp_path / "vel.png", mean, fit))

    def burst(c, h=0.5):
        return h * np.exp(-((t - c) ** 2) / (2 * 0.08**2))

    act = np.c_[
        burst(0.2) + burst(0.75, 0.3), burst(0.45), burst(0.3), burst(0.6), burst(0.25), burst(0.5)
    ]
    assert _is_png(figures.plot_muscle_patterns(act, tmp_path / "muscles.png"))

    ids = np.repeat([2.0, 3.0, 4.0, 5.0], 10)
    mts = 0.3 + 0.1 * ids + 0.02 * rng.standard_normal(ids.size)
    assert _is_png(figures.plot_fitts(ids, mts, tmp_path / "fitts.png"))
    assert _is_png(
        figures.plot_fitts([2, 3, 4, 5], [0.5, 0.6, 0.7, 0.8], tmp_path / "f2.png", fit=(0.3, 0.1))
    )
