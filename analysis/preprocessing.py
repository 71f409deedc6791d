"""Preprocessing of evaluation rollouts before the metrics (paper, "Metrics for goal-oriented
movements"): movement window, time normalisation, outlier removal by the integral of speed,
and the mean over the kept rollouts.

The paper's pipeline: run N rollouts of one agent towards the fixed evaluation target;
"temporally normalize the recorded data"; exclude "any trajectory with an integral velocity
beyond the interquartile range (between the 25th and 75th percentiles)"; analyse the mean
over the remaining rollouts.

Choices made here (their reasons in docs/design.md, "Analysis"):
- Time normalisation is linear interpolation of every sample from index ``onset`` to
  ``offset`` (inclusive) onto ``num_points`` equally spaced points of normalised time
  [0, 1] (default 100 points).  The default window is the whole rollout (first to last
  sample): normalising from the start of the episode to its termination is what keeps the
  final speed of a "pos" agent (which passes through the target at speed) in the profile,
  so that its bell metric is invalid as in the paper.  ``movement_window`` offers the
  10 %-of-peak window instead.
- Outliers: the default is Tukey's fences, keep ``q1 - factor*IQR <= v <= q3 + factor*IQR``
  with factor 1.5 (inclusive).  The literal reading of the paper ("beyond the interquartile
  range") keeps only ``q1 <= v <= q3`` (about half the data): ``method='iqr_literal'``.
  Quartiles use ``numpy.percentile`` with ``method='linear'`` (numpy's default; MATLAB's
  ``prctile`` corresponds to ``'hazen'``, selectable through ``percentile_method``).
- The outlier statistic is the integral of speed over real time, ``trapezoid(speed, dx=dt)``
  in metres: the hand's path length.
"""

from __future__ import annotations

import warnings
from typing import Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "PreprocessingWarning",
    "movement_window",
    "time_normalise",
    "normalise_rollouts",
    "speed_integral",
    "speed_integrals",
    "remove_outliers",
    "mean_of_kept",
    "mean_normalised_rollouts",
]


class PreprocessingWarning(UserWarning):
    """Warned when input data is degenerate (too short, constant, non-finite, empty)."""


def _warn(message: str) -> None:
    warnings.warn(message, PreprocessingWarning, stacklevel=3)


