r"""Train one MPO+DEP agent on one arm_suite cell, or an MPO agent on a dm_control suite task,
resumably.

  python -m agents.train --env baseline_pos_id2 --workdir runs/b2 --preset study
  python -m agents.train --workdir runs/b2          # resume after a kill
  python -m agents.train --env hybrid_pos_vel_id4 --workdir runs/h4 --preset paper \
      --set mpo.batch_size=128 --set num_envs=20
  python -m agents.train --env dm_control/cartpole-balance --workdir runs/cp --preset paper \
      --set num_envs=1 --set mpo.steps_before_batches=10000

Environments other than arm_suite cells (see agents.environments) train without DEP (Tonic's
uniform warm-up) and have no fixed-target evaluation: their log leaves the success,
target_success and converged columns empty, and such a run never records convergence.

The workdir holds config.json (the run's full configuration), log.csv (one row per
evaluation), checkpoints/ (atomic; the newest two kept), policy.npz (the latest actor, for
analysis) and summary.json once training has finished (agents.workdir). SIGTERM or SIGINT
stops the run after a checkpoint of the step it reached, exit status 128 + the signal; the
same command resumes it (agents.training).
"""

import json
import sys

from absl import app
from absl import flags

from agents import checkpoint as ckpt
from agents import cli
from agents import files
from agents import training
from agents.config import describe_fields
from agents.presets import PRESETS

FLAGS = flags.FLAGS


def _define_flags():
    """Defined by main() only (see `agents.cli.run`)."""
    if "workdir" in FLAGS:
        return
    flags.DEFINE_string(
        "env",
        None,
        "environment: an arm_suite cell (e.g. baseline_pos_id2) or a dm_control suite task "
        "dm_control/<domain>-<task> (e.g. dm_control/cartpole-balance)",
    )
    flags.DEFINE_integer("seed", None, "random seed (default 0 for a new run)")
    flags.DEFINE_string("workdir", None, "run directory (config, logs, checkpoints)")
    flags.DEFINE_enum("preset", None, sorted(PRESETS), "training budget (default study)")
    flags.DEFINE_multi_string(
        "set",
        [],
        "config override field=value, e.g. mpo.batch_size=128;"
        " fields: " + ", ".join(describe_fields(PRESETS["paper"])),
    )
    flags.DEFINE_bool("progress", True, "show a progress bar")


def main(argv=None):
    """Console entry point (`arm-train`, `python -m agents.train`)."""

    def body():
        if not FLAGS.workdir:
            raise app.UsageError("--workdir is required")
        training.install_stop_handlers()
        try:
            summary = training.train(
                FLAGS.workdir,
                FLAGS.env,
                FLAGS.seed,
                FLAGS.preset,
                FLAGS.set,
                progress=FLAGS.progress,
            )
        except training.TrainingStopped as e:
            print(f"agents.train: {e}", file=sys.stderr)
            sys.exit(128 + e.signum)  # the shell's convention for "ended by this signal"
        print(
            json.dumps(
                {
                    k: summary.get(k)
                    for k in (
                        "env",
                        "steps",
                        "wall_s",
                        "final_eval_success",
                        "final_target_success",
                        "converged",
                        "converged_step",
                    )
                }
            )
        )

    cli.run(
        __name__, _define_flags, body, (ValueError, ckpt.CheckpointError, files.WorkdirBusy), argv
    )


if __name__ == "__main__":
    main()
