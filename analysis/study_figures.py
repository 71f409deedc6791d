"""The paper's composite figures (Figs. 2-6) drawn from a study's agents.

Each figure reads the agents' evaluations: `metrics.json` values (the result dicts of
`study.jobs.load_result`) and each agent's `evaluation/profiles.npz` (its mean rollout in
normalised time and its per-rollout movement times, `analysis.evaluate.write_profiles`), so a
results folder that ships those two files draws every figure.  A panel whose cells are
missing is drawn with what exists and names what is missing.  `draw_all(study_dir, results)`
writes them to `<study_dir>/figures/` and returns the paths (relative) with their captions.

Time is normalised (0 at the start, 1 at success) as in the paper's profiles; speeds in m/s,
activations in [0, 1], hand positions in m from the shoulder (analysis.figures' frame).
"""

import math
import os
import warnings
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

import arm_suite
from analysis import figures, metrics
from analysis.evaluate import load_profiles

MODELS = ("baseline", "execution_noise", "optimality_principles", "hybrid")
REQUIREMENTS = ("pos", "pos_vel", "pos_vel_acc")
IDS = (2, 3, 4, 5)
REQUIREMENT_COLOURS = {"pos": "tab:orange", "pos_vel": "tab:green", "pos_vel_acc": "tab:blue"}
PAIRS = (
    ("S", "SF", "SE", "shoulder"),
    ("B", "BF", "BE", "biarticular"),
    ("E", "EF", "EE", "elbow"),
)


class Agents:
    """The study's agents by cell: result dicts and (lazily) their profiles."""

    def __init__(self, study_dir, results: Sequence[Mapping]):
        self.study_dir = study_dir
        self.by_cell: Dict[Tuple[str, str, int], List[Mapping]] = {}
        for r in results:
            c = arm_suite.parse_name(r["cell"])
            key = (c["model"], c["requirement"], int(c["index_of_difficulty"]))
            self.by_cell.setdefault(key, []).append(r)
        self._profiles: Dict[Tuple[str, int], Optional[dict]] = {}

    def results(self, model, req, index) -> List[Mapping]:
        return self.by_cell.get((model, req, index), [])

    def profiles(self, model, req, index) -> List[dict]:
        out = []
        for r in self.results(model, req, index):
            key = (r["cell"], r["seed"])
            if key not in self._profiles:
                workdir = os.path.join(self.study_dir, r["cell"], f"seed_{r['seed']}")
                self._profiles[key] = load_profiles(workdir)
            if self._profiles[key] is not None:
                out.append(self._profiles[key])
        return out


def _missing_note(ax, missing: Sequence[str]):
    if missing:
        ax.text(
            0.02,
            0.98,
            "missing: " + ", ".join(missing),
            transform=ax.transAxes,
            fontsize=6,
            va="top",
            color="tab:red",
        )


def _name(model):
    return model.replace("_", " ")


def fig2_hand_paths(agents: Agents, index=5):
    """Fig. 2: the mean hand path of every agent, one panel per model, coloured by
    requirement, at ID `index`, with the straight line and the target's tolerance disc."""
    fig = figures._new_figure((12.0, 3.6))
    start = figures.to_plot_frame(arm_suite.START_HAND)
    target = figures.to_plot_frame(arm_suite.EVALUATION_TARGET)
    radius = arm_suite.tolerance_for_index(index)
    for k, model in enumerate(MODELS):
        ax = fig.add_subplot(1, len(MODELS), k + 1)
        missing = []
        for req in REQUIREMENTS:
            profiles = agents.profiles(model, req, index)
            if not profiles:
                missing.append(req)
            for j, p in enumerate(profiles):
                q = figures.to_plot_frame(p["mean_hand_position"])
                ax.plot(
                    q[:, 0],
                    q[:, 1],
                    color=REQUIREMENT_COLOURS[req],
                    lw=1.2,
                    alpha=0.8,
                    label=req if j == 0 else None,
                )
        ax.plot([start[0], target[0]], [start[1], target[1]], "--", color="0.4", lw=0.8)
        ax.plot(*start, "o", color="k", ms=4)
        ax.add_patch(figures.Circle(tuple(target), radius, fill=False, color="tab:red", lw=1.0))
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(_name(model), fontsize=9)
        ax.set_xlabel("forward of the shoulder (m)")
        if k == 0:
            ax.set_ylabel("up from the shoulder (m)")
        _missing_note(ax, missing)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Mean hand paths at ID {index} (one line per agent)", fontsize=10)
    return fig


