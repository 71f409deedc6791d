"""One agent's movement at a glance, beside the paper's values for its cell.

Three panels from a run's evaluation (`evaluation/metrics.json` and `evaluation/profiles.npz`,
which a results folder ships): the mean hand path against the straight start-target line,
the mean hand speed on normalised time with the Gaussian fitted to it, and the mean muscle
activations of the three agonist-antagonist pairs (flexor solid, extensor dashed). The title
line gives the agent's p_line, v_bell, u_triphasic and movement time beside Table I's.

    python -m analysis.agent_card --workdir results/baseline_pos_vel_id2/seed_0 --out card.png

With `--compare OTHER_WORKDIR` a second agent (e.g. another learner's, on the same cell) is
drawn into the same panels in thin dotted lines, with its own caption line: the two
movements' shapes side by side.
"""

import os
import warnings
from typing import Mapping, Optional, Tuple

import numpy as np
from absl import app, flags

import arm_suite
from analysis import figures, metrics, paper
from analysis.evaluate import EVALUATION_DIR, load_profiles
from agents import files

PAIR_COLOURS = {"S": "tab:purple", "B": "tab:green", "E": "tab:blue"}


def _fmt(value, digits=2):
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}"


def caption(result: Mapping) -> str:
    """'p_line 0.99 (paper 0.98) | v_bell - (paper -) | ...' for a metrics.json dict."""
    cell = (result["requirement"], result["model"], int(result["index_of_difficulty"]))
    parts = []
    for metric, digits in (("p_line", 3), ("v_bell", 3), ("u_triphasic", 0)):
        ours = result.get(metric)
        theirs = paper.paper_value(metric, *cell)
        parts.append(f"{metric} {_fmt(ours, digits)} (paper {_fmt(theirs, digits)})")
    parts.append(f"MT {_fmt(result.get('movement_time'))} s")
    return " | ".join(parts)


