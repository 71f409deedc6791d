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


def _png_size(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def _texts(fig):
    out = []
    for ax in fig.axes:
        out += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        out += [t.get_text() for t in ax.texts]
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return out


def test_figures_on_a_synthetic_rollout_set(tmp_path):
    rng = np.random.default_rng(1)
    start, target = np.array([0.5, 0.5, 0.0]), np.array([-0.057, 0.795, 0.0])
    lam = np.linspace(0, 1, 100)[:, None]
    paths = [
        start + lam * (target - start) + 0.005 * rng.standard_normal((100, 3)) for _ in range(4)
    ]
    kw = dict(mean_path=np.mean(paths, axis=0), target_radius=0.045, movement_time=(0.42, 0.03))
    out = figures.plot_hand_paths(paths, start, target, tmp_path / "paths.png", **kw)
    assert _png_size(out) == (500, 450)
    texts = _texts(figures.hand_paths_figure(paths, start, target, **kw))
    assert "forward of the shoulder (m)" in texts and "up from the shoulder (m)" in texts
    assert "shoulder" in texts and "MT 0.420 ± 0.030 s" in texts

    t = np.linspace(0, 1, 100)
    speeds = (
        1.2 * np.exp(-((t - 0.45) ** 2) / (2 * 0.1**2))[None, :] * rng.uniform(0.9, 1.1, (4, 1))
    )
    fit = metrics.fit_gaussian_profile(speeds.mean(0), 1.0 / 99)
    out = figures.plot_velocity_profiles(speeds, tmp_path / "v.png", fit=fit, movement_time=0.42)
    assert _png_size(out) == (500, 420)
    fig = figures.velocity_profiles_figure(speeds, fit=fit, movement_time=0.42)
    texts = _texts(fig)
    level = [x for x in texts if x.startswith("10% of peak")]
    assert level == [f"10% of peak = {fit.threshold_speed:.3f} m/s (margin {fit.margin:+.3f} m/s)"]
    assert "window" in texts and any(x.startswith("Gaussian fit, R²=") for x in texts)
    top = [c for c in fig.axes[0].child_axes]
    assert top and top[0].get_xlabel() == "time (s), mean movement time 0.420 s"

    def burst(c, h=0.5):
        return h * np.exp(-((t - c) ** 2) / (2 * 0.08**2))

    act = np.c_[
        burst(0.2) + 0.6 * burst(0.75), burst(0.45), burst(0.3), burst(0.6), burst(0.25), burst(0.5)
    ]
    out = figures.plot_muscle_patterns(act, tmp_path / "m.png", title="cell", movement_time=0.42)
    assert _png_size(out) == (500, 680)
    texts = _texts(figures.muscle_patterns_figure(act, title="cell"))
    assert "S: F-E-F (3 phases), triphasic" in texts and "E: F-E (2 phases)" in texts

    ids = np.array([2, 2, 3, 3, 4, 4, 5, 5], float)
    mts = 0.2 + 0.1 * ids + np.tile([-0.01, 0.01], 4)
    out = figures.plot_fitts(ids, mts, tmp_path / "f.png", title="baseline, pos")
    assert _png_size(out) == (500, 400)
    texts = _texts(figures.fitts_figure(ids, mts))
    assert "MT = 0.200 s + 0.100 s/bit · ID, R_F = 1.000" in texts
