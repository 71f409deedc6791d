"""Tests of analysis.metrics on hand-computed and constructed cases."""

import math
import warnings

import numpy as np
import pytest

from analysis import metrics as M

T100 = np.linspace(0.0, 1.0, 100)


def burst(centre, width=0.08, height=0.5, t=T100):
    return height * np.exp(-((t - centre) ** 2) / (2 * width**2))


# ---------------------------------------------------------------- p_line


def test_straight_line_is_one_2d_and_3d():
    s, g = np.array([0.5, 0.5]), np.array([-0.057, 0.795])
    lam = np.linspace(0, 1, 50) ** 2  # uneven progress along the line
    path = s + lam[:, None] * (g - s)
    assert M.straight_line_r2(path, s, g) == pytest.approx(1.0, abs=1e-12)
    path3 = np.c_[path, np.zeros(50)]
    assert M.straight_line_r2(path3, np.r_[s, 0], np.r_[g, 0]) == pytest.approx(1.0, abs=1e-12)


def _arc(alpha, radius=1.0, n=20001):
    theta = np.linspace(-alpha, alpha, n)
    return np.c_[radius * np.sin(theta), radius * np.cos(theta)]


@pytest.mark.parametrize("alpha", [0.3, 0.8, 1.2])
def test_circular_arc_matches_closed_form(alpha):
    # Arc of radius R over angles [-alpha, alpha] (uniform in angle), chord from end to end.
    # Max deviation (sagitta) h = R (1 - cos alpha).  Perpendicular distance to the chord
    # d = R (cos th - cos alpha).  Continuum limits (per sample, R = 1):
    #   SS_res/N = E[cos^2] - 2 cos(a) sin(a)/a + cos^2(a),   E[cos^2] = 1/2 + sin(2a)/(4a)
    #   SS_tot/N = 1 - (sin(a)/a)^2
    path = _arc(alpha)
    a = alpha
    e_cos2 = 0.5 + math.sin(2 * a) / (4 * a)
    ss_res = e_cos2 - 2 * math.cos(a) * math.sin(a) / a + math.cos(a) ** 2
    ss_tot = 1 - (math.sin(a) / a) ** 2
    expected = 1 - ss_res / ss_tot
    got = M.straight_line_r2(path, path[0], path[-1])
    assert got == pytest.approx(expected, abs=2e-4)
    # sanity: the maximum deviation is the sagitta
    d = np.abs(path[:, 1] - math.cos(a))
    assert d.max() == pytest.approx(1 - math.cos(a), rel=1e-9)
    assert got < 1.0


def test_p_line_frame_independent():
    rng = np.random.default_rng(3)
    path = _arc(0.6, n=300) + 0.01 * rng.standard_normal((300, 2))
    s, g = path[0], path[-1]
    r0 = M.straight_line_r2(path, s, g)
    c, si = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -si], [si, c]])
    shift = np.array([3.0, -2.0])
    r1 = M.straight_line_r2(path @ rot.T + shift, rot @ s + shift, rot @ g + shift)
    assert r1 == pytest.approx(r0, abs=1e-12)
    # vertical line in this frame (a y-on-x regression would be undefined)
    vert = np.c_[np.zeros(10), np.linspace(0, 1, 10)]
    assert M.straight_line_r2(vert, vert[0], vert[-1]) == pytest.approx(1.0)


def test_p_line_segment_option():
    s, g = np.zeros(2), np.array([1.0, 0.0])
    path = np.c_[np.linspace(0, 1.5, 16), np.zeros(16)]  # overshoots along the line
    assert M.straight_line_r2(path, s, g) == pytest.approx(1.0)
    assert M.straight_line_r2(path, s, g, segment=True) < 1.0


def test_p_line_degenerate_and_shapes():
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.straight_line_r2(np.ones((5, 2)), [0, 0], [1, 1]))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.straight_line_r2(np.ones((1, 2)), [0, 0], [1, 1]))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.straight_line_r2(np.eye(2), [0, 0], [0, 0]))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.straight_line_r2([[0, 0], [np.nan, 1]], [0, 0], [1, 1]))
    with pytest.raises(ValueError, match=r"\(T, 2\) or \(T, 3\)"):
        M.straight_line_r2(np.zeros((5, 4)), np.zeros(4), np.ones(4))
    with pytest.raises(ValueError, match=r"\(2,\)"):
        M.straight_line_r2(np.zeros((5, 2)), np.zeros(3), np.ones(3))


# ---------------------------------------------------------------- v_bell


def test_gaussian_profile_r2_near_one_and_params():
    dt = 0.01
    t = np.arange(0, 1.2, dt)
    v = 0.8 * np.exp(-((t - 0.5) ** 2) / (2 * 0.1**2))
    fit = M.fit_gaussian_profile(v, dt)
    assert fit.valid and fit.r2 > 0.99
    assert fit.mu == pytest.approx(0.5, abs=1e-3)
    assert fit.sigma == pytest.approx(0.1, abs=1e-3)
    assert fit.v_peak == pytest.approx(0.8, rel=1e-3)
    assert v[fit.onset] > 0.08 and v[fit.onset - 1] <= 0.08
    assert v[fit.offset] > 0.08 and v[fit.offset + 1] <= 0.08
    assert M.bell_shape_r2(v, dt) == pytest.approx(fit.r2)
    # R^2 does not depend on dt
    assert M.bell_shape_r2(v, 1.0 / (len(v) - 1)) == pytest.approx(fit.r2, abs=1e-9)


