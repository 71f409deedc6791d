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
    got = M.straight_line_r2(path, path[0], path[-1], reading="line")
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
    assert M.straight_line_r2(path, s, g, reading="line") == pytest.approx(1.0)
    assert M.straight_line_r2(path, s, g, segment=False) == pytest.approx(1.0)
    assert M.straight_line_r2(path, s, g, segment=True) < 1.0
    assert M.straight_line_r2(path, s, g, reading="segment") < 1.0
    with pytest.raises(ValueError, match="reading"):
        M.straight_line_r2(path, s, g, reading="chord")
    with pytest.raises(ValueError, match="target_radius"):
        M.straight_line_r2(path, s, g, target_radius=-0.1)


def _min_jerk(n):
    tau = np.linspace(0.0, 1.0, n)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def _reference_paths():
    """Start (0, 0), target (1, 0), 100 samples with minimum-jerk timing."""
    s = _min_jerk(100)
    straight = np.c_[s, 0 * s]
    arc = np.c_[s, 0.2 * np.sin(np.pi * s)]  # a bow of 20 % of D
    k = 30  # approach to 0.1 before the target, then 1.5 turns of radius 0.1 around it
    head = np.c_[0.9 * _min_jerk(k), np.zeros(k)]
    phase = np.linspace(0.0, 3 * np.pi, 100 - k + 1)[1:]
    orbit = np.vstack([head, np.c_[1 - 0.1 * np.cos(phase), -0.1 * np.sin(phase)]])
    k = 40  # straight to 0.8 of the way, then at rest
    short = np.vstack([np.c_[0.8 * _min_jerk(k), np.zeros(k)], np.tile([0.8, 0.0], (60, 1))])
    slow = np.c_[s**3, 0 * s]  # straight, other timing
    return dict(straight=straight, arc=arc, orbit=orbit, short=short, slow=slow)


def test_p_line_reference_paths_do_not_reward_paths_that_miss():
    paths = _reference_paths()
    s, g = np.zeros(2), np.array([1.0, 0.0])
    score = {k: M.straight_line_r2(p, s, g) for k, p in paths.items()}
    line = {k: M.straight_line_r2(p, s, g, reading="line") for k, p in paths.items()}
    # the infinite-line form: an orbit and a stop-short path score at least as high as a
    # reaching arc (the flaw); the default does not
    assert line["short"] == pytest.approx(1.0) and line["orbit"] > line["arc"]
    assert score["straight"] == pytest.approx(1.0) and score["slow"] == pytest.approx(1.0)
    assert score["orbit"] < score["arc"] < score["straight"]
    assert score["short"] < score["arc"]
    # for a reaching path the readings agree within a few hundredths
    assert score["arc"] == pytest.approx(line["arc"], abs=0.03)
    for reading in ("segment", "two_way"):
        assert M.straight_line_r2(paths["arc"], s, g, reading=reading) == pytest.approx(
            line["arc"], abs=0.06
        )
    # stop-short by 0.2: the last sample is predicted at the target, residual 0.2 m
    ss_tot = np.sum((paths["short"] - paths["short"].mean(0)) ** 2)
    resid = paths["short"][:, 0] * 0.25  # covered fraction c = x / 0.8, model at c * 1
    assert score["short"] == pytest.approx(1 - np.sum(resid**2) / ss_tot, rel=1e-9)


