r"""Re-evaluates the finished jobs of a study directory or results folder with today's
evaluation code, without retraining, and keeps the new metrics only where the old readings
are reproduced.

  python -m study.reevaluate --study_dir results [--cells 'hybrid_*'] [--write]

An evaluation that gains a reading (a new metrics.json field) can be brought to every shipped
agent in minutes: each job's policy is replayed with the settings of its own evaluation (its
rollouts, seed and deterministic action, read from its metrics.json) in a scratch folder,
and the readings the job already had (`CHECKED`) are compared with the replay's. A job whose
readings are reproduced gets the new evaluation/metrics.json and profiles.npz (`--write`;
otherwise only the comparison is printed); a job whose readings differ (XLA's CPU numerics
differ between machine kinds, and a deterministic rollout can end a control step apart) keeps
its files, and the difference is printed, since its shipped evaluation is the one its drift
points and report were made with.
"""

import os
import shutil
import sys
import tempfile
from typing import Dict, List

from agents import workdir as workdir_lib
from analysis.evaluate import evaluate_workdir, load_metrics
from study import results as results_lib
from study.run import select_cells

CHECKED = {
    "p_line": 1e-3,
    "v_bell": 1e-3,
    "u_triphasic": 0.0,
    "u_triphasic_pairs": 0.0,
    "movement_time": 1e-3,
    "success_rate": 0.0,
}
"""The readings a replay must reproduce (largest absolute difference; movement time in s)
before its metrics replace a job's: the four metrics' inputs to Table I and the success
rate. The continuous bounds sit below the precision the report shows them at and far below
any seed spread: a replay in another process can differ by float rounding (~1e-8 in p_line),
which on a noisy model can move a few rollouts' success by one control step (measured: one
shipped job of 40, mean movement time +0.2 ms, p_line -1e-5)."""

EVALUATION_FILES = (
    os.path.join("evaluation", "metrics.json"),
    os.path.join("evaluation", "profiles.npz"),
)


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def changes(old: Dict, new: Dict) -> Dict[str, float]:
    """{reading: |new - old|} for the `CHECKED` readings (0 where both are NaN: an invalid
    v_bell stays invalid; inf where only one is)."""
    out = {}
    for key in CHECKED:
        a, b = _number(old.get(key)), _number(new.get(key))
        if a != a or b != b:
            out[key] = 0.0 if (a != a and b != b) else float("inf")
        else:
            out[key] = abs(a - b)
    return out


def differences(old: Dict, new: Dict) -> Dict[str, tuple]:
    """{reading: (old, new)} for the `CHECKED` readings that differ by more than their
    bound."""
    return {
        key: (_number(old.get(key)), _number(new.get(key)))
        for key, change in changes(old, new).items()
        if change > CHECKED[key]
    }


def replay(job_dir, old: Dict, scratch) -> str:
    """Evaluates the policy in `job_dir` with the settings of its evaluation `old` (its
    metrics.json) in a copy under `scratch` (the job's folder is not touched); returns the
    copy's folder, whose evaluation/ holds the new files."""
    settings = old.get("evaluation") or {}
    if not settings.get("deterministic", True):
        raise ValueError(
            f"{job_dir}: its evaluation sampled actions; only deterministic ones are replayed"
        )
    # The job's own folder name, which metrics.json records.
    workdir = os.path.join(scratch, os.path.basename(os.path.normpath(job_dir)))
    os.makedirs(workdir)
    for name in (workdir_lib.CONFIG_FILE, workdir_lib.POLICY_FILE):
        shutil.copyfile(os.path.join(job_dir, name), os.path.join(workdir, name))
    evaluate_workdir(
        workdir,
        num_rollouts=int(settings.get("num_rollouts", old.get("num_rollouts", 1000))),
        deterministic=True,
        seed=int(settings.get("seed", 0)),
        greedy_action=settings.get("greedy_action"),
        outlier_factor=float(settings.get("outlier_factor", 1.5)),
        num_points=int(settings.get("num_points", 100)),
        video=False,
        progress=False,
    )
    return workdir


def reevaluate(study_dir, patterns=None, write=False, log=print) -> List[Dict]:
    """Replays every finished job of `study_dir` (those of the cells matching `patterns`, a
    comma-separated string or a list, `study.run.select_cells`: ValueError naming the valid cells for one that matches none);
    returns one dict per job: job (relative), differences (beyond `CHECKED`), changes (every
    checked reading's), written."""
    cells = set(select_cells(patterns))
    done = []
    for job in results_lib.published_jobs(study_dir):
        if job.split(os.sep)[0] not in cells:
            continue
        job_dir = os.path.join(study_dir, job)
        before = load_metrics(job_dir)
        with tempfile.TemporaryDirectory(prefix="reevaluate-") as scratch:
            workdir = replay(job_dir, before, scratch)
            after = load_metrics(workdir)
            diff, change = differences(before, after), changes(before, after)
            written = bool(write and not diff)
            if written:
                for name in EVALUATION_FILES:
                    results_lib.copy_atomically(
                        os.path.join(workdir, name), os.path.join(job_dir, name)
                    )
        if diff:
            text = ", ".join(f"{k} {a:.6g} -> {b:.6g}" for k, (a, b) in diff.items())
            log(f"{job}: differs ({text}); kept")
        else:
            largest = ", ".join(f"{k} {v:.1g}" for k, v in change.items() if v)
            log(
                f"{job}: reproduced ({'changes: ' + largest if largest else 'exactly'})"
                + ("; metrics rewritten" if written else "")
            )
        done.append(dict(job=job, differences=diff, changes=change, written=written))
    return done


def main(argv=None):
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m study.reevaluate", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--study_dir", required=True, help="a study directory or results folder")
    parser.add_argument(
        "--cells", default="", help="comma-separated fnmatch patterns (default: all)"
    )
    parser.add_argument("--write", action="store_true", help="rewrite the reproduced jobs' metrics")
    args = parser.parse_args(argv)
    if not os.path.isdir(args.study_dir):
        parser.error(f"--study_dir {args.study_dir!r} is not a folder")
    try:
        done = reevaluate(args.study_dir, args.cells, write=args.write)
    except ValueError as e:
        parser.error(f"--cells: {e}")
    if not done:
        parser.error(f"no finished job in {args.study_dir!r} matches --cells {args.cells!r}")
    kept = sum(bool(d["differences"]) for d in done)
    print(f"{len(done)} job(s) replayed, {len(done) - kept} reproduced, {kept} differ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