def _split_normal(sigma_left, sigma_right, centre=0.4, n=201):
    s = np.linspace(0, 1, n)
    sig = np.where(s < centre, sigma_left, sigma_right)
    return s, np.exp(-((s - centre) ** 2) / (2 * sig**2))


def test_skewed_profile_lower_r2_bounded():
    dt = 0.005
    s, v = _split_normal(0.05, 0.15)
    fit = M.fit_gaussian_profile(v, dt)
    assert fit.valid
    # Upper bound: clearly not a Gaussian.
    assert fit.r2 < 0.95
    # Lower bound: least squares beats any hand-picked Gaussian, e.g. centred between the
    # two half-widths' centroid with the mean half-width.  Computed here independently.
    w = (v > 0.1) & True
    on = np.argmax(w)
    off = len(v) - 1 - np.argmax(w[::-1])
    tt, yy = s[on : off + 1], v[on : off + 1]
    guess = np.exp(-((tt - 0.48) ** 2) / (2 * 0.1**2))
    r2_guess = 1 - np.sum((yy - guess) ** 2) / np.sum((yy - yy.mean()) ** 2)
    assert fit.r2 >= r2_guess - 1e-9
    assert fit.r2 > 0.8
    # Monotonic in the skew.
    r2s = [M.bell_shape_r2(_split_normal(0.05, 0.05 * k)[1], dt) for k in (1, 1.5, 2, 3, 4)]
    assert r2s[0] > 0.999
    assert all(a > b for a, b in zip(r2s, r2s[1:]))


def test_profile_never_under_ten_percent_is_nan():
    s = np.linspace(0, 1, 101)
    ramp = 0.1 + s  # peak at the end: never falls after the peak (the paper's "pos" case)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the paper's "-" is an expected outcome: no warning
        fit = M.fit_gaussian_profile(ramp, 0.01)
        assert math.isnan(M.bell_shape_r2(ramp, 0.01))
    assert not fit.valid and fit.reason == "no_offset"
    high_start = 1.0 - 0.5 * s**2 + 0.3 * s  # starts above 10 % of its peak
    fit = M.fit_gaussian_profile(np.r_[high_start, high_start[::-1]], 0.01)
    assert not fit.valid and fit.reason == "no_onset"
    assert np.all(np.isnan(fit.evaluate([0.0, 1.0])))


def test_bell_degenerate_inputs():
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.bell_shape_r2(np.zeros(50), 0.01))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.bell_shape_r2([0.0, 1.0], 0.01))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.bell_shape_r2([0.0, 1.0, np.nan, 0.0], 0.01))
    with pytest.warns(M.MetricWarning):  # spike: two samples above 10 %
        assert math.isnan(M.bell_shape_r2([0, 0, 1.0, 0.9, 0, 0], 0.01))
    with pytest.raises(ValueError, match=r"\(T,\)"):
        M.bell_shape_r2(np.zeros((5, 2)), 0.01)
    with pytest.raises(ValueError):
        M.bell_shape_r2(np.zeros(5), 0.0)


# ---------------------------------------------------------------- u_triphasic

PATTERNS = {
    # name: (agonist, antagonist, expected number of phases)
    "monophasic": (0.05 + burst(0.3), 0.05 + 0 * T100, 1),
    "biphasic": (burst(0.25), burst(0.6), 2),
    "triphasic": (burst(0.2) + 0.6 * burst(0.75), burst(0.45), 3),
    "triphasic_tonic": (0.1 + burst(0.2) + 0.6 * burst(0.75), 0.2 + burst(0.45), 3),
    "co_contraction": (burst(0.4), 0.6 * burst(0.4), 1),
}


@pytest.mark.parametrize("noise", [0.0, 2e-4])
@pytest.mark.parametrize("name", sorted(PATTERNS))
def test_constructed_phase_patterns(name, noise):
    a, b, n_phases = PATTERNS[name]
    rng = np.random.default_rng(7)
    a = a + noise * rng.standard_normal(a.shape)
    b = b + noise * rng.standard_normal(b.shape)
    pattern = M.phase_changes(a, b)
    assert pattern.n_phases == n_phases, pattern
    assert pattern.phases[0] == 0  # the agonist leads
    assert len(pattern.change_indices) == n_phases - 1
    assert M.is_triphasic(a, b) == (n_phases >= 3)
    assert M.is_triphasic(a, b, order="given") == (n_phases >= 3)