def _as_1d(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must have shape (T,), got shape {arr.shape}")
    return arr


def _window_around_peak(speed: np.ndarray, threshold: float):
    """Return (peak, onset, offset, falls_before, falls_after) for a finite 1-D profile.

    onset/offset are the first and last samples of the maximal contiguous run of samples with
    ``speed > threshold * max(speed)`` that contains the (first) global peak.  falls_before /
    falls_after say whether a sample at or under the threshold exists before / after the run.
    """
    peak = int(np.argmax(speed))
    level = threshold * speed[peak]
    below = speed <= level
    before = np.nonzero(below[:peak])[0]
    after = np.nonzero(below[peak + 1 :])[0]
    falls_before = before.size > 0
    falls_after = after.size > 0
    onset = int(before[-1]) + 1 if falls_before else 0
    offset = peak + int(after[0]) if falls_after else speed.size - 1
    return peak, onset, offset, falls_before, falls_after


def movement_window(speed, threshold: float = 0.1) -> Tuple[int, int]:
    """Onset and offset indices of a movement from its speed profile.

    Definition: the peak is the (first) sample of maximal speed; the window is the maximal
    contiguous run of samples around the peak with ``speed > threshold * peak_speed``.
    ``onset`` is the first and ``offset`` the last sample of that run (both inclusive, so the
    samples ``onset - 1`` and ``offset + 1``, where they exist, are at or under the threshold).
    If the speed never falls to the threshold before (after) the peak, onset is 0 (offset is
    T - 1); use ``metrics.fit_gaussian_profile`` to know whether the crossings exist.

    Args:
      speed: (T,) hand speed, m/s (any non-negative profile).
      threshold: fraction of the peak speed, default 0.1 (the paper's 10 %).

    Returns:
      (onset, offset) integer indices.  Degenerate input (empty, non-finite, all zero) warns and
      returns (0, T - 1).
    """
    v = _as_1d(speed, "speed")
    if v.size == 0:
        _warn("movement_window: empty speed profile; returning (0, -1)")
        return 0, -1
    if not np.all(np.isfinite(v)):
        _warn("movement_window: speed contains non-finite values; returning the whole record")
        return 0, v.size - 1
    if v.max() <= 0:
        _warn("movement_window: speed is never positive; returning the whole record")
        return 0, v.size - 1
    _, onset, offset, _, _ = _window_around_peak(v, threshold)
    return onset, offset


def time_normalise(
    signal, onset: Optional[int] = None, offset: Optional[int] = None, num_points: int = 100
) -> np.ndarray:
    """Linearly resample ``signal[onset:offset + 1]`` onto ``num_points`` points.

    Definition: sample i (onset <= i <= offset) sits at normalised time
    ``(i - onset) / (offset - onset)``; the output holds ``np.interp`` of every trailing
    channel at ``linspace(0, 1, num_points)``.  The first and last output samples equal
    ``signal[onset]`` and ``signal[offset]`` exactly.

    Args:
      signal: (T, ...) array, time on axis 0 (e.g. (T, 2) hand path, (T, 6) activations).
      onset, offset: inclusive index range, default 0 and T - 1 (the whole rollout).
      num_points: output length (>= 2), default 100.

    Returns:
      (num_points, ...) float array.  A window of a single sample, or non-finite samples, warns;
      a single-sample window returns that sample repeated.  NaNs propagate through np.interp
      to the neighbouring output points.

    Raises:
      ValueError: signal has no time axis, num_points < 2, or the indices are out of range.
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim < 1:
        raise ValueError(f"signal must have shape (T, ...), got shape {x.shape}")
    if int(num_points) != num_points or num_points < 2:
        raise ValueError(f"num_points must be an integer >= 2, got {num_points}")
    num_points = int(num_points)
    T = x.shape[0]
    if T == 0:
        raise ValueError("signal must have shape (T, ...) with T >= 1, got T = 0")
    onset = 0 if onset is None else int(onset)
    offset = T - 1 if offset is None else int(offset)
    if not (0 <= onset <= offset < T):
        raise ValueError(f"need 0 <= onset <= offset < T = {T}, got onset={onset}, offset={offset}")
    seg = x[onset : offset + 1]
    trailing = seg.shape[1:]
    flat = seg.reshape(seg.shape[0], -1)
    if not np.all(np.isfinite(flat)):
        _warn("time_normalise: signal contains non-finite values")
    if seg.shape[0] == 1:
        _warn("time_normalise: window of a single sample; repeating it")
        return np.repeat(seg, num_points, axis=0)
    src = np.linspace(0.0, 1.0, seg.shape[0])
    dst = np.linspace(0.0, 1.0, num_points)
    out = np.empty((num_points, flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(dst, src, flat[:, j])
    return out.reshape((num_points,) + trailing)


def normalise_rollouts(
    rollouts: Sequence, num_points: int = 100, windows: Optional[Sequence[Tuple[int, int]]] = None
) -> np.ndarray:
    """Time-normalise rollouts of different lengths and stack them.

    Args:
      rollouts: sequence of N arrays of shape (T_i, ...) with the same trailing shape.
      num_points: points of normalised time per rollout.
      windows: optional N (onset, offset) pairs (inclusive); default the whole rollout.

    Returns:
      (N, num_points, ...) array (N may be 0: shape (0, num_points)).

    Raises:
      ValueError: trailing shapes differ, or windows has the wrong length.
    """
    rollouts = [np.asarray(r, dtype=float) for r in rollouts]
    if windows is not None and len(windows) != len(rollouts):
        raise ValueError(
            f"windows must hold one (onset, offset) per rollout: "
            f"{len(windows)} windows for {len(rollouts)} rollouts"
        )
    if not rollouts:
        return np.zeros((0, num_points))
    trailing = rollouts[0].shape[1:]
    for i, r in enumerate(rollouts):
        if r.ndim < 1 or r.shape[1:] != trailing:
            raise ValueError(f"rollout {i} has shape {r.shape}; expected (T_i,) + {trailing}")
    out = []
    for i, r in enumerate(rollouts):
        on, off = (None, None) if windows is None else windows[i]
        out.append(time_normalise(r, on, off, num_points))
    return np.stack(out)


def speed_integral(speed, dt: float) -> float:
    """Integral of speed over time, trapezoidal rule: ``sum((v[i] + v[i+1]) / 2) * dt``.

    Args:
      speed: (T,) hand speed in m/s, sampled every ``dt`` seconds (real time, not normalised).
      dt: sample interval in s (> 0).

    Returns:
      The path length in metres.  T < 2 or non-finite samples warn and return NaN.
    """
    v = _as_1d(speed, "speed")
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if v.size < 2:
        _warn(f"speed_integral: need at least 2 samples, got {v.size}; returning NaN")
        return float("nan")
    if not np.all(np.isfinite(v)):
        _warn("speed_integral: speed contains non-finite values; returning NaN")
        return float("nan")
    return float(np.trapezoid(v, dx=dt))


def speed_integrals(speeds: Sequence, dt: float) -> np.ndarray:
    """``speed_integral`` of each of N profiles of different lengths: (N,) array in metres."""
    return np.array([speed_integral(v, dt) for v in speeds], dtype=float)


def remove_outliers(
    values, method: str = "tukey", factor: float = 1.5, percentile_method: str = "linear"
) -> np.ndarray:
    """Keep mask of the values that are not outliers.

    Definition: q1, q3 = 25th and 75th percentiles of the finite values, IQR = q3 - q1.
      - ``'tukey'`` (default): keep ``q1 - factor*IQR <= v <= q3 + factor*IQR``.
      - ``'iqr_literal'``: keep ``q1 <= v <= q3`` (the paper's words read literally; keeps
        about half the data; ``factor`` is ignored).
    Non-finite values are never kept.

    Args:
      values: (N,) per-rollout statistic, e.g. ``speed_integrals`` (m).
      method: 'tukey' or 'iqr_literal'.
      factor: fence width in IQRs for 'tukey' (>= 0).
      percentile_method: passed to ``numpy.percentile`` ('linear'; 'hazen' matches MATLAB).

    Returns:
      (N,) bool mask, True = keep.  No finite values warn and return an all-False mask.
    """
    v = _as_1d(values, "values")
    if method not in ("tukey", "iqr_literal"):
        raise ValueError(f"method must be 'tukey' or 'iqr_literal', got {method!r}")
    if factor < 0:
        raise ValueError(f"factor must be >= 0, got {factor}")
    finite = np.isfinite(v)
    if not finite.any():
        if v.size:
            _warn("remove_outliers: no finite values; nothing kept")
        else:
            _warn("remove_outliers: empty input")
        return np.zeros(v.shape, dtype=bool)
    if not finite.all():
        _warn(f"remove_outliers: {int((~finite).sum())} non-finite values dropped")
    q1, q3 = np.percentile(v[finite], [25.0, 75.0], method=percentile_method)
    iqr = q3 - q1
    if method == "tukey":
        lo, hi = q1 - factor * iqr, q3 + factor * iqr
    else:
        lo, hi = q1, q3
    keep = np.zeros(v.shape, dtype=bool)
    keep[finite] = (v[finite] >= lo) & (v[finite] <= hi)
    return keep


def mean_of_kept(data, keep, return_std: bool = False):
    """Mean over axis 0 of the kept rows.

    Args:
      data: (N, ...) array (e.g. (N, 100, 2) normalised paths) or a sequence of N equal-shape
        arrays.
      keep: (N,) bool mask from ``remove_outliers``.
      return_std: also return the standard deviation (ddof=0) over the kept rows.

    Returns:
      (...) mean (and std).  Nothing kept warns and returns NaN arrays of the row shape.
    """
    x = np.asarray(data, dtype=float)
    k = np.asarray(keep, dtype=bool)
    if x.ndim < 1:
        raise ValueError(f"data must have shape (N, ...), got shape {x.shape}")
    if k.shape != (x.shape[0],):
        raise ValueError(f"keep must have shape (N,) = ({x.shape[0]},), got {k.shape}")
    if not k.any():
        _warn("mean_of_kept: no rows kept; returning NaN")
        nan = np.full(x.shape[1:], np.nan)
        return (nan, nan.copy()) if return_std else nan
    mean = x[k].mean(axis=0)
    if return_std:
        return mean, x[k].std(axis=0)
    return mean


def mean_normalised_rollouts(
    rollouts: Sequence,
    speeds: Sequence,
    dt: float,
    num_points: int = 100,
    method: str = "tukey",
    factor: float = 1.5,
):
    """The paper's averaging pipeline in one call.

    Time-normalise each (T_i, ...) rollout over its whole length, compute each rollout's speed
    integral (``speeds[i]`` is its (T_i,) speed in m/s, ``dt`` in s), drop outliers with
    ``remove_outliers(method, factor)``, and average the kept normalised rollouts.

    Returns:
      (mean (num_points, ...), keep (N,) bool).
    """
    if len(rollouts) != len(speeds):
        raise ValueError(
            f"need one speed profile per rollout: {len(speeds)} speeds for {len(rollouts)} rollouts"
        )
    normed = normalise_rollouts(rollouts, num_points)
    keep = remove_outliers(speed_integrals(speeds, dt), method=method, factor=factor)
    return mean_of_kept(normed, keep), keep
