"""Overhead of the study runner: two tiny cells through `study.run` (local backend, one
job at a time) against the same two cells trained and evaluated in one plain process loop.

  python benchmarks/study_overhead.py [--cells baseline_pos_id2,baseline_pos_vel_id2]
      [--preset tiny] [--rollouts 5]

The loop runs first, in this process (its imports of the trainer and evaluator are inside the
timer); the study then spawns a fresh process per job, which pays interpreter start, imports
and JAX compilation again for every job: that is the overhead measured.  Wall and CPU seconds
(this process plus its children) are printed; on a shared machine CPU time is the steadier.
"""

import argparse
import os
import resource
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from study import run as study  # noqa: E402


def _cpu():
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def direct(root, cells, preset, rollouts):
    """Train then evaluate each cell in this process, one after the other."""
    from agents.training import train
    from analysis.evaluate import evaluate_workdir

    for cell in cells:
        workdir = os.path.join(root, cell)
        train(workdir, env=cell, seed=0, preset=preset, progress=False)
        evaluate_workdir(workdir, num_rollouts=rollouts, seed=0, video=False, progress=False)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", default="baseline_pos_id2,baseline_pos_vel_id2")
    parser.add_argument("--preset", default="tiny")
    parser.add_argument("--rollouts", type=int, default=5)
    args = parser.parse_args()
    cells = study.select_cells(args.cells)
    with tempfile.TemporaryDirectory(prefix="study_overhead_") as root:
        t, c = time.perf_counter(), _cpu()
        direct(os.path.join(root, "direct"), cells, args.preset, args.rollouts)
        direct_s, direct_cpu = time.perf_counter() - t, _cpu() - c

        t, c = time.perf_counter(), _cpu()
        out = study.run_study(
            os.path.join(root, "study"),
            cells,
            seeds=[0],
            preset=args.preset,
            rollouts=args.rollouts,
            video=False,
            backend="local",
            concurrency=1,
            retries=0,
        )
        study_s, study_cpu = time.perf_counter() - t, _cpu() - c
    if out["failures"]:
        raise SystemExit(f"study jobs failed: {out['failures']}")
    print(f"cells: {', '.join(cells)} (preset {args.preset}, {args.rollouts} rollouts, no video)")
    print(f"direct loop, one process : {direct_s:7.1f} s wall  {direct_cpu:7.1f} s CPU")
    print(f"study, local backend, c=1: {study_s:7.1f} s wall  {study_cpu:7.1f} s CPU")
    print(
        f"ratio study / direct     : {study_s / direct_s:7.2f} wall  "
        f"{study_cpu / direct_cpu:7.2f} CPU"
    )
    print(f"overhead per job         : {(study_s - direct_s) / len(cells):7.1f} s wall")


if __name__ == "__main__":
    main()
