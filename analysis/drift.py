r"""How an agent's movement changes with training length: its policy snapshots evaluated.

A run trained with `--set snapshot_every=N` keeps its policy every N steps
(`agents.policy.snapshot_steps`).  `drift(workdir, steps)` evaluates the snapshots at the given
training steps (env steps) with `analysis.evaluate` and returns one row per step and
evaluation action; `python -m analysis.drift` writes them to `<workdir>/drift.csv` (this
module owns that file) and prints them.  Steps can be absolute or relative to the run's
convergence step (`--after_convergence`):

  python -m analysis.drift --workdir runs/bp2 --after_convergence 0,400000,800000,1600000 \
      --rollouts 1000 --both

`--both` evaluates each snapshot with the deterministic action and with sampled actions.
`--actions` names them instead, from ACTIONS: besides the run's own deterministic action and
sampled actions, a named deterministic action (`mean`: the Gaussian mean; `executed_mean`:
the mean of the executed, clipped action), so that runs whose presets act differently when
evaluated (e.g. the `paper` preset's `mean` and the study's `executed_mean`) can be read
with the same action.
"""

import csv
import io
import math
import os
from typing import Dict, List, Optional, Sequence

from agents import workdir as workdir_lib
from agents.files import write_text_atomic
from agents.mpo.acting import GREEDY_ACTIONS

DRIFT_FILE = "drift.csv"
ACTIONS = ("deterministic", "sampled") + tuple(GREEDY_ACTIONS)
"""Evaluation actions of drift rows: the run's own greedy action, sampled actions, and the
two named greedy actions (agents.policy's `greedy_action`)."""
COLUMNS = (
    "step",
    "steps_after_convergence",
    "action",
    "success_rate",
    "p_line",
    "v_bell",
    "u_triphasic",
    "u_triphasic_pairs",
    "u_triphasic_sequence",
    "u_triphasic_slopes",
    "u_triphasic_rollout_fraction",
    "movement_time",
    "movement_time_std",
    "num_rollouts",
    "num_kept",
)


def converged_step(workdir) -> Optional[int]:
    """The run's convergence step (env steps; summary.json's, or for a run still training its
    log read by the run's own criterion, `agents.workdir.converged_row`), or None."""
    summary = workdir_lib.read_summary(workdir) or {}
    if summary.get("converged_step") is not None:
        return int(summary["converged_step"])
    row = workdir_lib.converged_row(workdir)
    return None if row is None else int(float(row["step"]))


def resolve_steps(workdir, steps=(), after_convergence=()) -> List[int]:
    """Absolute snapshot steps from `steps` and offsets `after_convergence` (env steps);
    ValueError naming the kept steps when one has no snapshot."""
    from agents.policy import snapshot_steps

    kept = snapshot_steps(workdir)
    wanted = [int(s) for s in steps]
    if after_convergence:
        start = converged_step(workdir)
        if start is None:
            raise ValueError(f"{workdir} has not converged: give absolute --steps instead")
        wanted += [start + int(d) for d in after_convergence]
    missing = [s for s in wanted if s not in kept]
    if missing:
        raise ValueError(
            f"{workdir} keeps no snapshot at step(s) {missing}; kept: "
            + (f"{kept[0]}..{kept[-1]} ({len(kept)} snapshots)" if kept else "none")
        )
    return sorted(set(wanted))


def _row(metrics: Dict, step, start, action) -> Dict:
    row = {k: metrics.get(k) for k in COLUMNS if k in metrics}
    row.update(
        step=step,
        steps_after_convergence=None if start is None else step - start,
        action=action,
        u_triphasic_sequence=" / ".join(
            f"{k} {v}" for k, v in (metrics.get("u_triphasic_sequence") or {}).items()
        ),
    )
    return row


