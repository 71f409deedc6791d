"""Forking a run: a new workdir that continues another run's checkpoint with changed settings.

The study's levers are compared from one shared start: the 1e6 DEP-only warm-up steps of a
`study`-preset run (~5 CPU-minutes) are the same whatever the learner does later, so a fork
at step 1e6 with `--set mpo.hindsight_fraction=0.5` costs only the learning after it. A fork
copies the checkpoint, the log rows and the policy snapshots up to its step and records a config.json whose
settings are the source's with the changes applied (and `forked_from`); `python -m
agents.train --workdir NEW` then trains it like any resumed run. The source is not touched.

    python -m agents.fork --source W --step 1000000 --workdir W2 --set mpo.hindsight_fraction=0.5
"""

import json
import os
import shutil
import tempfile

from absl import flags

from agents import checkpoint as ckpt
from agents import cli
from agents import files
from agents import policy as policy_lib
from agents import workdir as workdir_lib
from agents.config import apply_overrides, describe_fields
from agents.loop import Trainer
from agents.presets import PRESETS


def fork(source, destination, step=None, overrides=()):
    """Creates run `destination` from checkpoint `step` of run `source` (default its newest),
    with `overrides` ("field=value" strings) applied to its settings; returns the step.

    The new settings must fit the checkpoint (network sizes, replay size, number of
    environments are in its arrays): the copied checkpoint is restored into a trainer built
    with them before the fork is put in place, so a fork that could not be resumed is refused
    (ValueError) and leaves nothing behind. The fork appears at `destination` in one rename,
    complete or not at all.
    """
    if not os.path.exists(os.path.join(source, workdir_lib.CONFIG_FILE)):
        raise ValueError(f"{source} holds no run (no config.json): give a run's workdir as source")
    if os.path.exists(destination) and os.listdir(destination):
        raise ValueError(f"{destination} exists and is not empty: give a new workdir to fork into")
    env, seed, preset, saved_overrides, config = workdir_lib.resolve_run(source)
    new_config = apply_overrides(config, list(overrides))
    checkpoints = os.path.join(source, workdir_lib.CHECKPOINT_DIR)
    steps = sorted(ckpt.saved_steps(checkpoints))
    if not steps:
        raise ValueError(f"{source} has no checkpoint to fork from")
    step = steps[-1] if step is None else int(step)
    if step not in steps:
        raise ValueError(f"{source} has no checkpoint at step {step}; it has steps {steps}")
    if step >= new_config.total_steps:
        raise ValueError(
            f"the fork would start at step {step}, at or past its budget total_steps="
            f"{new_config.total_steps}: add --set total_steps=N with N > {step}"
        )
    parent = os.path.dirname(os.path.abspath(destination))
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".fork.", dir=parent)
    try:
        # Copied first, then checked from the copy: a running source may prune it meanwhile.
        target = os.path.join(tmp, workdir_lib.CHECKPOINT_DIR, f"step_{step}")
        try:
            shutil.copytree(os.path.join(checkpoints, f"step_{step}"), target)
        except (FileNotFoundError, shutil.Error):
            raise ValueError(
                f"checkpoint step_{step} of {source} was pruned by its running trainer; fork "
                "from a newer one"
            ) from None
        _check_resumable(env, seed, new_config, *ckpt.load(target), step)
        files.write_text_atomic(
            os.path.join(tmp, workdir_lib.CHECKPOINT_DIR, "LATEST"), f"step_{step}"
        )
        workdir_lib.write_log(tmp, workdir_lib.log_rows_until(source, step))
        # The source's policy snapshots up to the fork are the fork's own past (its drift
        # points before the fork step, analysis.drift), so they travel with it.
        for snap in policy_lib.snapshot_steps(source):
            if snap <= step:
                path = policy_lib.snapshot_path(tmp, snap)
                os.makedirs(os.path.dirname(path), exist_ok=True)
                shutil.copy2(policy_lib.snapshot_path(source, snap), path)
        workdir_lib.write_config(
            tmp,
            dict(
                env=env,
                seed=seed,
                preset=preset,
                overrides=list(saved_overrides) + list(overrides),
                config=new_config.to_dict(),
                # Relative to the fork: the pair travels together (a machine's absolute
                # path would not).
                forked_from=dict(
                    workdir=os.path.relpath(os.path.abspath(source), os.path.abspath(destination)),
                    step=step,
                ),
            ),
        )
        files.fsync_dir(tmp)
        if os.path.isdir(destination):  # empty (checked above): rename replaces it
            os.rmdir(destination)
        files.replace_durably(tmp, destination)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return step


def _check_resumable(env, seed, config, arrays, meta, step):
    """Restores the checkpoint into a Trainer built with the fork's settings; ValueError
    saying which settings do not fit it."""
    try:
        Trainer(env, seed, config).load_state(arrays, meta)
    except (ckpt.CheckpointError, KeyError, ValueError) as e:
        raise ValueError(
            f"the fork's settings do not fit checkpoint step_{step} ({e}); settings that size "
            "its arrays (network and replay sizes, num_envs, use_dep) cannot change in a fork"
        ) from None


FLAGS = flags.FLAGS


def _define_flags():
    if "source" in FLAGS:
        return
    flags.DEFINE_string("source", None, "workdir of the run to fork")
    flags.DEFINE_integer("step", None, "checkpoint step to fork at (default the newest)")
    flags.DEFINE_string("workdir", None, "new run directory (must not hold anything)")
    flags.DEFINE_multi_string(
        "set",
        [],
        "changed setting field=value, e.g. mpo.hindsight_fraction=0.5;"
        " fields: " + ", ".join(describe_fields(PRESETS["paper"])),
    )


def main(argv=None):
    """Console entry point (`python -m agents.fork`)."""

    def body():
        if not FLAGS.source or not FLAGS.workdir:
            raise ValueError("--source and --workdir are required")
        step = fork(FLAGS.source, FLAGS.workdir, FLAGS.step, FLAGS.set)
        print(json.dumps({"workdir": FLAGS.workdir, "forked_from": FLAGS.source, "step": step}))
        print(f"continue it with: python -m agents.train --workdir {FLAGS.workdir}")

    cli.run(__name__, _define_flags, body, (ValueError, ckpt.CheckpointError), argv)


if __name__ == "__main__":
    main()
