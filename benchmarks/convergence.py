"""Convergence of a panel of cells x seeds at a preset, and the cost of the full study.

  python benchmarks/convergence.py --preset study --study_dir study_runs/convergence
  python benchmarks/convergence.py --summarize runs/run_a runs/run_b   # existing runs
  python benchmarks/convergence.py --extend_to 9000000   # then: unconverged jobs to 9e6 steps

Trains (through `study.run`, local backend: one single-threaded job per core) and
evaluates every panel job, then prints per cell and seed: whether and when (env steps, wall
and CPU minutes) the run met the convergence criterion (`agents.workdir.convergence`), its final
greedy success on the paper's evaluation target, and p_line / v_bell / u_triphasic beside the
paper's values. Ends with the full study's cost extrapolated from the panel's per-job CPU time
(48 cells x 3 seeds on 2 and on 16 cores): an extrapolation, stated as such.
"""

import argparse
import os
import sys

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import arm_suite  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402
from agents.files import read_json  # noqa: E402
from analysis import paper  # noqa: E402

PANEL = (
    "baseline_pos_id2",
    "baseline_pos_vel_id2",
    "baseline_pos_vel_acc_id3",
    "execution_noise_pos_vel_id4",
    "optimality_principles_pos_vel_acc_id5",
    "hybrid_pos_vel_acc_id5",
)
METRICS = ("p_line", "v_bell", "u_triphasic")


def _number(value):
    """A metric value as a float (dict-valued readings give their 'value'), NaN if absent."""
    if isinstance(value, dict):
        value = value.get("value", value.get("score"))
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def job_row(workdir):
    """One run directory's convergence and metrics as a dict (None where not measured)."""
    config = workdir_lib.read_config(workdir) or {}
    summary = workdir_lib.read_summary(workdir) or {}
    metrics = read_json(os.path.join(workdir, "evaluation", "metrics.json")) or {}
    row = dict(
        workdir=workdir,
        cell=config.get("env", summary.get("env")),
        seed=config.get("seed", summary.get("seed")),
        finished=bool(summary),
        steps=summary.get("steps"),
        converged=summary.get("converged"),
        converged_step=summary.get("converged_step"),
        converged_wall_s=summary.get("converged_wall_s"),
        converged_cpu_s=summary.get("converged_cpu_s"),
        wall_s=summary.get("wall_s"),
        cpu_s=summary.get("cpu_s"),
        target_success=metrics.get("success_rate", summary.get("final_target_success")),
    )
    for name in METRICS:
        row[name] = _number(metrics.get(name)) if metrics else float("nan")
    rows = [] if summary else workdir_lib.read_log(workdir)
    if rows:  # still running or killed: read progress from the log
        done = workdir_lib.convergence(rows)
        last = rows[-1]
        row.update(
            steps=int(float(last["step"])),
            wall_s=float(last["wall_s"]),
            cpu_s=float(last.get("cpu_s") or "nan"),
            target_success=float(last.get("target_success") or "nan"),
        )
        if done is not None:
            row.update(
                converged=True,
                converged_step=int(float(done["step"])),
                converged_wall_s=float(done["wall_s"]),
                converged_cpu_s=float(done.get("cpu_s") or "nan"),
            )
    return row


def _paper(name, cell):
    parsed = arm_suite.parse_name(cell)
    value = paper.paper_value(
        name, parsed["requirement"], parsed["model"], parsed["index_of_difficulty"]
    )
    return "-" if value is None else f"{value:g}"


def _fmt(value, spec=".2f"):
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    return format(value, spec)


def _label(workdir):
    """A short run name: the workdir's last component, or its parent's for study jobs."""
    parts = os.path.normpath(workdir).split(os.sep)
    name = parts[-2] if parts[-1].startswith("seed_") and len(parts) > 1 else parts[-1]
    return name[:20]


def print_table(rows):
    header = (
        f"{'run':20s} {'cell':40s} {'seed':>4s} {'conv':>5s} {'steps':>9s} {'wall min':>8s} "
        f"{'cpu min':>8s} {'target':>6s}  " + "  ".join(f"{m + ' (paper)':>16s}" for m in METRICS)
    )
    print(header)
    for row in rows:
        conv = "yes" if row["converged"] else ("no" if row["finished"] else "...")
        at = row["converged_step"] if row["converged"] else row["steps"]
        wall = row["converged_wall_s"] if row["converged"] else row["wall_s"]
        cpu = row["converged_cpu_s"] if row["converged"] else row["cpu_s"]
        metrics = "  ".join(f"{_fmt(row[m]):>7s} ({_paper(m, row['cell']):>6s})" for m in METRICS)
        print(
            f"{_label(row['workdir']):20s} "
            f"{row['cell']:40s} {row['seed']!s:>4s} {conv:>5s} {_fmt(at, 'd'):>9s} "
            f"{_fmt(wall and wall / 60, '.1f'):>8s} {_fmt(cpu and cpu / 60, '.1f'):>8s} "
            f"{_fmt(row['target_success']):>6s}  {metrics}"
        )
    print("steps / minutes: at convergence when conv = yes, else the steps and time run so far")