def test_p_line_target_disc():
    s, g = np.zeros(2), np.array([1.0, 0.0])
    t = _min_jerk(100)
    to_edge = np.c_[0.9 * t, 0 * t]  # a straight reach that stops on a 0.1 tolerance's edge
    x = to_edge[:, 0]  # charged for the 0.1 to the centre: model x / 0.9, residual x / 9
    expected = 1 - np.sum((x / 9) ** 2) / np.sum((x - x.mean()) ** 2)
    assert M.straight_line_r2(to_edge, s, g) == pytest.approx(expected, rel=1e-9)
    assert expected < 0.97
    assert M.straight_line_r2(to_edge, s, g, target_radius=0.1) == pytest.approx(1.0)
    short = np.c_[0.85 * t, 0 * t]  # 5 cm outside the disc
    r = M.straight_line_r2(short, s, g, target_radius=0.1)
    assert r < 1.0 and r > M.straight_line_r2(short, s, g)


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
    assert M.phase_changes(a, b, method="slopes").n_phases == 2
    # strict signs: a spurious phase; the burst reading has no dead band to get wrong
    assert M.phase_changes(a, b, method="slopes", direction_tolerance=0.0).n_phases >= 3
    assert M.phase_changes(a, b, direction_tolerance=0.0).n_phases == 2


def test_larger_noise_needs_smoothing():
    a, b, _ = PATTERNS["triphasic"]
    rng = np.random.default_rng(1)
    a = a + 1e-3 * rng.standard_normal(100)
    b = b + 1e-3 * rng.standard_normal(100)
    assert M.phase_changes(a, b, smooth=5).n_phases == 3


ROBUST_PATTERNS = {
    # name: (agonist, antagonist, label); peaks 0.5, noise below is 0.2 % of the peak
    "biphasic": (burst(0.25), burst(0.6), "F-E"),
    "triphasic": (burst(0.2) + 0.6 * burst(0.75), burst(0.45), "F-E-F"),
    "extensor_led": (burst(0.45), burst(0.2) + 0.6 * burst(0.75), "E-F-E"),
    "biphasic_late_wiggle": (burst(0.25) + 0.02 * burst(0.8, 0.03), burst(0.55), "F-E"),
    "saturated_co_contraction": (np.clip(T100 / 0.1, 0, 1), np.clip(T100 / 0.1, 0, 1), "none"),
    "co_contraction_unequal": (burst(0.4), 0.6 * burst(0.4), "F"),
}


@pytest.mark.parametrize("name", sorted(ROBUST_PATTERNS))
def test_burst_reading_is_robust_to_noise_smoothing_and_dead_band(name):
    a, b, label = ROBUST_PATTERNS[name]
    peak = max(a.max(), b.max())
    for seed in range(10):
        rng = np.random.default_rng(seed)
        na = a + 0.002 * peak * rng.standard_normal(a.shape)
        nb = b + 0.002 * peak * rng.standard_normal(b.shape)
        for smooth in (1, 3, 4, 5):
            for band in (0.02, 0.05, 0.10):
                pattern = M.phase_changes(na, nb, smooth=smooth, direction_tolerance=band)
                assert pattern.label == label, (seed, smooth, band, pattern)
                assert pattern.triphasic == (label.count("-") == 2)


def test_slope_reading_flips_where_the_burst_reading_does_not():
    # the knife edges the burst reading removes: noise of 0.2 % of the peak, or a dead band
    # of 2 % instead of 5 %, turns the slope reading's biphasic pattern triphasic
    a, b, _ = ROBUST_PATTERNS["biphasic_late_wiggle"]
    assert M.phase_changes(a, b, method="slopes").label == "F-E"
    flips = {0.02: 0, 0.05: 0, "bursts": 0}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        na, nb = a + 1e-3 * rng.standard_normal(100), b + 1e-3 * rng.standard_normal(100)
        for band in (0.02, 0.05):
            pattern = M.phase_changes(na, nb, method="slopes", direction_tolerance=band)
            flips[band] += pattern.n_phases >= 3
        flips["bursts"] += M.phase_changes(na, nb).label != "F-E"
    assert flips[0.02] == 20 and flips[0.05] >= 10 and flips["bursts"] == 0