def fig3_speed_profiles(agents: Agents, req="pos_vel_acc", index=5):
    """Fig. 3: the mean speed profile of every agent of each model (req, ID), their average
    and the Gaussian fitted to it (analysis.metrics.fit_gaussian_profile), with v_bell."""
    fig = figures._new_figure((12.0, 3.2))
    for k, model in enumerate(MODELS):
        ax = fig.add_subplot(1, len(MODELS), k + 1)
        profiles = agents.profiles(model, req, index)
        if profiles:
            speeds = np.stack([p["mean_speed"] for p in profiles])
            t = np.linspace(0.0, 1.0, speeds.shape[1])
            for s in speeds:
                ax.plot(t, s, color="0.6", lw=0.8)
            mean = speeds.mean(axis=0)
            ax.plot(t, mean, color="k", lw=1.8, label="mean of agents")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = metrics.fit_gaussian_profile(mean, dt=1.0 / (len(mean) - 1))
            if fit.valid:
                window = fit.window_time
                ax.plot(
                    window,
                    fit.evaluate(window),
                    "--",
                    color="tab:red",
                    lw=1.2,
                    label=f"Gaussian, R^2 {fit.r2:.2f}",
                )
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7, loc="upper right")
        _missing_note(ax, [] if profiles else [f"{req} ID {index}"])
        ax.set_title(_name(model), fontsize=9)
        ax.set_xlabel("normalised time")
        if k == 0:
            ax.set_ylabel("hand speed (m/s)")
    fig.suptitle(f"Speed profiles, {req}, ID {index}", fontsize=10)
    return fig


