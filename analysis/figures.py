"""Figures of the paper's four characteristics (PNG, matplotlib's Agg backend).

Every function draws on its own ``matplotlib.figure.Figure`` with an Agg canvas (no pyplot,
no global state, no display needed), writes a PNG, creates the parent folder, and returns
the path as a ``pathlib.Path``.

Frame: the arm's model frame has +x pointing down (gravity along +x) and +y pointing
forward.  Hand paths are drawn with forward to the right and up upward, i.e. horizontal =
y, vertical = -x; ``raw=True`` draws the model coordinates as they are (horizontal = x,
vertical = y).  (T, 3) paths use their first two coordinates (the arm moves in z = 0).  The
shoulder joint is the model origin: the hand-path axes are distances from it and it is marked.

Each ``plot_*`` function has a ``*_figure`` twin that returns the unsaved Figure (tests read
its labels).
"""

from __future__ import annotations

import pathlib
import warnings
from typing import Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from analysis import metrics

__all__ = [
    "to_plot_frame",
    "plot_hand_paths",
    "hand_paths_figure",
    "plot_velocity_profiles",
    "velocity_profiles_figure",
    "plot_muscle_patterns",
    "muscle_patterns_figure",
    "plot_fitts",
    "fitts_figure",
]

SHOULDER = (0.0, 0.0)
"""The shoulder joint in the model frame (m): the origin of the hand-path axes."""

AGONIST_COLOUR = "tab:blue"  # the paper's figures: blue = agonist
ANTAGONIST_COLOUR = "tab:red"  # red = antagonist


def _new_figure(size=(5.0, 4.0)) -> Figure:
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def to_plot_frame(points, raw: bool = False) -> np.ndarray:
    """Map model-frame points (..., 2 or 3) to plot coordinates (..., 2).

    Default: (horizontal, vertical) = (y, -x) -- forward to the right, up upward.
    raw=True: (x, y) unchanged.
    """
    p = np.asarray(points, dtype=float)
    if p.shape[-1] not in (2, 3):
        raise ValueError(f"points must have shape (..., 2) or (..., 3), got shape {p.shape}")
    xy = p[..., :2]
    if raw:
        return xy.copy()
    return np.stack([xy[..., 1], -xy[..., 0]], axis=-1)


def _mt_text(movement_time) -> Optional[str]:
    """'MT 0.45 ± 0.05 s' from a number or a (mean, std) pair, s; None when undefined."""
    if movement_time is None:
        return None
    mean, std = (movement_time, None) if np.isscalar(movement_time) else tuple(movement_time)
    if mean is None or not np.isfinite(mean):
        return "MT: no successful movement"
    text = f"MT {float(mean):.3f}"
    if std is not None and np.isfinite(std):
        text += f" ± {float(std):.3f}"
    return text + " s"


