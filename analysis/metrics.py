"""The four metrics of goal-oriented movement (paper, "Metrics for goal-oriented movements").

- ``p_line``: ``straight_line_r2`` -- R^2 of the hand path against the start-target line.
- ``v_bell``: ``bell_shape_r2`` -- R^2 of a Gaussian fitted to the speed profile between
  the 10 %-of-peak onset and offset (NaN = the paper's "-").
- ``u_triphasic``: ``phase_changes`` / ``is_triphasic`` / ``triphasic_pairs`` /
  ``triphasic_score`` -- agonist, antagonist, agonist sequence in an agonist-antagonist pair.
- ``R_F``: ``fitts_correlation`` (Pearson r of movement time against ID) and ``fitts_fit``.

All functions are pure.  Degenerate data (too short, constant, non-finite, a single point)
never raises: it warns with ``MetricWarning`` and returns NaN (or False / an empty pattern).
Wrong shapes raise ``ValueError`` naming the expected shape.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np
from scipy import optimize

from analysis.preprocessing import _window_around_peak

__all__ = [
    "MetricWarning",
    "MUSCLES",
    "PAIRS",
    "straight_line_r2",
    "GaussianFit",
    "fit_gaussian_profile",
    "bell_shape_r2",
    "PhasePattern",
    "phase_changes",
    "is_triphasic",
    "triphasic_pairs",
    "triphasic_score",
    "fitts_correlation",
    "fitts_fit",
]

MUSCLES = ("SF", "SE", "EF", "EE", "BF", "BE")
"""Muscle order of the action and of ``muscle_activation`` (see INTERFACES.md)."""

PAIRS: Dict[str, Tuple[str, str]] = {"S": ("SF", "SE"), "B": ("BF", "BE"), "E": ("EF", "EE")}
"""Agonist-antagonist pairs in the paper's figure order: monoarticular shoulder (S),
biarticular (B), monoarticular elbow (E); each listed (flexor, extensor)."""


class MetricWarning(UserWarning):
    """Warned when a metric's input is degenerate and a NaN / False is returned."""


def _warn(message: str) -> None:
    warnings.warn(message, MetricWarning, stacklevel=3)


# --------------------------------------------------------------------------------------------
# p_line
# --------------------------------------------------------------------------------------------