def fig4_muscle_patterns(agents: Agents, model="hybrid", index=5):
    """Fig. 4: the muscle activations of each pair (flexor blue, extensor red; mean over the
    agents) for the three requirements, with each pair's phase sequence."""
    fig = figures._new_figure((10.0, 7.0))
    col = {m: i for i, m in enumerate(arm_suite.MUSCLES)}
    for row, req in enumerate(REQUIREMENTS):
        profiles = agents.profiles(model, req, index)
        for c, (pair, flexor, extensor, name) in enumerate(PAIRS):
            ax = fig.add_subplot(len(REQUIREMENTS), len(PAIRS), row * len(PAIRS) + c + 1)
            if profiles:
                act = np.mean(np.stack([p["mean_activation"] for p in profiles]), axis=0)
                t = np.linspace(0.0, 1.0, act.shape[0])
                ax.plot(t, act[:, col[flexor]], color=figures.AGONIST_COLOUR, label=flexor)
                ax.plot(t, act[:, col[extensor]], color=figures.ANTAGONIST_COLOUR, label=extensor)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    label = metrics.phase_changes(act[:, col[flexor]], act[:, col[extensor]]).label
                ax.text(0.98, 0.95, label, transform=ax.transAxes, ha="right", va="top", fontsize=8)
                ax.legend(fontsize=6, loc="center right")
            _missing_note(ax, [] if profiles else [f"{req} ID {index}"])
            if row == 0:
                ax.set_title(f"{name} pair", fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{req}\nactivation", fontsize=8)
            if row == len(REQUIREMENTS) - 1:
                ax.set_xlabel("normalised time")
    fig.suptitle(f"Muscle activation patterns, {_name(model)}, ID {index}", fontsize=10)
    return fig


def fig5_third_phase(agents: Agents, pair="E", req="pos_vel_acc"):
    """Fig. 5: the duration of the third phase (fraction of the movement) over ID, for each
    model's agents whose pair is triphasic (metrics.json `u_triphasic_third_phase`)."""
    fig = figures._new_figure((6.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    missing = []
    for k, model in enumerate(MODELS):
        xs, ys = [], []
        for index in IDS:
            results = agents.results(model, req, index)
            if not results:
                missing.append(f"{model} ID {index}")
            for r in results:
                value = (r["metrics"].get("u_triphasic_third_phase") or {}).get(pair)
                if value is not None and math.isfinite(float(value)):
                    xs.append(index + 0.06 * (k - 1.5))
                    ys.append(float(value))
        style = dict(ms=7) if model == "hybrid" else dict(ms=4, alpha=0.5)
        ax.plot(xs, ys, "o", label=_name(model), **style)
    ax.set_xticks(IDS)
    ax.set_xlabel("index of difficulty (bits)")
    ax.set_ylabel(
        f"third phase of the {dict((p[0], p[3]) for p in PAIRS)[pair]} pair\n"
        "(fraction of the movement)"
    )
    ax.set_title(f"Third-phase duration, {req} (triphasic agents only)", fontsize=9)
    ax.legend(fontsize=7)
    _missing_note(ax, missing[:6] + (["..."] if len(missing) > 6 else []))
    return fig


def _fitts_line(ids, mts):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if len(ids) < 2:
            return None
        a, b = metrics.fitts_fit(ids, mts)
        r = metrics.fitts_correlation(ids, mts, min_points=3) if len(ids) >= 3 else float("nan")
    return a, b, r


def fig6_fitts(agents: Agents):
    """Fig. 6: movement time against ID per model: each requirement's agents (mean and the
    per-rollout SD as error bars), its per-ID means, the Fitts line and R_F."""
    fig = figures._new_figure((12.0, 3.6))
    for k, model in enumerate(MODELS):
        ax = fig.add_subplot(1, len(MODELS), k + 1)
        missing = []
        for j, req in enumerate(REQUIREMENTS):
            colour = REQUIREMENT_COLOURS[req]
            means, ids = [], []
            for index in IDS:
                results = agents.results(model, req, index)
                values = [
                    (float(r["metrics"]["movement_time"]), r["metrics"].get("movement_time_std"))
                    for r in results
                    if r["metrics"].get("movement_time") is not None
                    and math.isfinite(float(r["metrics"]["movement_time"]))
                ]
                if not values:
                    missing.append(f"{req} ID {index}")
                    continue
                x = index + 0.08 * (j - 1)
                for mt, sd in values:
                    sd = float(sd) if sd is not None and math.isfinite(float(sd)) else 0.0
                    ax.errorbar(x, mt, yerr=sd, fmt=".", color=colour, alpha=0.5, lw=0.8)
                ids.append(index)
                means.append(np.mean([v[0] for v in values]))
            line = _fitts_line(ids, means)
            if line is not None:
                a, b, r = line
                xs = np.array([1.8, 5.2])
                text = f"{req}" + (f", R_F {r:.3f}" if math.isfinite(r) else "")
                ax.plot(xs, a + b * xs, "-", color=colour, lw=1.0, label=text)
                ax.plot(ids, means, "o", color=colour, ms=4)
        ax.set_xticks(IDS)
        ax.set_title(_name(model), fontsize=9)
        ax.set_xlabel("index of difficulty (bits)")
        if k == 0:
            ax.set_ylabel("movement time (s)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, loc="upper left")
        if missing:
            ax.text(
                0.98,
                0.02,
                f"missing: {len(missing)} of 12 cells",
                transform=ax.transAxes,
                fontsize=6,
                ha="right",
                color="tab:red",
            )
    fig.suptitle("Movement time against ID (error bars: per-rollout SD)", fontsize=10)
    return fig


FIGURES: Tuple[Tuple[str, Callable, str], ...] = (
    ("fig2_hand_paths.png", fig2_hand_paths, "Fig. 2: mean hand paths at ID 5"),
    (
        "fig3_speed_profiles.png",
        fig3_speed_profiles,
        "Fig. 3: speed profiles of the four models, pos_vel_acc, ID 5, with the Gaussian",
    ),
    (
        "fig4_muscle_patterns.png",
        fig4_muscle_patterns,
        "Fig. 4: hybrid muscle patterns at ID 5 for the three requirements",
    ),
    (
        "fig5_third_phase.png",
        fig5_third_phase,
        "Fig. 5: duration of the elbow pair's third phase over ID, pos_vel_acc",
    ),
    ("fig6_fitts.png", fig6_fitts, "Fig. 6: movement time over ID, the Fitts fits and R_F"),
)


def draw_all(study_dir, results: Sequence[Mapping], log=print) -> List[Tuple[str, str]]:
    """Writes every figure to `<study_dir>/figures/`; returns [(relative path, caption)].  A
    figure that fails is logged and skipped: a figure must not lose the report."""
    agents = Agents(study_dir, results)
    out = []
    for name, draw, caption in FIGURES:
        rel = os.path.join("figures", name)
        try:
            figures._save(draw(agents), os.path.join(study_dir, rel))
            out.append((rel, caption))
        except Exception as e:  # noqa: BLE001
            log(f"warning: {name} not drawn: {type(e).__name__}: {e}")
    return out