def hand_paths_figure(
    paths: Sequence,
    start,
    target,
    mean_path=None,
    target_radius: Optional[float] = None,
    raw: bool = False,
    title: Optional[str] = None,
    max_paths: int = 200,
    movement_time=None,
) -> Figure:
    """The Figure of ``plot_hand_paths`` (unsaved)."""
    fig = _new_figure((5.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    s = to_plot_frame(start, raw)
    g = to_plot_frame(target, raw)
    for p in list(paths)[:max_paths]:
        q = to_plot_frame(np.asarray(p, dtype=float), raw)
        ax.plot(q[:, 0], q[:, 1], color="0.6", lw=0.6, alpha=0.5)
    if mean_path is not None:
        q = to_plot_frame(mean_path, raw)
        ax.plot(q[:, 0], q[:, 1], color="k", lw=2.0, label="mean path")
    ax.plot([s[0], g[0]], [s[1], g[1]], "--", color="tab:green", lw=1.0, label="straight line")
    ax.plot(*s, "o", color="tab:blue", label="start")
    ax.plot(*g, "x", color="tab:red", ms=9, mew=2, label="target")
    if target_radius is not None and target_radius > 0:
        ax.add_patch(Circle(tuple(g), target_radius, fill=False, color="tab:red", lw=1.0))
    sh = to_plot_frame(np.asarray(SHOULDER), raw)
    ax.plot(*sh, "s", color="0.2", ms=7, label="shoulder")
    ax.set_aspect("equal", adjustable="datalim")
    if raw:
        ax.set_xlabel("model x from the shoulder (m, down)")
        ax.set_ylabel("model y from the shoulder (m, forward)")
    else:
        ax.set_xlabel("forward of the shoulder (m)")
        ax.set_ylabel("up from the shoulder (m)")
    mt = _mt_text(movement_time)
    if mt:
        ax.text(0.02, 0.02, mt, transform=ax.transAxes, fontsize=8, va="bottom")
    ax.legend(loc="best", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def plot_hand_paths(paths: Sequence, start, target, path, **kwargs) -> pathlib.Path:
    """Hand paths with the start, the target, the shoulder and the straight start-target line.

    Args:
      paths: sequence of (T_i, 2) or (T_i, 3) hand paths in the model frame, m.
      start, target: (2,) or (3,) positions, m.
      path: PNG file to write.
      mean_path: optional (T, 2/3) mean path, drawn bold.
      target_radius: optional tolerance p_tol (m), drawn as a circle around the target.
      raw: plot model coordinates unchanged (see module docstring).
      title: optional title.  max_paths: draw at most this many individual paths.
      movement_time: optional MT (s), or (mean, std) in s, written in the plot.
    """
    return _save(hand_paths_figure(paths, start, target, **kwargs), path)


def _seconds_axis(ax, movement_time):
    """A top axis in seconds for normalised time 0..1 = the mean movement time (s)."""
    if movement_time is None:
        return
    mt = movement_time if np.isscalar(movement_time) else movement_time[0]
    if mt is None or not np.isfinite(mt) or mt <= 0:
        return
    mt = float(mt)
    top = ax.secondary_xaxis("top", functions=(lambda x: x * mt, lambda x: x / mt))
    top.set_xlabel(f"time (s), mean movement time {mt:.3f} s", fontsize=8)


def velocity_profiles_figure(
    speeds,
    mean=None,
    fit: Optional[metrics.GaussianFit] = None,
    time=None,
    title: Optional[str] = None,
    max_profiles: int = 200,
    movement_time=None,
) -> Figure:
    """The Figure of ``plot_velocity_profiles`` (unsaved)."""
    v = np.asarray(speeds, dtype=float)
    if v.ndim == 1:
        v = v[None, :]
    if v.ndim != 2:
        raise ValueError(f"speeds must have shape (N, P), got shape {v.shape}")
    P = v.shape[1]
    t = np.linspace(0.0, 1.0, P) if time is None else np.asarray(time, dtype=float)
    if t.shape != (P,):
        raise ValueError(f"time must have shape ({P},), got shape {t.shape}")
    m = v.mean(axis=0) if mean is None else np.asarray(mean, dtype=float)
    fig = _new_figure((5.0, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    for row in v[:max_profiles]:
        ax.plot(t, row, color="0.6", lw=0.6, alpha=0.4)
    ax.plot(t, m, color="k", lw=2.0, label="mean")
    if fit is not None and np.isfinite(fit.v_peak):
        level = fit.threshold_speed
        margin = fit.margin
        label = f"{fit.threshold:.0%} of peak = {level:.3f} m/s"
        if np.isfinite(margin):
            label += f" (margin {margin:+.3f} m/s)"
        ax.axhline(level, color="tab:orange", ls=":", lw=1.2, label=label)
        if fit.offset >= fit.onset:
            ax.axvspan(t[fit.onset], t[fit.offset], color="tab:orange", alpha=0.12, label="window")
    if fit is not None and fit.valid:
        tw = fit.window_time
        ax.plot(
            tw,
            fit.evaluate(tw),
            "--",
            color="tab:red",
            lw=1.5,
            label=f"Gaussian fit, R²={fit.r2:.2f}",
        )
    elif fit is not None:
        ax.text(0.02, 0.95, f"v_bell invalid ({fit.reason})", transform=ax.transAxes, fontsize=8)
    ax.set_xlabel("normalised time" if time is None else "time (s)")
    ax.set_ylabel("hand speed (m/s)")
    if time is None:
        _seconds_axis(ax, movement_time)
    ax.legend(loc="upper right", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def plot_velocity_profiles(speeds, path, mean=None, fit=None, **kwargs) -> pathlib.Path:
    """Time-normalised speed profiles, their mean, the 10 %-of-peak threshold with its margin,
    the fitted window (shaded) and the fitted Gaussian (dashed, as in the paper).

    Args:
      speeds: (N, P) time-normalised speed profiles (m/s) or a sequence of (P,) arrays.
      path: PNG file to write.
      mean: optional (P,) mean profile; default the mean of ``speeds``.
      fit: optional ``metrics.GaussianFit`` of the mean profile, computed with a dt equal to
        the time step of the plot's time axis (default axis: normalised time, so
        dt = 1 / (P - 1)); its threshold, window and curve are drawn.
      time: optional (P,) time axis; default ``linspace(0, 1, P)`` (normalised time).
      movement_time: optional mean MT (s) or (mean, std): a top axis in seconds.
      title, max_profiles: as for ``plot_hand_paths``.
    """
    return _save(velocity_profiles_figure(speeds, mean, fit, **kwargs), path)


def muscle_patterns_figure(
    activations,
    muscles: Sequence[str] = metrics.MUSCLES,
    time=None,
    mark_phases: bool = True,
    title: Optional[str] = None,
    movement_time=None,
    **phase_kwargs,
) -> Figure:
    """The Figure of ``plot_muscle_patterns`` (unsaved)."""
    x = np.asarray(activations, dtype=float)
    muscles = tuple(muscles)
    if x.ndim != 2 or x.shape[1] != len(muscles):
        raise ValueError(f"activations must have shape (P, {len(muscles)}), got {x.shape}")
    P = x.shape[0]
    t = np.linspace(0.0, 1.0, P) if time is None else np.asarray(time, dtype=float)
    if t.shape != (P,):
        raise ValueError(f"time must have shape ({P},), got shape {t.shape}")
    col = {m: i for i, m in enumerate(muscles)}
    fig = _new_figure((5.0, 6.8))
    axes = [fig.add_subplot(3, 1, i + 1) for i in range(3)]
    for ax, (name, (ag, an)) in zip(axes, metrics.PAIRS.items()):
        ax.plot(t, x[:, col[ag]], color=AGONIST_COLOUR, lw=1.5, label=ag)
        ax.plot(t, x[:, col[an]], color=ANTAGONIST_COLOUR, lw=1.5, label=an)
        label = name
        if mark_phases:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", metrics.MetricWarning)
                pattern = metrics.phase_changes(x[:, col[ag]], x[:, col[an]], **phase_kwargs)
            for k in pattern.change_indices:
                ax.axvline(0.5 * (t[k] + t[k + 1]), color="0.5", ls=":", lw=1.0)
            n = pattern.n_phases
            label += f": {pattern.label} ({n} phase{'s' if n != 1 else ''})"
            if pattern.triphasic:
                label += ", triphasic"
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("activation")
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("normalised time" if time is None else "time (s)")
    if time is None:
        _seconds_axis(axes[0], movement_time)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def plot_muscle_patterns(activations, path, **kwargs) -> pathlib.Path:
    """Muscle activations of the three agonist-antagonist pairs, one subplot each (S, B, E),
    agonist (flexor, blue) against antagonist (extensor, red), as in the paper's figure.

    Args:
      activations: (P, 6) activations on normalised time, columns named by ``muscles``.
      path: PNG file to write.
      time: optional (P,) axis; default ``linspace(0, 1, P)``.
      mark_phases: draw the phase changes of ``metrics.phase_changes`` (``phase_kwargs``) as
        vertical lines and give each pair's phase sequence (e.g. 'F-E-F') in its title.
      movement_time: optional mean MT (s) or (mean, std): a top axis in seconds.
    """
    return _save(muscle_patterns_figure(activations, **kwargs), path)


def fitts_figure(
    ids,
    movement_times,
    fit: Optional[Tuple[float, float]] = None,
    title: Optional[str] = None,
) -> Figure:
    """The Figure of ``plot_fitts`` (unsaved)."""
    x = np.asarray(ids, dtype=float)
    y = np.asarray(movement_times, dtype=float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(
            f"ids and movement_times must both have shape (N,), got {x.shape} and {y.shape}"
        )
    finite = np.isfinite(x) & np.isfinite(y)
    levels = np.unique(x[finite])
    means = np.array([y[finite][x[finite] == lv].mean() for lv in levels])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.MetricWarning)
        if fit is None:
            fit = metrics.fitts_fit(levels, means)
        r = metrics.fitts_correlation(levels, means)
    fig = _new_figure()
    ax = fig.add_subplot(1, 1, 1)
    if finite.sum() > levels.size:
        ax.plot(x[finite], y[finite], ".", color="0.6", ms=4, alpha=0.6, label="agents / movements")
    ax.plot(levels, means, "o", color="tab:red", label="mean MT per ID")
    a, b = fit
    if np.isfinite(a) and np.isfinite(b) and levels.size:
        xs = np.linspace(levels.min() - 0.25, levels.max() + 0.25, 2)
        lab = f"MT = {a:.3f} s + {b:.3f} s/bit · ID"
        if np.isfinite(r):
            lab += f", R_F = {r:.3f}"
        ax.plot(xs, a + b * xs, "-", color="k", lw=1.0, label=lab)
    ax.set_xlabel("index of difficulty (bits)")
    ax.set_ylabel("movement time (s)")
    ax.legend(loc="best", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def plot_fitts(ids, movement_times, path, fit=None, title=None) -> pathlib.Path:
    """Movement time against index of difficulty with the Fitts line and R_F.

    Args:
      ids: (N,) IDs (bits); may repeat (e.g. one point per seed or per rollout).
      movement_times: (N,) movement times (s).
      path: PNG file to write.
      fit: optional (a, b) of MT = a + b * ID (s, s/bit); default ``metrics.fitts_fit`` on the
        per-ID means.  The per-ID means are drawn as red dots (as in the paper) and R_F
        (Pearson r of the means) is given in the legend.
    """
    return _save(fitts_figure(ids, movement_times, fit, title), path)