def test_phase_change_locations():
    a, b, _ = PATTERNS["triphasic"]
    pattern = M.phase_changes(a, b)
    # changes during the hand-overs: between the first agonist and the antagonist peak,
    # and between the antagonist and the second agonist peak
    k1, k2 = pattern.change_indices
    assert 20 <= k1 <= 45 and 45 <= k2 <= 75


def test_strict_signs_break_under_noise_but_not_with_dead_band():
    a, b, _ = PATTERNS["biphasic"]
    rng = np.random.default_rng(7)
    a = a + 2e-4 * rng.standard_normal(100)
    b = b + 2e-4 * rng.standard_normal(100)
    assert M.phase_changes(a, b).n_phases == 2
    assert M.phase_changes(a, b, direction_tolerance=0.0).n_phases >= 3  # spurious phase


def test_larger_noise_needs_smoothing():
    a, b, _ = PATTERNS["triphasic"]
    rng = np.random.default_rng(1)
    a = a + 1e-3 * rng.standard_normal(100)
    b = b + 1e-3 * rng.standard_normal(100)
    assert M.phase_changes(a, b, smooth=5).n_phases == 3


def test_order_auto_versus_given():
    a, b, _ = PATTERNS["triphasic"]
    # antagonist-led pattern passed in the (flexor, extensor) order
    assert M.is_triphasic(b, a)  # auto: the leading muscle is inferred
    pattern = M.phase_changes(b, a)
    assert pattern.leader == 1 and pattern.phases == (1, 0, 1)
    assert not M.is_triphasic(b, a, order="given")


def test_abs_threshold_filters_small_exchanges():
    a, b, _ = PATTERNS["triphasic"]
    assert not M.is_triphasic(a * 1e-3, b * 1e-3)  # slopes under 1.5e-3 per sample
    assert M.is_triphasic(a * 1e-3, b * 1e-3, abs_threshold=0.0)


def test_triphasic_pairs_and_score():
    a_tri, b_tri, _ = PATTERNS["triphasic"]
    a_bi, b_bi, _ = PATTERNS["biphasic"]
    act = np.zeros((100, 6))
    cols = dict(zip(M.MUSCLES, range(6)))
    act[:, cols["SF"]], act[:, cols["SE"]] = a_bi, b_bi
    act[:, cols["EF"]], act[:, cols["EE"]] = a_tri, b_tri
    act[:, cols["BF"]], act[:, cols["BE"]] = a_tri, b_tri
    pairs = M.triphasic_pairs(act)
    assert pairs == {"S": False, "B": True, "E": True}
    assert M.triphasic_score(pairs) == 1 and sum(pairs.values()) == 2
    assert M.triphasic_score({"S": False, "B": False, "E": False}) == 0
    with pytest.raises(ValueError, match=r"\(T, 6\)"):
        M.triphasic_pairs(np.zeros((100, 5)))
    with pytest.raises(ValueError):
        M.triphasic_pairs(act, muscles=("a", "b", "c", "d", "e", "f"))


def test_phase_degenerate_inputs():
    with pytest.warns(M.MetricWarning):
        assert not M.is_triphasic([0.0, 1.0], [1.0, 0.0])
    with pytest.warns(M.MetricWarning):
        assert not M.is_triphasic(np.full(10, 0.3), np.full(10, 0.3))
    with pytest.warns(M.MetricWarning):
        assert not M.is_triphasic(np.r_[np.nan, np.ones(9)], np.ones(10))
    with pytest.raises(ValueError, match=r"\(T,\)"):
        M.phase_changes(np.zeros(10), np.zeros(11))


# ---------------------------------------------------------------- R_F


def test_fitts_exact_line():
    ids = np.array([2, 3, 4, 5], dtype=float)
    mts = 0.25 + 0.11 * ids
    assert M.fitts_correlation(ids, mts) == pytest.approx(1.0, abs=1e-12)
    a, b = M.fitts_fit(ids, mts)
    assert a == pytest.approx(0.25, abs=1e-12) and b == pytest.approx(0.11, abs=1e-12)
    assert M.fitts_correlation(ids, 1.0 - 0.1 * ids) == pytest.approx(-1.0)


def test_fitts_degenerate():
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.fitts_correlation([2], [0.5]))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.fitts_correlation([2, 3], [0.5, 0.6]))  # fewer than 3 points
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.fitts_correlation([2, 3, 4], [0.5, 0.5, 0.5]))
    with pytest.warns(M.MetricWarning):
        assert math.isnan(M.fitts_correlation([3, 3, 3], [0.5, 0.6, 0.7]))
    with pytest.warns(M.MetricWarning, match="dropping 1"):
        r = M.fitts_correlation([2, 3, 4, 5], [0.5, 0.6, np.nan, 0.8])
    assert r == pytest.approx(1.0)
    with pytest.warns(M.MetricWarning):
        a, b = M.fitts_fit([2], [0.5])
    assert math.isnan(a) and math.isnan(b)
    with pytest.raises(ValueError, match=r"\(N,\)"):
        M.fitts_correlation([2, 3, 4], [0.5, 0.6])