@pytest.mark.parametrize("method", M.PHASE_METHODS)
def test_oscillation_is_reported_not_triphasic(method):
    square = (np.sin(2 * np.pi * 4.5 * T100) > 0).astype(float)  # 9 half-periods, saturated
    pattern = M.phase_changes(square, 1.0 - square, method=method)
    assert pattern.n_phases == 9 and pattern.oscillating
    assert pattern.label == "oscillating (9)" and not pattern.triphasic
    literal = M.phase_changes(square, 1.0 - square, method=method, max_phases=None)
    assert literal.triphasic and literal.label == "-".join("FE" * 5)[:17]
    # a closing antagonist burst after the triphasic pattern is 4 phases, still triphasic
    a = burst(0.15) + 0.6 * burst(0.55)
    b = burst(0.35) + 0.6 * burst(0.8)
    four = M.phase_changes(a, b, method=method)
    assert four.label == "F-E-F-E" and four.triphasic


def test_burst_change_indices_at_the_hand_overs():
    a, b, _ = ROBUST_PATTERNS["triphasic"]
    pattern = M.phase_changes(a, b)
    k1, k2 = pattern.change_indices  # where a - b crosses the middle of each swing
    d = a - b
    assert abs(d[k1] - 0.5 * (d.max() + d.min())) < 0.05 or 28 <= k1 <= 36
    assert 28 <= k1 <= 36 and 52 <= k2 <= 65
    assert pattern.leader == 0 and pattern.delta_max == pytest.approx(np.ptp(d), rel=0.01)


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


def test_reach_time_is_the_last_entry_into_the_target_disc():
    # Distances to the target 0.5, 0.3, 0.05, 0.2, 0.04, 0.03 m along x: inside a 0.1 m disc
    # at samples 2, 4 and 5, so the hand stays inside from sample 4 on.
    x = np.array([0.5, 0.3, 0.05, 0.2, 0.04, 0.03])
    path = np.stack([x, np.zeros_like(x)], axis=1)
    assert M.reach_time(path, np.zeros(2), 0.1, 0.01) == pytest.approx(0.04)
    assert M.reach_time(path, np.zeros(2), 0.25, 0.01) == pytest.approx(0.02)  # in from 0.2 m
    assert M.reach_time(path, np.zeros(2), 1.0, 0.01) == 0.0  # inside from the start
    # The disc is a circle around the target (norm over both coordinates), not a box.
    diagonal = np.array([[0.08, 0.08], [0.05, 0.05]])
    assert M.reach_time(diagonal, np.zeros(2), 0.1, 0.5) == pytest.approx(0.5)
    with pytest.warns(M.MetricWarning, match="does not end inside"):
        assert math.isnan(M.reach_time(path, np.zeros(2), 0.02, 0.01))
    with pytest.raises(ValueError, match=r"\(T, k\)"):
        M.reach_time(x, np.zeros(2), 0.1, 0.01)


def test_v_bell_validity_margin():
    t = np.arange(100) * 0.01  # the peak at t = 0.3 is sample 30
    dip = 0.366  # m/s, the deepest dip after the peak; threshold 0.1 * 3.78 = 0.378 m/s
    v = 3.78 * np.exp(-((t - 0.3) ** 2) / (2 * 0.08**2))
    v = np.maximum(v, np.where(t > 0.3, dip, 0.0))
    fit = M.fit_gaussian_profile(v, dt=0.01)
    assert fit.valid and fit.threshold_speed == pytest.approx(0.378)
    assert fit.dip_before == pytest.approx(v[:30].min()) and fit.dip_after == pytest.approx(dip)
    assert fit.margin_after == pytest.approx(0.012) and fit.margin == pytest.approx(0.012)
    assert fit.margin_before == pytest.approx(0.378 - v[0])
    # 2 cm/s higher and the same profile is the paper's "-", by a margin of -0.008 m/s
    invalid = M.fit_gaussian_profile(np.maximum(v, np.where(t > 0.3, 0.386, 0.0)), dt=0.01)
    assert not invalid.valid and invalid.reason == "no_offset"
    assert invalid.margin == pytest.approx(-0.008)