def straight_line_r2(path, start, target, segment: bool = False) -> float:
    """p_line: R^2 of the hand path against the straight line from start to target.

    Definition::

        u      = (target - start) / |target - start|
        d_i    = |(p_i - start) - ((p_i - start) . u) u|        perpendicular distance (m)
        R^2    = 1 - sum_i d_i^2 / sum_i |p_i - mean(p)|^2

    i.e. the line is the "model", the squared perpendicular distances are the residuals and
    the total sum of squares is the spread of the path about its centroid.  This is frame
    independent (invariant to rotations and translations of the path, start and target),
    unlike a regression of y on x, which is undefined for vertical paths.  R^2 = 1 for a path
    on the line; it can be negative for paths far from the line.

    Choice: by default the line is infinite (points beyond the target or behind the start
    count by their perpendicular distance only); ``segment=True`` measures the distance to
    the segment [start, target] instead (points beyond its ends count by their distance to
    the nearest end).

    Args:
      path: (T, 2) or (T, 3) hand positions, m (any frame, same as start/target).
      start, target: (2,) or (3,) positions matching the path's dimension, m.
      segment: distance to the segment instead of the infinite line.

    Returns:
      R^2 (float, dimensionless).  NaN with a warning when T < 2, any value is non-finite,
      start == target (no line), or the path is a single point (zero total spread).

    Raises:
      ValueError: path not (T, 2) / (T, 3), or start / target not of shape (D,).
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"path must have shape (T, 2) or (T, 3), got shape {p.shape}")
    dim = p.shape[1]
    s = np.asarray(start, dtype=float)
    g = np.asarray(target, dtype=float)
    for name, v in (("start", s), ("target", g)):
        if v.shape != (dim,):
            raise ValueError(
                f"{name} must have shape ({dim},) to match path (T, {dim}), got shape {v.shape}"
            )
    if p.shape[0] < 2:
        _warn(f"straight_line_r2: need at least 2 path samples, got {p.shape[0]}; NaN")
        return float("nan")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(s)) and np.all(np.isfinite(g))):
        _warn("straight_line_r2: non-finite values in path/start/target; NaN")
        return float("nan")
    direction = g - s
    length = float(np.linalg.norm(direction))
    if length == 0.0:
        _warn("straight_line_r2: start equals target, no line defined; NaN")
        return float("nan")
    u = direction / length
    rel = p - s
    along = rel @ u
    if segment:
        along = np.clip(along, 0.0, length)
    residual = rel - along[:, None] * u[None, :]
    ss_res = float(np.sum(residual**2))
    ss_tot = float(np.sum((p - p.mean(axis=0)) ** 2))
    if ss_tot == 0.0:
        _warn("straight_line_r2: the path does not move (zero spread); NaN")
        return float("nan")
    return 1.0 - ss_res / ss_tot


# --------------------------------------------------------------------------------------------
# v_bell
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GaussianFit:
    """Result of ``fit_gaussian_profile``.

    Attributes:
      valid: False when the fit was not possible (then mu, sigma, r2 are NaN).
      reason: why it is invalid ('' when valid), e.g. 'no_offset' for the paper's "-".
      v_peak: peak speed (the fixed amplitude), m/s.
      mu, sigma: fitted mean and standard deviation, s (time of the input, 0 at sample 0).
      onset, offset: inclusive sample indices of the fitted window.
      r2: coefficient of determination on the window samples.
      dt: sample interval, s.
    """

    valid: bool
    reason: str
    v_peak: float
    mu: float
    sigma: float
    onset: int
    offset: int
    r2: float
    dt: float

    @property
    def window_time(self) -> np.ndarray:
        """(offset - onset + 1,) sample times of the fitted window, s."""
        if self.offset < self.onset:
            return np.zeros(0)
        return np.arange(self.onset, self.offset + 1) * self.dt

    def evaluate(self, t) -> np.ndarray:
        """The fitted Gaussian ``v_peak * exp(-(t - mu)^2 / (2 sigma^2))`` at times t (s)."""
        t = np.asarray(t, dtype=float)
        if not self.valid:
            return np.full(t.shape, np.nan)
        return _gaussian(t, self.v_peak, self.mu, self.sigma)


def _gaussian(t, v_peak, mu, sigma):
    return v_peak * np.exp(-((t - mu) ** 2) / (2.0 * sigma**2))


def _invalid_fit(reason, v_peak=np.nan, onset=0, offset=-1, dt=np.nan):
    return GaussianFit(
        False, reason, float(v_peak), np.nan, np.nan, int(onset), int(offset), np.nan, float(dt)
    )


def fit_gaussian_profile(speed, dt: float, threshold: float = 0.1) -> GaussianFit:
    """Fit the paper's fixed-amplitude Gaussian to a speed profile (the v_bell fit).

    Algorithm:
      1. v_peak = max(speed) at the first peak sample k.
      2. Window: the maximal contiguous run of samples around k with
         ``speed > threshold * v_peak`` (the paper's ``v > 0.1 v_max``); onset and offset are
         its first and last samples (inclusive).  The profile must fall to or under the
         threshold both before and after the peak; if it does not on either side the fit is
         invalid (``reason`` 'no_onset' / 'no_offset'), which is the paper's "-" (its
         position-only agents, which pass through the target at speed).  A secondary peak
         separated from the main one by a dip under the threshold lies outside the window.
      3. Fit ``v(t) = v_peak * exp(-(t - mu)^2 / (2 sigma^2))`` with v_peak fixed and mu, sigma
         free by nonlinear least squares (``scipy.optimize.curve_fit``, trust-region
         reflective, like MATLAB ``fit``'s default) on the window samples, t = index * dt.
         Start: mu = time of the peak, sigma = window area / (v_peak sqrt(2 pi)); bounds:
         mu within one window length of the window, sigma in [span/1000, 10 span].
      4. R^2 = 1 - SSE / SST on the window samples, SST about their mean (MATLAB's
         'rsquare').  R^2 can be negative for very poor fits.
    R^2 does not depend on dt (a time scaling maps Gaussians to Gaussians); dt only sets the
    units of mu and sigma, so time-normalised profiles may use dt = 1 / (num_points - 1).

    Args:
      speed: (T,) tangential hand speed, m/s, non-negative.
      dt: sample interval, s (> 0).
      threshold: fraction of the peak defining onset and offset (default 0.1).

    Returns:
      GaussianFit.  Invalid (with a MetricWarning, except for the paper's "-" cases
      'no_onset' / 'no_offset', which are an expected outcome) for: fewer than 3 samples,
      non-finite samples, a peak <= 0, a window of fewer than 3 samples, or a failed fit.

    Raises:
      ValueError: speed not of shape (T,), or dt <= 0.
    """
    v = np.asarray(speed, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"speed must have shape (T,), got shape {v.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0 (s), got {dt}")
    if v.size < 3:
        _warn(f"fit_gaussian_profile: need at least 3 samples, got {v.size}; invalid")
        return _invalid_fit("too_short", dt=dt)
    if not np.all(np.isfinite(v)):
        _warn("fit_gaussian_profile: speed contains non-finite values; invalid")
        return _invalid_fit("non_finite", dt=dt)
    if np.any(v < 0):
        _warn(
            "fit_gaussian_profile: speed has negative samples (a signed velocity?); "
            "using it as given"
        )
    peak, onset, offset, falls_before, falls_after = _window_around_peak(v, threshold)
    v_peak = float(v[peak])
    if v_peak <= 0:
        _warn("fit_gaussian_profile: the speed is never positive; invalid")
        return _invalid_fit("no_movement", v_peak, dt=dt)
    if not falls_before:
        return _invalid_fit("no_onset", v_peak, onset, offset, dt)
    if not falls_after:
        return _invalid_fit("no_offset", v_peak, onset, offset, dt)
    y = v[onset : offset + 1]
    if y.size < 3:
        _warn(
            f"fit_gaussian_profile: only {y.size} samples above {threshold:g} of the peak; "
            "cannot fit two parameters; invalid"
        )
        return _invalid_fit("window_too_short", v_peak, onset, offset, dt)
    t = np.arange(onset, offset + 1) * dt
    span = (offset - onset + 1) * dt
    area = float(np.trapezoid(y, dx=dt))
    mu_bounds = (t[0] - span, t[-1] + span)
    sigma_bounds = (span / 1000.0, 10.0 * span)
    p0 = (
        float(np.clip(peak * dt, *mu_bounds)),
        float(np.clip(area / (v_peak * np.sqrt(2 * np.pi)), *sigma_bounds)),
    )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optimize.OptimizeWarning)
            (mu, sigma), _ = optimize.curve_fit(
                lambda tt, m, s: _gaussian(tt, v_peak, m, s),
                t,
                y,
                p0=p0,
                bounds=([mu_bounds[0], sigma_bounds[0]], [mu_bounds[1], sigma_bounds[1]]),
                method="trf",
                maxfev=10000,
            )
    except (RuntimeError, ValueError) as err:  # no convergence / numerical failure
        _warn(f"fit_gaussian_profile: the fit failed ({err}); invalid")
        return _invalid_fit("fit_failed", v_peak, onset, offset, dt)
    resid = y - _gaussian(t, v_peak, mu, sigma)
    sst = float(np.sum((y - y.mean()) ** 2))
    if sst == 0.0:
        _warn("fit_gaussian_profile: constant speed in the window; R^2 undefined; invalid")
        return _invalid_fit("constant_window", v_peak, onset, offset, dt)
    r2 = 1.0 - float(np.sum(resid**2)) / sst
    return GaussianFit(True, "", v_peak, float(mu), float(sigma), onset, offset, r2, float(dt))


def bell_shape_r2(speed, dt: float, threshold: float = 0.1) -> float:
    """v_bell: R^2 of the fixed-amplitude Gaussian fit of ``fit_gaussian_profile``.

    Args:
      speed: (T,) hand speed, m/s.  dt: sample interval, s.  threshold: onset/offset fraction.

    Returns:
      R^2 in (-inf, 1].  NaN means invalid; in particular NaN *without* a warning means the
      paper's "-": the profile never falls to 10 % of its peak before or after the peak (a
      degenerate input also gives NaN, with a MetricWarning).  Use ``fit_gaussian_profile``
      for the reason and the fitted parameters.
    """
    return fit_gaussian_profile(speed, dt, threshold).r2


# --------------------------------------------------------------------------------------------
# u_triphasic
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PhasePattern:
    """Phases of one agonist-antagonist pair, from ``phase_changes``.

    Attributes:
      phases: the muscle leading each phase in time order, 0 = first argument (agonist),
        1 = second argument (antagonist).  Consecutive entries always differ.  Empty for
        degenerate input.
      change_indices: for each phase after the first, the slope step k at which it starts
        (between samples k and k + 1 of the input).
      leader: muscle leading the first phase (0 or 1; -1 for degenerate input).
      delta_max: the largest slope difference over the exchange steps (NaN when there is
        none), per sample.
    """

    phases: Tuple[int, ...]
    change_indices: Tuple[int, ...]
    leader: int
    delta_max: float

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    @property
    def triphasic(self) -> bool:
        """True when a leader, other, leader sequence occurs (three or more phases)."""
        return len(self.phases) >= 3


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return x
    kernel = np.ones(window) / window
    padded = np.pad(x, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def phase_changes(
    agonist,
    antagonist,
    rel_threshold: float = 0.25,
    abs_threshold: float = 1.5e-3,
    direction_tolerance: float = 0.05,
    order: str = "auto",
    smooth: int = 1,
) -> PhasePattern:
    """Phases of an agonist-antagonist activation pair (the u_triphasic analysis).

    Paper: "evaluating if muscle activation slopes exchange directions and by the threshold
    Delta > 0.25 Delta_max and Delta > 1.5e-3 of difference between them. If this is the case,
    it is considered a new phase of muscle activation."  Exact algorithm used here:

      1. (optional) smooth both signals with a centred moving average of ``smooth`` samples
         (default 1 = none).
      2. Slopes per sample: ``sa = diff(a)``, ``sb = diff(b)`` (activation per sample of the
         given grid, normally the 100-point normalised time; ``abs_threshold`` is in these
         units, so it depends on the grid).
      3. Direction of a slope: +1 if ``s > eps``, -1 if ``s < -eps``, else 0 (flat), with
         ``eps = direction_tolerance * max(|sa|, |sb|)`` over the record (default 5 %).
         This dead band is this project's addition: without it a flat (or noisy) muscle has
         an arbitrary direction, and the relaxation of one muscle next to a flat partner
         would count as a new phase of the partner.  ``direction_tolerance=0`` gives the
         strict sign reading.
      4. Exchange steps: steps where the two directions are opposite and non-zero.  Each is
         labelled with the muscle that rises (0: agonist up / antagonist down; 1: antagonist
         up / agonist down).  ``Delta_k = |sa_k - sb_k|`` (the difference between the slopes);
         ``Delta_max`` = the largest Delta over the exchange steps.  An exchange step is
         significant if ``Delta_k > rel_threshold * Delta_max`` and ``Delta_k >
         abs_threshold``.
      5. The first phase is led by the ``leader``: with ``order='given'`` the first argument;
         with ``order='auto'`` (default) the muscle whose activation rises more from the
         first sample up to the first significant exchange step (the whole record if there is
         none; ties go to the first argument) -- which muscle of a flexor/extensor pair is the
         agonist depends on the reach direction and on gravity.
      6. Walk the significant exchange steps in time order; a step whose rising muscle is not
         the one leading the current phase starts a new phase (a phase change at that step).
    Thus an agonist burst followed by an antagonist burst (agonist falling while the
    antagonist rises) gives 2 phases; agonist, antagonist, agonist bursts give 3; simultaneous
    co-contraction (both up, then both down) never exchanges directions and gives 1.

    Args:
      agonist, antagonist: (T,) muscle activations (use activations, not commands), same T.
      rel_threshold, abs_threshold: the paper's 0.25 and 1.5e-3.
      direction_tolerance: dead band of step 3 as a fraction of the largest slope.
      order: 'auto' or 'given' (step 5).
      smooth: moving-average window in samples (odd or even, >= 1).

    Returns:
      PhasePattern.  Degenerate input (T < 3, non-finite values) warns and returns an empty
      pattern (no phases); two constant signals warn and return a single phase.

    Raises:
      ValueError: the signals are not both of shape (T,), or order is unknown.
    """
    a = np.asarray(agonist, dtype=float)
    b = np.asarray(antagonist, dtype=float)
    if a.ndim != 1 or b.ndim != 1 or a.shape != b.shape:
        raise ValueError(
            f"agonist and antagonist must both have shape (T,), got {a.shape} and {b.shape}"
        )
    if order not in ("auto", "given"):
        raise ValueError(f"order must be 'auto' or 'given', got {order!r}")
    if int(smooth) != smooth or smooth < 1:
        raise ValueError(f"smooth must be an integer >= 1, got {smooth}")
    empty = PhasePattern((), (), -1, float("nan"))
    if a.size < 3:
        _warn(f"phase_changes: need at least 3 samples, got {a.size}; no phases")
        return empty
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        _warn("phase_changes: non-finite activations; no phases")
        return empty
    a = _moving_average(a, int(smooth))
    b = _moving_average(b, int(smooth))
    sa, sb = np.diff(a), np.diff(b)
    scale = float(max(np.max(np.abs(sa)), np.max(np.abs(sb))))
    if scale == 0.0:
        _warn("phase_changes: both activations are constant; a single phase")
        return PhasePattern((0,), (), 0, float("nan"))
    eps = direction_tolerance * scale
    da = np.where(sa > eps, 1, np.where(sa < -eps, -1, 0))
    db = np.where(sb > eps, 1, np.where(sb < -eps, -1, 0))
    exchange = (da * db) < 0
    delta = np.abs(sa - sb)
    if exchange.any():
        delta_max = float(delta[exchange].max())
        significant = exchange & (delta > rel_threshold * delta_max) & (delta > abs_threshold)
    else:
        delta_max = float("nan")
        significant = exchange
    steps = np.nonzero(significant)[0]
    rising = np.where(da[steps] > 0, 0, 1)
    if order == "given":
        leader = 0
    else:
        end = int(steps[0]) + 1 if steps.size else a.size - 1
        rise_a = float(np.max(a[: end + 1]) - a[0])
        rise_b = float(np.max(b[: end + 1]) - b[0])
        leader = 1 if rise_b > rise_a else 0
    phases = [leader]
    changes = []
    for k, muscle in zip(steps, rising):
        if muscle != phases[-1]:
            phases.append(int(muscle))
            changes.append(int(k))
    return PhasePattern(tuple(phases), tuple(changes), leader, delta_max)


def is_triphasic(agonist, antagonist, **kwargs) -> bool:
    """u_triphasic of one pair: True when the phases of ``phase_changes`` (same keyword
    arguments) contain the sequence leader, other, leader -- agonist, antagonist, agonist
    bursts -- i.e. three or more phases ("occurs in a muscle pair": four or more phases also
    count).  With the default ``order='auto'`` the agonist is the muscle that rises first
    (see ``phase_changes`` step 5); ``order='given'`` requires the first argument to lead.

    Args:
      agonist, antagonist: (T,) activations.

    Returns:
      bool; False (with a warning) for degenerate input.
    """
    return phase_changes(agonist, antagonist, **kwargs).triphasic


def triphasic_pairs(activations, muscles: Sequence[str] = MUSCLES, **kwargs) -> Dict[str, bool]:
    """``is_triphasic`` for each agonist-antagonist pair of the arm.

    Pairs (``PAIRS``): S = (SF, SE) monoarticular shoulder, B = (BF, BE) biarticular,
    E = (EF, EE) monoarticular elbow, each passed as (flexor, extensor); with the default
    ``order='auto'`` the leading muscle is inferred from the data.

    Args:
      activations: (T, 6) muscle activations (time-normalised mean, columns in ``muscles``).
      muscles: the column names, default ``MUSCLES`` = ('SF','SE','EF','EE','BF','BE').
      **kwargs: passed to ``phase_changes``.

    Returns:
      {'S': bool, 'B': bool, 'E': bool}.

    Raises:
      ValueError: activations not (T, len(muscles)), or a pair muscle missing from muscles.
    """
    x = np.asarray(activations, dtype=float)
    muscles = tuple(muscles)
    if x.ndim != 2 or x.shape[1] != len(muscles):
        raise ValueError(
            f"activations must have shape (T, {len(muscles)}) with columns "
            f"{muscles}, got shape {x.shape}"
        )
    missing = [m for pair in PAIRS.values() for m in pair if m not in muscles]
    if missing:
        raise ValueError(f"muscles {muscles} lack {missing}; need {sorted(MUSCLES)}")
    col = {m: i for i, m in enumerate(muscles)}
    return {
        name: is_triphasic(x[:, col[ag]], x[:, col[an]], **kwargs)
        for name, (ag, an) in PAIRS.items()
    }


def triphasic_score(pairs: Mapping[str, bool]) -> int:
    """The cell's u_triphasic score: 1 if at least one pair is triphasic, else 0.

    The paper scores 1 "if the triphasic pattern occurs in a muscle pair"; its asterisk marks
    cells where "two or three muscle pairs" are triphasic, so an unmarked 1 means exactly one
    pair.  Report ``sum(pairs.values())`` beside the score to reproduce the asterisk (>= 2).
    """
    return int(any(bool(v) for v in pairs.values()))


# --------------------------------------------------------------------------------------------
# R_F
# --------------------------------------------------------------------------------------------


def _fitts_inputs(index_of_difficulty, movement_time, min_points: int, name: str):
    x = np.asarray(index_of_difficulty, dtype=float)
    y = np.asarray(movement_time, dtype=float)
    if x.ndim != 1 or y.ndim != 1 or x.shape != y.shape:
        raise ValueError(
            f"index_of_difficulty and movement_time must both have shape (N,), "
            f"got {x.shape} and {y.shape}"
        )
    finite = np.isfinite(x) & np.isfinite(y)
    if not finite.all():
        _warn(f"{name}: dropping {int((~finite).sum())} non-finite (ID, MT) pairs")
        x, y = x[finite], y[finite]
    if x.size < min_points:
        _warn(f"{name}: need at least {min_points} (ID, MT) points, got {x.size}; NaN")
        return None
    if np.ptp(x) == 0:
        _warn(f"{name}: all IDs are equal; NaN")
        return None
    return x, y


def fitts_correlation(index_of_difficulty, movement_time, min_points: int = 3) -> float:
    """R_F: Pearson correlation coefficient of movement time against index of difficulty.

    Definition: r = cov(ID, MT) / (std(ID) std(MT)) over the N points.  In this project the
    points are one per agent (ID), MT being the agent's mean movement time over its kept
    evaluation rollouts (the paper's "average movement time" dots); per-rollout points can be
    passed too (IDs repeat).

    Args:
      index_of_difficulty: (N,) ID = log2(D / W + 1), bits.
      movement_time: (N,) MT, s.
      min_points: fewest finite points to compute r (default 3; with 2, r is trivially +-1).

    Returns:
      r in [-1, 1].  NaN with a warning for fewer than ``min_points`` finite points, constant
      IDs or constant MTs.  Non-finite pairs are dropped with a warning.
    """
    data = _fitts_inputs(index_of_difficulty, movement_time, min_points, "fitts_correlation")
    if data is None:
        return float("nan")
    x, y = data
    if np.ptp(y) == 0:
        _warn("fitts_correlation: all movement times are equal; NaN")
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def fitts_fit(index_of_difficulty, movement_time, min_points: int = 2) -> Tuple[float, float]:
    """Fitts's law by ordinary least squares: MT = a + b * ID.

    Args:
      index_of_difficulty: (N,) bits.  movement_time: (N,) s.
      min_points: fewest finite points (default 2).

    Returns:
      (a, b): intercept a in s, slope b in s/bit.  (NaN, NaN) with a warning for too few
      finite points or constant IDs; non-finite pairs are dropped with a warning.
    """
    data = _fitts_inputs(index_of_difficulty, movement_time, min_points, "fitts_fit")
    if data is None:
        return float("nan"), float("nan")
    x, y = data
    b, a = np.polyfit(x, y, 1)
    return float(a), float(b)