def drift(
    workdir,
    steps: Sequence[int],
    num_rollouts: int = 1000,
    actions: Sequence[str] = ("deterministic",),
    seed: int = 0,
) -> List[Dict]:
    """Evaluates the snapshots of `steps` (absolute env steps) with each of `actions` (from
    ACTIONS: 'deterministic', the run's greedy action; 'sampled'; 'mean' or 'executed_mean',
    that greedy action); each evaluation is kept in
    `<workdir>/evaluation_policy_<step>[_<action>]/` (no suffix for 'deterministic').
    Returns one row (COLUMNS) per step and action."""
    from analysis.evaluate import evaluate_workdir, evaluation_dir

    for action in actions:
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {', '.join(ACTIONS)}; got {action!r}")
    start = converged_step(workdir)
    rows = []
    for step in steps:
        for action in actions:
            out = evaluation_dir(step) + ("" if action == "deterministic" else f"_{action}")
            metrics = evaluate_workdir(
                workdir,
                num_rollouts=num_rollouts,
                deterministic=action != "sampled",
                seed=seed,
                video=False,
                progress=False,
                policy_step=step,
                out_dir=out,
                greedy_action=action if action in GREEDY_ACTIONS else None,
            )
            rows.append(_row(metrics, step, start, action))
    return rows


def _cell(value):
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.6g}"
    return "" if value is None else value


def write_drift(workdir, rows) -> str:
    """Merges `rows` into `<workdir>/drift.csv` (a row replaces an earlier one of the same
    step and action); returns its path."""
    path = os.path.join(workdir, DRIFT_FILE)
    merged = {(int(r["step"]), r["action"]): r for r in read_drift(workdir)}
    merged.update({(int(r["step"]), r["action"]): r for r in rows})
    text = io.StringIO()
    writer = csv.DictWriter(text, COLUMNS)
    writer.writeheader()
    for key in sorted(merged):
        writer.writerow({k: _cell(merged[key].get(k)) for k in COLUMNS})
    write_text_atomic(path, text.getvalue())
    return path


def read_drift(workdir) -> List[Dict]:
    """The rows of `<workdir>/drift.csv` (strings as written), [] when there is none."""
    path = os.path.join(workdir, DRIFT_FILE)
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def read_drift_or_exit(workdir) -> List[Dict]:
    """read_drift for the command-line tools that compare runs: exits naming the run when it
    has no drift table."""
    rows = read_drift(workdir)
    if not rows:
        raise SystemExit(f"{workdir} has no {DRIFT_FILE} (python -m analysis.drift writes it)")
    return rows


def main(argv=None):
    from absl import app, flags

    from agents import cli

    FLAGS = flags.FLAGS

    def define():
        if "after_convergence" in FLAGS:
            return
        flags.DEFINE_string("workdir", None, "training run with policy snapshots")
        flags.DEFINE_list("steps", [], "snapshot steps (env steps) to evaluate")
        flags.DEFINE_list(
            "after_convergence", [], "snapshot steps relative to the run's convergence step"
        )
        flags.DEFINE_integer("rollouts", 1000, "evaluation rollouts per snapshot and action")
        flags.DEFINE_bool("both", False, "also evaluate with sampled actions")
        flags.DEFINE_list(
            "actions", [], f"evaluation actions instead of --both, from {', '.join(ACTIONS)}"
        )
        flags.DEFINE_integer("seed", 0, "seed of the rollouts")

    def body():
        if not FLAGS.workdir:
            raise app.UsageError("--workdir is required")
        if not FLAGS.steps and not FLAGS.after_convergence:
            raise app.UsageError("give --steps or --after_convergence")
        steps = resolve_steps(FLAGS.workdir, FLAGS.steps, FLAGS.after_convergence)
        actions = ("deterministic", "sampled") if FLAGS.both else ("deterministic",)
        if FLAGS.actions:  # drift() names an unknown one and the valid ones
            actions = tuple(FLAGS.actions)
        rows = drift(FLAGS.workdir, steps, FLAGS.rollouts, actions, FLAGS.seed)
        path = write_drift(FLAGS.workdir, rows)
        for row in rows:
            print(", ".join(f"{k}={_cell(row.get(k))}" for k in COLUMNS))
        print(f"wrote {path}")

    cli.run(__name__, define, body, (FileNotFoundError, ValueError), argv)


if __name__ == "__main__":
    main()