def cell_medians(rows):
    """Per cell: (seeds finished, seeds converged, seeds still running, median CPU minutes to
    convergence over the finished seeds), in the order the cells first appear. A finished seed
    that did not converge counts as never (infinite), so the median is infinite when half or
    more of a cell's finished seeds did not converge, and NaN when none has finished. A
    cell's CPU-time target is on this median."""
    cells = {}
    for row in rows:
        cells.setdefault(row["cell"], []).append(row)
    out = {}
    for cell, seeds in cells.items():
        finished = [r for r in seeds if r["finished"] or r["converged"]]
        minutes = [r["converged_cpu_s"] / 60 if r["converged"] else float("inf") for r in finished]
        median = float(np.median(minutes)) if minutes else float("nan")
        converged = sum(bool(r["converged"]) for r in finished)
        out[cell] = (len(finished), converged, len(seeds) - len(finished), median)
    return out


def print_cell_medians(rows, target_min=45.0):
    print(
        f"per cell: CPU minutes to convergence, median over its finished seeds (a seed that did "
        f"not converge counts as never; target <= {target_min:g})"
    )
    for cell, (finished, converged, running, median) in cell_medians(rows).items():
        if finished == 0:
            verdict = "no seed finished"
        else:
            met = "met" if median <= target_min else "not met"
            verdict = f"median {_fmt(median, '.1f') if np.isfinite(median) else 'never'} ({met})"
        running_text = f", {running} still running" if running else ""
        print(f"  {cell:40s} {converged} of {finished} converged{running_text}: {verdict}")


def print_cost(rows):
    """The full study's core-hours, extrapolated from the panel's CPU time per job."""
    # A job's whole CPU time (warm-up, learning, the margin after convergence), not only the
    # time to convergence: that is what the study pays.
    spent = [r["cpu_s"] for r in rows if r["converged"] and r["finished"] and r["cpu_s"]]
    if not spent:
        print("cost: no panel job converged, nothing to extrapolate from")
        return
    per_job_h = float(np.mean(spent)) / 3600
    total = per_job_h * 48 * 3
    print(
        f"cost (EXTRAPOLATED from {len(spent)} converged panel job(s), mean {per_job_h:.2f} "
        f"core-hours each): 48 cells x 3 seeds = {total:.0f} core-hours = "
        f"{total / 2:.0f} h on a 2-core laptop, {total / 16:.1f} h on a 16-core workstation "
        "(one single-threaded job per core); optimistic while any cell has not converged"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="study")
    parser.add_argument("--set", action="append", default=[], help="config override field=value")
    parser.add_argument("--cells", default=",".join(PANEL))
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--hardest", default="", help="cell to train with --hardest_seeds too")
    parser.add_argument("--hardest_seeds", default="1,2")
    parser.add_argument("--rollouts", type=int, default=200)
    parser.add_argument("--study_dir", default="study_runs/convergence")
    parser.add_argument("--concurrency", type=int, default=os.cpu_count())
    parser.add_argument("--summarize", nargs="*", help="only summarize these run directories")
    parser.add_argument(
        "--extend_to",
        type=int,
        default=None,
        help="after a first pass: train the jobs that have not converged on to this many steps",
    )
    args = parser.parse_args()
    if args.summarize:
        rows = [job_row(w) for w in args.summarize]
    else:
        from study import jobs as study_jobs
        from study import run

        seeds = [int(s) for s in args.seeds.split(",")]
        jobs = [(args.cells.split(","), seeds)]
        if args.hardest:
            jobs.append(([args.hardest], [int(s) for s in args.hardest_seeds.split(",")]))
        from study import backends

        try:
            for cells, job_seeds in jobs:
                run.run_study(
                    args.study_dir,
                    cells=cells,
                    seeds=job_seeds,
                    preset=args.preset,
                    overrides=args.set,
                    rollouts=args.rollouts,
                    video=False,
                    concurrency=args.concurrency,
                    extend_to=args.extend_to,
                )
        except KeyboardInterrupt as e:  # run_study said "interrupted"; the same command resumes
            sys.exit(backends.exit_status(e))
        rows = [
            job_row(study_jobs.job_dir(args.study_dir, cell, seed))
            for cells, job_seeds in jobs
            for cell in cells
            for seed in job_seeds
        ]
    print_table(rows)
    print_cell_medians(rows)
    print_cost(rows)


if __name__ == "__main__":
    main()
