r"""Keeps an experiment run's small files in the repository before its machine is lost.

  python tools/keep_run.py WORKDIR experiments/relabelling_and_drift_2026-12/hindsight_0

copies into `<dest>/<cell>/seed_<s>/` what `experiments/README.md` lists for a kept run: its
`config.json`, `log.csv`, `summary.json` (once finished), `policy.npz`, `drift.csv`, the
`metrics.json` and `profiles.npz` of every evaluation folder (`evaluation/`, the snapshot
evaluations `analysis.drift` wrote, `evaluation_policy_<step>[_sampled]/`, and any other
`evaluation_*/`) and the policy snapshots of the steps drift.csv names (~100 KB each).
Checkpoints (~0.4 GB, mostly replay) are not kept.  Files already there are replaced.
Prints the paths written.
"""

import argparse
import csv
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from agents import workdir as workdir_lib  # noqa: E402
from agents.policy import snapshot_path  # noqa: E402

TOP_FILES = (
    workdir_lib.CONFIG_FILE,
    workdir_lib.LOG_FILE,
    workdir_lib.SUMMARY_FILE,
    workdir_lib.POLICY_FILE,
    "drift.csv",
)
EVALUATION_FILES = ("metrics.json", "profiles.npz")


def files_to_keep(workdir):
    """(relative path) of every file of `workdir` that a kept run holds and that exists."""
    keep = [name for name in TOP_FILES if os.path.exists(os.path.join(workdir, name))]
    for name in sorted(os.listdir(workdir)):
        # evaluation/ (the final policy's), evaluation_policy_<step>[_sampled]/ (analysis.drift's)
        # and any other evaluation folder (`analysis.evaluate --out evaluation_<what>`)
        if name.startswith("evaluation") and os.path.isdir(os.path.join(workdir, name)):
            for item in EVALUATION_FILES:
                if os.path.exists(os.path.join(workdir, name, item)):
                    keep.append(os.path.join(name, item))
    drift = os.path.join(workdir, "drift.csv")
    if os.path.exists(drift):
        with open(drift) as f:
            steps = sorted({int(row["step"]) for row in csv.DictReader(f)})
        for step in steps:
            snapshot = os.path.relpath(snapshot_path(workdir, step), workdir)
            if not os.path.exists(os.path.join(workdir, snapshot)):
                raise SystemExit(f"drift.csv names step {step} but {snapshot} is missing")
            keep.append(snapshot)
    return keep


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("workdir")
    parser.add_argument("dest", help="the experiment arm's folder, e.g. experiments/<exp>/<arm>")
    args = parser.parse_args(argv)
    config = workdir_lib.read_config(args.workdir)
    if not config or "env" not in config:
        raise SystemExit(f"{args.workdir} holds no readable config.json (not a training run)")
    target = os.path.join(args.dest, config["env"], f"seed_{int(config['seed'])}")
    for rel in files_to_keep(args.workdir):
        os.makedirs(os.path.dirname(os.path.join(target, rel)), exist_ok=True)
        shutil.copyfile(os.path.join(args.workdir, rel), os.path.join(target, rel))
        print(os.path.join(target, rel))


if __name__ == "__main__":
    main()
