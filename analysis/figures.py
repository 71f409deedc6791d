"""Figures of the paper's four characteristics (PNG, matplotlib's Agg backend).

Every function draws on its own ``matplotlib.figure.Figure`` with an Agg canvas (no pyplot,
no global state, no display needed), writes a PNG, creates the parent folder, and returns
the path as a ``pathlib.Path``.

Frame: the arm's model frame has +x pointing down (gravity along +x) and +y pointing
forward.  Hand paths are drawn with forward to the right and up upward, i.e. horizontal =
y, vertical = -x; ``raw=True`` draws the model coordinates as they are (horizontal = x,
vertical = y).  (T, 3) paths use their first two coordinates (the arm moves in z = 0).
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
    "plot_velocity_profiles",
    "plot_muscle_patterns",
    "plot_fitts",
]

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


def plot_hand_paths(
    paths: Sequence,
    start,
    target,
    path,
    mean_path=None,
    target_radius: Optional[float] = None,
    raw: bool = False,
    title: Optional[str] = None,
    max_paths: int = 200,
) -> pathlib.Path:
    """Hand paths with the start, the target and the straight start-target line.

    Args:
      paths: sequence of (T_i, 2) or (T_i, 3) hand paths in the model frame, m.
      start, target: (2,) or (3,) positions, m.
      path: PNG file to write.
      mean_path: optional (T, 2/3) mean path, drawn bold.
      target_radius: optional tolerance p_tol (m), drawn as a circle around the target.
      raw: plot model coordinates unchanged (see module docstring).
      title: optional title.  max_paths: draw at most this many individual paths.
    """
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
    ax.set_aspect("equal", adjustable="datalim")
    if raw:
        ax.set_xlabel("model x (m, down)")
        ax.set_ylabel("model y (m, forward)")
    else:
        ax.set_xlabel("forward (m)")
        ax.set_ylabel("up (m)")
    ax.legend(loc="best", fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_velocity_profiles(
    speeds,
    path,
    mean=None,
    fit: Optional[metrics.GaussianFit] = None,
    time=None,
    title: Optional[str] = None,
    max_profiles: int = 200,
) -> pathlib.Path:
    """Time-normalised speed profiles, their mean and the fitted Gaussian (dashed, as in the
    paper).

    Args:
      speeds: (N, P) time-normalised speed profiles (m/s) or a sequence of (P,) arrays.
      path: PNG file to write.
      mean: optional (P,) mean profile; default the mean of ``speeds``.
      fit: optional ``metrics.GaussianFit`` of the mean profile, computed with a dt equal to
        the time step of the plot's time axis (default axis: normalised time, so
        dt = 1 / (P - 1)); drawn over its window.
      time: optional (P,) time axis; default ``linspace(0, 1, P)`` (normalised time).
    """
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
    fig = _new_figure()
    ax = fig.add_subplot(1, 1, 1)
    for row in v[:max_profiles]:
        ax.plot(t, row, color="0.6", lw=0.6, alpha=0.4)
    ax.plot(t, m, color="k", lw=2.0, label="mean")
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
    ax.set_xlabel("normalised time" if time is None else "time (s)")
    ax.set_ylabel("hand speed (m/s)")
    ax.legend(loc="best", fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_muscle_patterns(
    activations,
    path,
    muscles: Sequence[str] = metrics.MUSCLES,
    time=None,
    mark_phases: bool = True,
    title: Optional[str] = None,
    **phase_kwargs,
) -> pathlib.Path:
    """Muscle activations of the three agonist-antagonist pairs, one subplot each (S, B, E),
    agonist (flexor, blue) against antagonist (extensor, red), as in the paper's figure.

    Args:
      activations: (P, 6) activations on normalised time, columns named by ``muscles``.
      path: PNG file to write.
      time: optional (P,) axis; default ``linspace(0, 1, P)``.
      mark_phases: draw the phase changes of ``metrics.phase_changes`` (``phase_kwargs``) as
        vertical lines and give each pair's phase count in its title.
    """
    x = np.asarray(activations, dtype=float)
    muscles = tuple(muscles)
    if x.ndim != 2 or x.shape[1] != len(muscles):
        raise ValueError(f"activations must have shape (P, {len(muscles)}), got {x.shape}")
    P = x.shape[0]
    t = np.linspace(0.0, 1.0, P) if time is None else np.asarray(time, dtype=float)
    if t.shape != (P,):
        raise ValueError(f"time must have shape ({P},), got shape {t.shape}")
    col = {m: i for i, m in enumerate(muscles)}
    fig = _new_figure((5.0, 6.5))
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
            label += f" ({pattern.n_phases} phase{'s' if pattern.n_phases != 1 else ''})"
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("activation")
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("normalised time" if time is None else "time (s)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_fitts(
    ids,
    movement_times,
    path,
    fit: Optional[Tuple[float, float]] = None,
    title: Optional[str] = None,
) -> pathlib.Path:
    """Movement time against index of difficulty with the Fitts line.

    Args:
      ids: (N,) IDs (bits); may repeat (e.g. one point per rollout).
      movement_times: (N,) movement times (s).
      path: PNG file to write.
      fit: optional (a, b) of MT = a + b * ID (s, s/bit); default ``metrics.fitts_fit`` on the
        per-ID means.  The per-ID means are drawn as red dots (as in the paper) and r of the
        means is given in the legend.
    """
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
        ax.plot(x[finite], y[finite], ".", color="0.6", ms=3, alpha=0.5, label="movements")
    ax.plot(levels, means, "o", color="tab:red", label="mean MT")
    a, b = fit
    if np.isfinite(a) and np.isfinite(b) and levels.size:
        xs = np.linspace(levels.min() - 0.25, levels.max() + 0.25, 2)
        lab = f"MT = {a:.3f} + {b:.3f}·ID"
        if np.isfinite(r):
            lab += f", r = {r:.3f}"
        ax.plot(xs, a + b * xs, "-", color="k", lw=1.0, label=lab)
    ax.set_xlabel("index of difficulty (bits)")
    ax.set_ylabel("movement time (s)")
    ax.legend(loc="best", fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)
