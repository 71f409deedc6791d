r"""Two runs' drift points side by side: the table of a paired-seed lever experiment's
movement (`docs/decisions.md`, Hindsight relabelling).

  python tools/drift_pairs.py results/baseline_pos_id2/seed_1 \
      experiments/relabelling_and_drift_2026-12/hindsight_0/baseline_pos_id2/seed_1

Each RUN holds a drift.csv (`python -m analysis.drift`). Prints a markdown table with one row
per steps-after-convergence point that either run has: p_line, v_bell, movement time (s) and
u_triphasic with its pairs' burst sequences, `A / B`, for one evaluation action.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import drift as drift_lib  # noqa: E402


def read_drift(run, action):
    """{steps_after_convergence: row} of run's drift.csv for one evaluation action."""
    rows = drift_lib.read_drift_or_exit(run)
    return {int(r["steps_after_convergence"]): r for r in rows if r["action"] == action}


def _number(row, key, digits):
    value = (row or {}).get(key, "")
    return f"{float(value):.{digits}f}" if value not in ("", None) else "-"


def _pattern(row):
    if not row:
        return "-"
    return f"{row['u_triphasic']} ({row['u_triphasic_sequence']})"


def table(a, b):
    lines = [
        "| + steps after convergence | p_line A / B | v_bell A / B | MT (s) A / B "
        "| u_triphasic (pairs by bursts) A / B |",
        "|---|---|---|---|---|",
    ]
    for after in sorted(set(a) | set(b)):
        ra, rb = a.get(after), b.get(after)
        lines.append(
            f"| +{after / 1e6:g}M | {_number(ra, 'p_line', 3)} / {_number(rb, 'p_line', 3)} "
            f"| {_number(ra, 'v_bell', 3)} / {_number(rb, 'v_bell', 3)} "
            f"| {_number(ra, 'movement_time', 2)} / {_number(rb, 'movement_time', 2)} "
            f"| {_pattern(ra)} / {_pattern(rb)} |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_a")
    parser.add_argument("run_b")
    parser.add_argument("--action", default="deterministic", choices=("deterministic", "sampled"))
    args = parser.parse_args(argv)
    print(table(read_drift(args.run_a, args.action), read_drift(args.run_b, args.action)))


if __name__ == "__main__":
    main()
