r"""Every reading of u_triphasic for the seeds of one cell, at every drift point: the table that
checks a disagreement with Table I against the protocol's effects (`docs/decisions.md`,
Where the agents disagree with Table I).

  python tools/pattern_checks.py results/hybrid_pos_vel_acc_id5/seed_0 \
      results/hybrid_pos_vel_acc_id5/seed_1

Each RUN holds a drift.csv (`python -m analysis.drift --both`). Prints a markdown table, one
column per run: for each evaluation action the burst reading on the mean activation at each
drift point (its pairs' burst sequences at the last point), the literal slope reading
(`u_triphasic_slopes`) at each point, and the share of kept rollouts that are triphasic one
by one (`u_triphasic_rollout_fraction`) at the last point (the stop); then p_line, v_bell and
movement time (s) at the stop.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import drift as drift_lib  # noqa: E402

ACTIONS = ("deterministic", "sampled")


def read_runs(runs):
    """[{(action, steps_after_convergence): row}] per run; exits naming a run without a
    drift table or without one of ACTIONS."""
    out = []
    for run in runs:
        rows = drift_lib.read_drift_or_exit(run)
        points = {(r["action"], int(r["steps_after_convergence"])): r for r in rows}
        missing = [a for a in ACTIONS if not any(k[0] == a for k in points)]
        if missing:
            raise SystemExit(
                f"{run}'s drift.csv has no {', '.join(missing)} rows "
                "(python -m analysis.drift --both writes both actions)"
            )
        out.append(points)
    return out


def _cell(row, key, digits=None):
    value = (row or {}).get(key, "")
    if value in ("", None):
        return "-"
    return f"{float(value):.{digits}f}" if digits is not None else str(value)


def _series(points, action, key, digits=None):
    afters = sorted(a for (act, a) in points if act == action)
    return " / ".join(_cell(points[(action, a)], key, digits) for a in afters)


def _stop(points, action):
    return points[(action, max(a for (act, a) in points if act == action))]


def table(runs, names):
    afters = sorted({a for points in runs for (_, a) in points})
    at = " / ".join(f"+{a / 1e6:g}" for a in afters) + " M"
    lines = ["| reading | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]

    def row(label, values):
        lines.append(f"| {label} | " + " | ".join(values) + " |")

    for action in ACTIONS:
        row(
            f"mean activation, {action}, at {at}",
            [
                f"{_series(p, action, 'u_triphasic')} "
                f"({_cell(_stop(p, action), 'u_triphasic_sequence')})"
                for p in runs
            ],
        )
    for action in ACTIONS:
        row(
            f"slope reading, {action}, same points",
            [_series(p, action, "u_triphasic_slopes") for p in runs],
        )
    for action in ACTIONS:
        row(
            f"share of rollouts triphasic one by one, {action}, at the stop",
            [_cell(_stop(p, action), "u_triphasic_rollout_fraction", 2) for p in runs],
        )
    row(
        "p_line / v_bell / MT (s) at the stop, deterministic",
        [
            " / ".join(
                _cell(_stop(p, "deterministic"), k, d)
                for k, d in (("p_line", 3), ("v_bell", 3), ("movement_time", 2))
            )
            for p in runs
        ],
    )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="run directories, each with a drift.csv")
    args = parser.parse_args(argv)
    names = [os.path.basename(os.path.normpath(r)) for r in args.runs]
    print(table(read_runs(args.runs), names))


if __name__ == "__main__":
    main()
