"""The four metrics of goal-oriented movement (paper, "Metrics for goal-oriented movements").

- ``p_line``: ``straight_line_r2`` -- R^2 of the hand path against the start-target segment,
  both ways (the path near the segment, the segment covered by the path).
- ``v_bell``: ``bell_shape_r2`` -- R^2 of a Gaussian fitted to the speed profile between
  the 10 %-of-peak onset and offset (NaN = the paper's "-").
- ``u_triphasic``: ``phase_changes`` / ``is_triphasic`` / ``pair_patterns`` /
  ``triphasic_pairs`` / ``triphasic_score`` -- agonist, antagonist, agonist bursts in an
  agonist-antagonist pair (burst reading by default, the exact-slope reading as an option).
- ``R_F``: ``fitts_correlation`` (Pearson r of movement time against ID) and ``fitts_fit``;
  ``reach_time`` splits a rollout's movement time into reaching the target and stopping in it.

All functions are pure.  Degenerate data (too short, constant, non-finite, a single point)
never raises: it warns with ``MetricWarning`` and returns NaN (or False / an empty pattern).
Wrong shapes raise ``ValueError`` naming the expected shape.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from scipy import optimize

from analysis.preprocessing import _window_around_peak

__all__ = [
    "MetricWarning",
    "MUSCLES",
    "PAIRS",
    "P_LINE_READINGS",
    "straight_line_r2",
    "GaussianFit",
    "fit_gaussian_profile",
    "bell_shape_r2",
    "PHASE_METHODS",
    "MAX_TRIPHASIC_PHASES",
    "PhasePattern",
    "phase_changes",
    "pair_patterns",
    "is_triphasic",
    "triphasic_pairs",
    "triphasic_score",
    "fitts_correlation",
    "fitts_fit",
    "reach_time",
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


P_LINE_READINGS = ("arc_length", "two_way", "segment", "line")
"""Readings of p_line accepted by ``straight_line_r2`` (default first)."""


def _distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(M,) distance (m) of each of M points to the nearest segment of a (T, D) polyline."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    length2 = np.sum(ab**2, axis=1)
    safe = np.where(length2 > 0, length2, 1.0)
    out = np.empty(points.shape[0])
    # Chunks bound the (chunk, T) work arrays: long paths would otherwise need M x T memory.
    chunk = max(1, 2_000_000 // max(1, a.shape[0]))
    for i in range(0, points.shape[0], chunk):
        rel = points[i : i + chunk, None, :] - a[None, :, :]
        t = np.clip(np.sum(rel * ab[None], axis=2) / safe, 0.0, 1.0)
        t = np.where(length2 > 0, t, 0.0)
        gap = rel - t[..., None] * ab[None]
        out[i : i + chunk] = np.sqrt(np.min(np.sum(gap**2, axis=2), axis=1))
    return out


def straight_line_r2(
    path, start, target, reading: str = "arc_length", target_radius: float = 0.0, segment=None
) -> float:
    """p_line: R^2 of the hand path against the straight movement from start to target.

    The paper's R^2 reading: the straight start-target movement is the "model", squared
    distances to it are the residuals, and the spread of the path about its centroid is the
    total sum of squares, ``SS_path = sum_i |p_i - mean(p)|^2`` (frame independent, unlike a
    regression of y on x, which is undefined for vertical paths).  ``L = |target - start|``::

        arc_length: (default) sample i has covered the fraction c_i = (path length up to p_i)
                    / (total path length) of its path; the straight movement puts it at
                    m_i = start + c_i (target - start); d_i = |p_i - m_i|
        two_way:    the segment form below plus the reverse direction: M = T points q_j
                    spaced evenly on the segment, e_j = distance of q_j to the path polyline,
                    residual sum_i d_i^2 + sum_j e_j^2 over SS_path + SS_segment
        segment:    d_i = distance of p_i to the segment [start, target] (points past its
                    ends count by their distance to the nearest end)
        line:       d_i = distance of p_i to the infinite line through start and target
        R^2 = 1 - sum_i d_i^2 / SS_path

    Why ``arc_length`` is the default: the distance forms only ask whether the path stays near
    the line, so a path that stops short of the target, or reaches along the line and then
    orbits it, scores as high as (``line``: higher than) one that reaches -- the total sum of
    squares grows with travel along the line while the residual does not, and ``two_way``
    charges the uncovered part of the segment only quadratically (a few hundredths).  Matching
    the path to the straight movement by the fraction of length covered makes a path's end
    miss its residual (the last sample is predicted at the target), and any length spent off
    the straight movement (an orbit, a detour, a return) delays every later prediction.  A
    straight path that ends at the target scores 1 at any speed profile (timing plays no
    part); for paths that reach, the readings agree within a few hundredths (docs/design.md,
    Analysis: the reference-path table of ``tools/metric_readings.py``).

    The target is a disc when ``target_radius`` (m, the cell's position tolerance) is given:
    the straight movement then ends at the point of the disc nearest to the path's end (the
    path's end itself when it lies inside), since a reach ends wherever it enters the
    tolerance -- a position-only agent's success is its first sample inside the disc, up to
    a radius (10.5 cm at ID 2) away from the centre.  A path that stops outside the disc is
    charged for the remaining gap; with the default radius 0 the line runs to the centre.

    Args:
      path: (T, 2) or (T, 3) hand positions, m (any frame, same as start/target).
      start, target: (2,) or (3,) positions matching the path's dimension, m.
      reading: one of ``P_LINE_READINGS``.
      target_radius: radius of the target disc, m (>= 0).
      segment: deprecated boolean form of ``reading`` (True = 'segment', False = 'line').

    Returns:
      R^2 (float, dimensionless); 1 for a path on the segment from start to target (and, in
      the 'line' form, for any path on the line); it can be negative for paths far from it.
      NaN with a warning when T < 2, any value is non-finite, start == target (no line), or
      the path is a single point (zero total spread).

    Raises:
      ValueError: path not (T, 2) / (T, 3), start / target not of shape (D,), or an unknown
        reading.
    """
    if segment is not None:
        reading = "segment" if segment else "line"
    if reading not in P_LINE_READINGS:
        raise ValueError(f"reading must be one of {P_LINE_READINGS}, got {reading!r}")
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
    if not target_radius >= 0:
        raise ValueError(f"target_radius must be >= 0 (m), got {target_radius}")
    miss = p[-1] - g
    gap = float(np.linalg.norm(miss))
    if target_radius > 0 and gap > 0:
        g = g + miss * min(1.0, target_radius / gap)
    direction = g - s
    length = float(np.linalg.norm(direction))
    if length == 0.0:
        _warn("straight_line_r2: start equals target, no line defined; NaN")
        return float("nan")
    u = direction / length
    rel = p - s
    along = rel @ u
    if reading != "line":
        along = np.clip(along, 0.0, length)
    residual = rel - along[:, None] * u[None, :]
    ss_res = float(np.sum(residual**2))
    ss_tot = float(np.sum((p - p.mean(axis=0)) ** 2))
    if ss_tot == 0.0:
        _warn("straight_line_r2: the path does not move (zero spread); NaN")
        return float("nan")
    if reading == "arc_length":
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        covered = np.concatenate([[0.0], np.cumsum(steps)])
        model = s + (covered / covered[-1])[:, None] * direction[None, :]
        return 1.0 - float(np.sum((p - model) ** 2)) / ss_tot
    if reading == "two_way":
        m = p.shape[0]
        q = s + np.linspace(0.0, 1.0, m)[:, None] * direction[None, :]
        ss_res += float(np.sum(_distance_to_polyline(q, p) ** 2))
        ss_tot += float(np.sum((q - q.mean(axis=0)) ** 2))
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
      threshold: the onset/offset fraction of the peak (the paper's 0.1).
      dip_before, dip_after: the lowest speed before / after the peak sample, m/s (NaN when
        the peak is the first / last sample).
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
    threshold: float = 0.1
    dip_before: float = float("nan")
    dip_after: float = float("nan")

    @property
    def threshold_speed(self) -> float:
        """The onset/offset level ``threshold * v_peak``, m/s."""
        return self.threshold * self.v_peak

    @property
    def margin_before(self) -> float:
        """``threshold_speed - dip_before``, m/s: >= 0 when the speed falls to the threshold
        before the peak (by this much), < 0 when it stays this far above it (NaN: no
        sample before the peak)."""
        return self.threshold_speed - self.dip_before

    @property
    def margin_after(self) -> float:
        """``threshold_speed - dip_after``, m/s (see ``margin_before``)."""
        return self.threshold_speed - self.dip_after

    @property
    def margin(self) -> float:
        """The smaller side margin, m/s: how far the validity decision is from flipping
        (< 0: invalid, the paper's "-"; NaN when either side has no sample)."""
        return min(self.margin_before, self.margin_after)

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


def _invalid_fit(reason, v_peak=np.nan, onset=0, offset=-1, dt=np.nan, threshold=0.1, dips=None):
    dips = (np.nan, np.nan) if dips is None else dips
    return GaussianFit(
        False,
        reason,
        float(v_peak),
        np.nan,
        np.nan,
        int(onset),
        int(offset),
        np.nan,
        float(dt),
        float(threshold),
        float(dips[0]),
        float(dips[1]),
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

    The validity margins (``GaussianFit.margin_before`` / ``margin_after`` / ``margin``, m/s)
    say how far the deepest dip on each side of the peak is under the threshold speed: a
    margin of a few hundredths of the peak means the "-" / valid decision rests on it.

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
    dips = (
        float(v[:peak].min()) if peak > 0 else float("nan"),
        float(v[peak + 1 :].min()) if peak < v.size - 1 else float("nan"),
    )
    if v_peak <= 0:
        _warn("fit_gaussian_profile: the speed is never positive; invalid")
        return _invalid_fit("no_movement", v_peak, dt=dt, threshold=threshold, dips=dips)
    if not falls_before:
        return _invalid_fit("no_onset", v_peak, onset, offset, dt, threshold, dips)
    if not falls_after:
        return _invalid_fit("no_offset", v_peak, onset, offset, dt, threshold, dips)
    y = v[onset : offset + 1]
    if y.size < 3:
        _warn(
            f"fit_gaussian_profile: only {y.size} samples above {threshold:g} of the peak; "
            "cannot fit two parameters; invalid"
        )
        return _invalid_fit("window_too_short", v_peak, onset, offset, dt, threshold, dips)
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
        return _invalid_fit("fit_failed", v_peak, onset, offset, dt, threshold, dips)
    resid = y - _gaussian(t, v_peak, mu, sigma)
    sst = float(np.sum((y - y.mean()) ** 2))
    if sst == 0.0:
        _warn("fit_gaussian_profile: constant speed in the window; R^2 undefined; invalid")
        return _invalid_fit("constant_window", v_peak, onset, offset, dt, threshold, dips)
    r2 = 1.0 - float(np.sum(resid**2)) / sst
    return GaussianFit(
        True,
        "",
        v_peak,
        float(mu),
        float(sigma),
        onset,
        offset,
        r2,
        float(dt),
        float(threshold),
        *dips,
    )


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


PHASE_METHODS = ("bursts", "slopes")
"""Readings of u_triphasic accepted by ``phase_changes`` (default first)."""

MAX_TRIPHASIC_PHASES = 4
"""More phases than this are a sustained oscillation, reported as such, not as triphasic."""


@dataclasses.dataclass(frozen=True)
class PhasePattern:
    """Phases of one agonist-antagonist pair, from ``phase_changes``.

    Attributes:
      phases: the muscle leading each phase in time order, 0 = first argument (agonist),
        1 = second argument (antagonist).  Consecutive entries always differ.  Empty when no
        burst was found (flat, co-contracting or degenerate input).
      change_indices: for each phase after the first, the sample step k (between samples k and
        k + 1 of the input) at which it takes over.
      leader: muscle leading the first phase (0 or 1; -1 when there is none).
      delta_max: 'slopes': the largest slope difference over the exchange steps, per sample;
        'bursts': the largest swing of agonist - antagonist, activation (NaN when none).
      method: the reading that made it ('bursts' or 'slopes').
      max_phases: more phases than this count as an oscillation (None: never).
      required_leader: the muscle that must lead for ``triphasic`` (None: either).
      names: the letters of the two muscles in ``label`` (default flexor 'F', extensor 'E').
    """

    phases: Tuple[int, ...]
    change_indices: Tuple[int, ...]
    leader: int
    delta_max: float
    method: str = "bursts"
    max_phases: Optional[int] = MAX_TRIPHASIC_PHASES
    required_leader: Optional[int] = None
    names: Tuple[str, str] = ("F", "E")

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    @property
    def oscillating(self) -> bool:
        """More than ``max_phases`` alternating phases: a sustained oscillation."""
        return self.max_phases is not None and len(self.phases) > self.max_phases

    @property
    def triphasic(self) -> bool:
        """Leader, other, leader (3 phases, or 4 with a closing burst of the other muscle),
        led by ``required_leader`` when set, and not an oscillation."""
        return (
            len(self.phases) >= 3
            and not self.oscillating
            and (self.required_leader is None or self.phases[0] == self.required_leader)
        )

    @property
    def label(self) -> str:
        """The phase sequence, e.g. 'F-E-F'; 'oscillating (9)' beyond ``max_phases``;
        'none' without any burst."""
        if not self.phases:
            return "none"
        if self.oscillating:
            return f"oscillating ({len(self.phases)})"
        return "-".join(self.names[p] for p in self.phases)


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return x
    kernel = np.ones(window) / window
    padded = np.pad(x, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def _swing_pivots(d: np.ndarray, h: float) -> List[int]:
    """Indices of the alternating extrema of d that are at least h apart (a zigzag with
    hysteresis h): wiggles smaller than h never make a pivot, whatever their slope."""
    lo = hi = 0
    trend = 0
    pivots: List[int] = []
    ext = 0
    for i in range(1, d.size):
        if trend == 0:
            lo = i if d[i] < d[lo] else lo
            hi = i if d[i] > d[hi] else hi
            if d[hi] - d[lo] >= h:
                trend = 1 if hi > lo else -1
                pivots.append(lo if trend > 0 else hi)
                ext = hi if trend > 0 else lo
        elif trend > 0:
            if d[i] > d[ext]:
                ext = i
            elif d[ext] - d[i] >= h:
                pivots.append(ext)
                trend, ext = -1, i
        else:
            if d[i] < d[ext]:
                ext = i
            elif d[i] - d[ext] >= h:
                pivots.append(ext)
                trend, ext = 1, i
    if trend != 0:
        pivots.append(ext)
    return pivots


def _largest_rise(x: np.ndarray) -> float:
    """max over t of x[t] - min(x[:t + 1]): the largest rise inside a stretch of signal."""
    return float(np.max(x - np.minimum.accumulate(x))) if x.size else 0.0


def _burst_phases(a, b, rel_threshold, abs_threshold, min_burst):
    """(phases, change_indices, largest swing) of the 'bursts' reading; see phase_changes."""
    d = a - b
    peak = float(max(np.max(np.abs(a)), np.max(np.abs(b))))
    floor = max(abs_threshold, min_burst * peak)
    swing_range = float(np.ptp(d))
    pivots = _swing_pivots(d, max(rel_threshold * swing_range, floor))
    swings = []
    for p0, p1 in zip(pivots[:-1], pivots[1:]):
        winner = 0 if d[p1] > d[p0] else 1
        rise = _largest_rise((a if winner == 0 else b)[p0 : p1 + 1])
        # The hand-over: where the difference crosses the middle of the swing.
        middle = 0.5 * (d[p0] + d[p1])
        seg = d[p0 : p1 + 1]
        crossed = np.nonzero(seg >= middle if winner == 0 else seg <= middle)[0]
        change = p0 + max(int(crossed[0]) - 1, 0) if crossed.size else p0
        swings.append((winner, rise, change, abs(float(d[p1] - d[p0]))))
    if not swings:
        return [], [], float("nan")
    largest_rise = max(s[1] for s in swings)
    phases: List[int] = []
    changes: List[int] = []
    for winner, rise, change, _ in swings:
        if rise < max(rel_threshold * largest_rise, floor):
            continue  # the other muscle relaxing: no burst of this one
        if not phases or phases[-1] != winner:
            if phases:
                changes.append(change)
            phases.append(winner)
    return phases, changes, max(s[3] for s in swings)


def phase_changes(
    agonist,
    antagonist,
    rel_threshold: float = 0.25,
    abs_threshold: float = 1.5e-3,
    direction_tolerance: float = 0.05,
    order: str = "auto",
    smooth: int = 1,
    method: str = "bursts",
    min_burst: float = 0.05,
    max_phases: Optional[int] = MAX_TRIPHASIC_PHASES,
    names: Tuple[str, str] = ("F", "E"),
) -> PhasePattern:
    """Phases of an agonist-antagonist activation pair (the u_triphasic analysis).

    Paper: "evaluating if muscle activation slopes exchange directions and by the threshold
    Delta > 0.25 Delta_max and Delta > 1.5e-3 of difference between them. If this is the case,
    it is considered a new phase of muscle activation."  A phase is a stretch in which one
    muscle gains on the other while rising itself (a burst); triphasic is agonist burst,
    antagonist burst, agonist burst.  Two readings:

    ``method='bursts'`` (default): the paper's idea on swings of the difference instead of
    per-sample slopes, so that a phase is decided by how far the activations move, not by the
    sign of a slope, which noise of 0.2 % of the peak or a 3-sample smoothing can flip.
      1. (optional) smooth both signals (centred moving average of ``smooth`` samples).
      2. ``d = a - b``.  Its swings are the stretches between alternating extrema that are at
         least ``h = max(rel_threshold * ptp(d), abs_threshold, min_burst * peak)`` apart
         (``peak`` = the pair's largest activation): a zigzag with hysteresis h.  A swing up
         is the agonist gaining on the antagonist, a swing down the reverse.
      3. A swing is a burst of the gaining muscle if that muscle itself rises during it by at
         least ``max(rel_threshold * R, abs_threshold, min_burst * peak)``, R = the largest
         such rise over all swings (so the relaxation of one muscle beside a quiet partner is
         no burst of the partner: the exchange of directions of the paper).
      4. Bursts in time order, consecutive bursts of one muscle merged, are the phases; each
         new phase starts (``change_indices``) where d crosses the middle of its swing.
    ``rel_threshold`` and ``abs_threshold`` keep the paper's 0.25 and 1.5e-3, here on swing
    sizes (activation) rather than slope differences (activation per sample); ``min_burst``
    (5 % of the pair's peak) is this project's addition, so that noise on a flat or saturated
    pair (co-contraction) makes no burst.  ``direction_tolerance`` has no role in this reading.

    ``method='slopes'``: the exact-slope reading, kept for comparison.
      1. (optional) smoothing as above.  2. Slopes per sample ``sa = diff(a)``, ``sb =
      diff(b)`` (``abs_threshold`` in these units, so it depends on the grid).  3. Direction
      +1 if ``s > eps``, -1 if ``s < -eps``, else 0, ``eps = direction_tolerance *
      max(|sa|, |sb|)`` (a dead band, default 5 %: this project's addition; 0 = strict signs).
      4. Exchange steps: opposite non-zero directions, labelled with the rising muscle;
      ``Delta_k = |sa_k - sb_k|``, ``Delta_max`` its largest value over exchange steps;
      significant if ``Delta_k > rel_threshold * Delta_max`` and ``> abs_threshold``.  5. The
      first phase is led (``order='auto'``) by the muscle rising more up to the first
      significant exchange (``order='given'``: the first argument).  6. A significant
      exchange whose rising muscle is not the current leader starts a new phase.

    Both readings: agonist then antagonist bursts give 2 phases, agonist, antagonist, agonist
    give 3; simultaneous co-contraction gives 1 (bursts: 1 if one muscle rises more, none if
    the two move together).  More than ``max_phases`` phases (default 4) is a sustained
    oscillation: ``PhasePattern.label`` says 'oscillating (n)' and it is not triphasic.  With
    ``order='given'`` a triphasic pattern must be led by the first argument.

    Args:
      agonist, antagonist: (T,) muscle activations (use activations, not commands), same T.
      rel_threshold, abs_threshold: the paper's 0.25 and 1.5e-3.
      direction_tolerance: the 'slopes' dead band as a fraction of the largest slope.
      order: 'auto' or 'given'.
      smooth: moving-average window in samples (>= 1).
      method: one of ``PHASE_METHODS``.
      min_burst: 'bursts' floor as a fraction of the pair's peak activation.
      max_phases: phases beyond which the pattern is an oscillation (None: no limit, the
        literal '>= 3 phases' reading).
      names: letters of the two muscles in the label.

    Returns:
      PhasePattern.  Degenerate input (T < 3, non-finite values) warns and returns an empty
      pattern (no phases); two constant signals warn and return no phases ('bursts') or a
      single phase ('slopes').

    Raises:
      ValueError: the signals are not both of shape (T,), or order / method is unknown.
    """
    a = np.asarray(agonist, dtype=float)
    b = np.asarray(antagonist, dtype=float)
    if a.ndim != 1 or b.ndim != 1 or a.shape != b.shape:
        raise ValueError(
            f"agonist and antagonist must both have shape (T,), got {a.shape} and {b.shape}"
        )
    if order not in ("auto", "given"):
        raise ValueError(f"order must be 'auto' or 'given', got {order!r}")
    if method not in PHASE_METHODS:
        raise ValueError(f"method must be one of {PHASE_METHODS}, got {method!r}")
    if int(smooth) != smooth or smooth < 1:
        raise ValueError(f"smooth must be an integer >= 1, got {smooth}")
    required = 0 if (order == "given" and method == "bursts") else None
    extra = dict(method=method, max_phases=max_phases, required_leader=required, names=names)
    empty = PhasePattern((), (), -1, float("nan"), **extra)
    if a.size < 3:
        _warn(f"phase_changes: need at least 3 samples, got {a.size}; no phases")
        return empty
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        _warn("phase_changes: non-finite activations; no phases")
        return empty
    a = _moving_average(a, int(smooth))
    b = _moving_average(b, int(smooth))
    if np.ptp(a) == 0.0 and np.ptp(b) == 0.0:
        _warn("phase_changes: both activations are constant; no phase change")
        if method == "bursts":
            return empty
        return PhasePattern((0,), (), 0, float("nan"), **extra)
    if method == "bursts":
        phases, changes, largest = _burst_phases(a, b, rel_threshold, abs_threshold, min_burst)
        leader = phases[0] if phases else -1
        return PhasePattern(tuple(phases), tuple(changes), leader, largest, **extra)
    sa, sb = np.diff(a), np.diff(b)
    scale = float(max(np.max(np.abs(sa)), np.max(np.abs(sb))))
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
    return PhasePattern(tuple(phases), tuple(changes), leader, delta_max, **extra)


def is_triphasic(agonist, antagonist, **kwargs) -> bool:
    """u_triphasic of one pair: ``phase_changes(agonist, antagonist, **kwargs).triphasic``,
    i.e. leader, other, leader bursts (3 phases, or 4 with a closing burst of the other
    muscle), not a sustained oscillation of more phases.  With the default ``order='auto'``
    either muscle may lead (which one is the agonist depends on the reach direction and on
    gravity); ``order='given'`` requires the first argument to lead.

    Args:
      agonist, antagonist: (T,) activations.

    Returns:
      bool; False (with a warning) for degenerate input.
    """
    return phase_changes(agonist, antagonist, **kwargs).triphasic


def pair_patterns(
    activations, muscles: Sequence[str] = MUSCLES, **kwargs
) -> Dict[str, PhasePattern]:
    """``phase_changes`` of each agonist-antagonist pair of the arm, labelled F / E.

    Pairs (``PAIRS``): S = (SF, SE) monoarticular shoulder, B = (BF, BE) biarticular,
    E = (EF, EE) monoarticular elbow, each passed as (flexor, extensor).

    Args:
      activations: (T, 6) muscle activations (time-normalised mean, columns in ``muscles``).
      muscles: the column names, default ``MUSCLES`` = ('SF','SE','EF','EE','BF','BE').
      **kwargs: passed to ``phase_changes``.

    Returns:
      {'S': PhasePattern, 'B': ..., 'E': ...}.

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
        name: phase_changes(x[:, col[ag]], x[:, col[an]], **kwargs)
        for name, (ag, an) in PAIRS.items()
    }


def triphasic_pairs(activations, muscles: Sequence[str] = MUSCLES, **kwargs) -> Dict[str, bool]:
    """``is_triphasic`` for each agonist-antagonist pair (see ``pair_patterns``).

    Returns:
      {'S': bool, 'B': bool, 'E': bool}.
    """
    return {k: p.triphasic for k, p in pair_patterns(activations, muscles, **kwargs).items()}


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


def reach_time(hand_position, target, tolerance: float, dt: float) -> float:
    """The time (s) from the rollout's start after which the hand stays within `tolerance`
    of `target` to the rollout's end: when the hand last enters the target disc.

    A task that also asks the hand to stop (pos_vel, pos_vel_acc) ends its movement time when
    speed and acceleration fall under their tolerances too; the movement time minus this is
    the time spent stopping inside the disc, which Fitts's law says nothing about.

    Args:
      hand_position: (T, k) hand position per control step, m (k = 2 or 3).
      target: (k,) target position, m.
      tolerance: the disc's radius p_tol, m.
      dt: control step, s.

    Returns:
      k * dt for the first step k from which every later sample is inside; NaN (with a
      warning) when the last sample is outside (the rollout never ended in the target).
    """
    p = np.asarray(hand_position, dtype=float)
    g = np.asarray(target, dtype=float)
    if p.ndim != 2 or g.shape != (p.shape[1],):
        raise ValueError(
            f"hand_position must have shape (T, k) and target (k,), got {p.shape} and {g.shape}"
        )
    inside = np.linalg.norm(p - g, axis=1) <= tolerance
    if p.shape[0] == 0 or not inside[-1]:
        _warn("reach_time: the rollout does not end inside the target disc; NaN")
        return float("nan")
    outside = np.flatnonzero(~inside)
    return float((outside[-1] + 1 if outside.size else 0) * dt)
