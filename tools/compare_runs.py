"""Training logs of two or more runs side by side, joined on the env step: the reading of a
paired-seed lever experiment (same seed, same warm-up, one setting changed).

  python tools/compare_runs.py RUN_A RUN_B [--columns train_success,eval_success]
  python tools/compare_runs.py experiments/relabelling_and_drift_2026-12/hindsight_0.8/\
baseline_pos_id2/seed_0 experiments/relabelling_and_drift_2026-12/hindsight_0/\
baseline_pos_id2/seed_0 --from 1000000

RUN is a run directory (a training workdir, or a kept copy under experiments/) holding
log.csv. Prints one line per
step logged by any of the runs ('-' where a run has no such row or an empty value), then for
each run the step and CPU minutes at which it met the convergence criterion
(`agents.workdir.converged_row`: the thresholds of its own config.json) and its mean CPU
seconds per 100k steps over the learning phase (steps after `--learning_from`), the per-step
cost that a lever such as fewer action samples changes.
"""

import argparse
import os
import sys

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from agents import workdir as workdir_lib  # noqa: E402

DEFAULT_COLUMNS = ("train_success", "eval_success", "target_success")


def _float(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def load(run):
    """The log rows of one run by step (int env steps); SystemExit naming the run if it has no
    log."""
    rows = workdir_lib.read_log(run)
    if not rows:
        raise SystemExit(f"{run}: no {workdir_lib.LOG_FILE} rows (is it a run directory?)")
    return {int(float(r["step"])): r for r in rows}


def cpu_per_100k(rows, learning_from):
    """Mean CPU seconds per 100k env steps over the rows after `learning_from` (steps), from
    consecutive rows' cpu_s; None if fewer than two such rows."""
    steps = sorted(s for s in rows if s >= learning_from and _float(rows[s].get("cpu_s")))
    if len(steps) < 2:
        return None
    cpu = _float(rows[steps[-1]]["cpu_s"]) - _float(rows[steps[0]]["cpu_s"])
    return 1e5 * cpu / (steps[-1] - steps[0])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run directories (two or more)")
    parser.add_argument("--columns", default=",".join(DEFAULT_COLUMNS), help="log.csv columns")
    parser.add_argument("--from", dest="start", type=int, default=0, help="first step shown")
    parser.add_argument(
        "--learning_from",
        type=int,
        default=1_100_000,
        help="steps after which a row counts as learning-phase for the CPU rate (after the "
        "study preset's 1e6 DEP-only steps and their first learning 1e5)",
    )
    args = parser.parse_args(argv)
    if len(args.runs) < 2:
        parser.error("give two or more run directories to compare")
    logs = [load(run) for run in args.runs]
    columns = [c for c in args.columns.split(",") if c]
    header = next(iter(logs[0].values())).keys()
    unknown = [c for c in columns if c not in header]
    if unknown:
        parser.error(f"unknown columns {unknown}; valid: {', '.join(header)}")

    for i, run in enumerate(args.runs):
        print(f"[{i}] {run}")
    print("step      " + "  ".join(f"{c}[{i}]" for c in columns for i in range(len(logs))))
    steps = sorted({s for rows in logs for s in rows if s >= args.start})
    for step in steps:
        cells = []
        for column in columns:
            for rows in logs:
                value = _float(rows.get(step, {}).get(column))
                width = len(column) + 3
                cells.append(f"{value:>{width}.3g}" if value is not None else "-".rjust(width))
        print(f"{step:>9} " + "  ".join(cells))

    for i, (run, rows) in enumerate(zip(args.runs, logs)):
        row = workdir_lib.converged_row(run, [rows[s] for s in sorted(rows)])
        rate = cpu_per_100k(rows, args.learning_from)
        rate_text = f"{rate:.1f} CPU-s per 100k learning steps" if rate else "no learning rows"
        if row is None:
            print(f"[{i}] not converged by step {max(rows)}; {rate_text}")
        else:
            # Logs written before cpu_s was recorded have the column empty.
            cpu_s = _float(row.get("cpu_s"))
            cost = f"{cpu_s / 60:.1f} CPU-min" if cpu_s is not None else "CPU time not logged"
            print(f"[{i}] converged at step {row['step']}, {cost}; {rate_text}")


if __name__ == "__main__":
    main()