def agent_card_figure(
    result: Mapping,
    profiles: Mapping,
    title: Optional[str] = None,
    compare: Optional[Tuple[str, Mapping, Mapping]] = None,
    label: str = "",
):
    """The card's Figure (unsaved).

    Args:
      result: a metrics.json dict (needs env, model, requirement, index_of_difficulty and the
        metric values).
      profiles: profiles.npz arrays: mean_hand_position (P, 3) m, mean_speed (P,) m/s,
        mean_activation (P, 6) in metrics.MUSCLES order.
      compare: (label, result, profiles) of a second agent drawn into the same panels (thin
        dotted lines), or None.
      label: the first agent's name in the legends and captions when `compare` is given.
    """
    fig = figures._new_figure((13.0, 3.9))
    ax_path, ax_speed, ax_muscle = (fig.add_subplot(1, 3, k + 1) for k in range(3))

    start = figures.to_plot_frame(arm_suite.START_HAND)
    target = figures.to_plot_frame(arm_suite.EVALUATION_TARGET)
    path = figures.to_plot_frame(np.asarray(profiles["mean_hand_position"], float))
    # Without a second agent the legends name the curves, not the agent.
    name = label if compare is not None and label else None
    ax_path.plot(path[:, 0], path[:, 1], color="k", lw=2.0, label=name or "mean hand path")
    if compare is not None:
        other = figures.to_plot_frame(np.asarray(compare[2]["mean_hand_position"], float))
        ax_path.plot(other[:, 0], other[:, 1], ":", color="tab:orange", lw=2.0, label=compare[0])
    ax_path.plot(*zip(start, target), "--", color="tab:green", lw=1.0, label="straight line")
    radius = arm_suite.tolerance_for_index(int(result["index_of_difficulty"]))
    ax_path.add_patch(figures.Circle(tuple(target), radius, fill=False, color="tab:red"))
    ax_path.plot(*start, "o", color="tab:blue", ms=5)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("forward of the shoulder (m)")
    ax_path.set_ylabel("up from the shoulder (m)")
    ax_path.legend(fontsize=7, loc="best")
    ax_path.set_title("hand path (straight, as in humans)", fontsize=9)

    speed = np.asarray(profiles["mean_speed"], float)
    t = np.linspace(0.0, 1.0, len(speed))
    ax_speed.plot(t, speed, color="k", lw=2.0, label=name or "mean hand speed")
    if compare is not None:
        other_speed = np.asarray(compare[2]["mean_speed"], float)
        t_other = np.linspace(0.0, 1.0, len(other_speed))
        ax_speed.plot(t_other, other_speed, ":", color="tab:orange", lw=2.0, label=compare[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.MetricWarning)
        fit = metrics.fit_gaussian_profile(speed, dt=1.0 / (len(speed) - 1))
    if fit.valid:
        window = fit.window_time
        ax_speed.plot(
            window, fit.evaluate(window), "--", color="tab:red", label=f"Gaussian, R² {fit.r2:.2f}"
        )
    else:
        ax_speed.text(0.03, 0.92, f"no bell fit: {fit.reason}", transform=ax_speed.transAxes)
    ax_speed.set_xlabel("normalised time")
    ax_speed.set_ylabel("hand speed (m/s)")
    ax_speed.legend(fontsize=7, loc="upper right")
    ax_speed.set_title("speed profile (bell-shaped, as in humans)", fontsize=9)

    activation = np.asarray(profiles["mean_activation"], float)
    if compare is not None:
        other_activation = np.asarray(compare[2]["mean_activation"], float)
        t_other = np.linspace(0.0, 1.0, len(other_activation))
    column = {m: i for i, m in enumerate(metrics.MUSCLES)}
    sequences = result.get("u_triphasic_sequence") or {}
    for pair, (flexor, extensor) in metrics.PAIRS.items():
        colour = PAIR_COLOURS.get(pair, "0.3")
        pair_label = f"{pair}: {sequences.get(pair, '?')}"
        ax_muscle.plot(t, activation[:, column[flexor]], color=colour, lw=1.5, label=pair_label)
        ax_muscle.plot(t, activation[:, column[extensor]], "--", color=colour, lw=1.2)
        if compare is not None:
            for muscle in (flexor, extensor):
                ax_muscle.plot(
                    t_other, other_activation[:, column[muscle]], ":", color=colour, lw=0.9
                )
    ax_muscle.set_xlabel("normalised time")
    ax_muscle.set_ylabel("activation (flexor solid, extensor dashed)")
    ax_muscle.legend(fontsize=7, loc="upper right")
    ax_muscle.set_title("muscle pairs (triphasic F-E-F, as in humans)", fontsize=9)

    lines = [title or result["env"]]
    if compare is None:
        lines.append(caption(result))
    else:  # solid: the first agent; dotted: the compared one
        lines.append(f"{label or 'solid'}: {caption(result)}")
        lines.append(f"{compare[0]} (dotted): {caption(compare[1])}")
    fig.suptitle("\n".join(lines), fontsize=9)
    fig.tight_layout()
    return fig


def read_evaluation(workdir, evaluation=EVALUATION_DIR):
    """(metrics.json dict, profiles.npz arrays) of `workdir`'s `evaluation` folder; ValueError
    naming what is missing and how to make it."""
    folder = os.path.join(workdir, evaluation)
    result = files.read_json(os.path.join(folder, "metrics.json"))
    profiles = load_profiles(folder)
    missing = [
        name
        for name, value in (("metrics.json", result), ("profiles.npz", profiles))
        if value is None
    ]
    if missing:
        raise ValueError(
            f"{workdir} has no readable {' or '.join(missing)} in {evaluation}/: evaluate "
            f"it first (python -m analysis.evaluate --workdir {workdir})"
        )
    return result, profiles


def write_card(
    workdir,
    out,
    title=None,
    evaluation=EVALUATION_DIR,
    compare=None,
    compare_evaluation=EVALUATION_DIR,
    label="",
    compare_label="",
) -> str:
    """Draws the card of the run at `workdir` into PNG `out`, from its `evaluation` folder
    (default evaluation/; e.g. evaluation_policy_3000000 for a snapshot's). `compare`: a
    second run's workdir drawn into the same panels from its `compare_evaluation` folder;
    the two must be of the same cell (the panels share its start, target and tolerance)."""
    result, profiles = read_evaluation(workdir, evaluation)
    other = None
    if compare:
        other_result, other_profiles = read_evaluation(compare, compare_evaluation)
        if other_result.get("env") != result.get("env"):
            raise ValueError(
                f"--compare must be a run of the same cell: {workdir} is "
                f"{result.get('env')!r}, {compare} is {other_result.get('env')!r}"
            )
        other = (compare_label or compare, other_result, other_profiles)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    figure = agent_card_figure(result, profiles, title, compare=other, label=label or workdir)
    return str(figures._save(figure, out))


_WORKDIR = flags.DEFINE_string("workdir", None, "a run's workdir with evaluation/ files")
_OUT = flags.DEFINE_string("out", None, "the PNG to write (default <workdir>/agent_card.png)")
_TITLE = flags.DEFINE_string("title", None, "a title line (default the cell's name)")
_EVALUATION = flags.DEFINE_string(
    "evaluation", EVALUATION_DIR, "the evaluation folder in the workdir to draw"
)
_COMPARE = flags.DEFINE_string(
    "compare", None, "a second run of the same cell, drawn dotted into the same panels"
)
_COMPARE_EVALUATION = flags.DEFINE_string(
    "compare_evaluation", EVALUATION_DIR, "the evaluation folder of --compare to draw"
)
_LABEL = flags.DEFINE_string("label", "", "the name of --workdir's agent (with --compare)")
_COMPARE_LABEL = flags.DEFINE_string("compare_label", "", "the name of --compare's agent")


def main(argv):
    del argv
    if not _WORKDIR.value:
        raise app.UsageError("--workdir is required: a run's folder with evaluation/ files")
    out = _OUT.value or os.path.join(_WORKDIR.value, "agent_card.png")
    try:
        print(
            write_card(
                _WORKDIR.value,
                out,
                _TITLE.value,
                _EVALUATION.value,
                compare=_COMPARE.value,
                compare_evaluation=_COMPARE_EVALUATION.value,
                label=_LABEL.value,
                compare_label=_COMPARE_LABEL.value,
            )
        )
    except ValueError as error:
        raise app.UsageError(str(error)) from None


if __name__ == "__main__":
    app.run(main)
