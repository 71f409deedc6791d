r"""Train one MPO+DEP agent on one arm_suite cell, resumably.

  python -m agents.train --env baseline_pos_id2 --workdir runs/b2 --preset quick
  python -m agents.train --workdir runs/b2          # resume after a kill
  python -m agents.train --env hybrid_pos_vel_id4 --workdir runs/h4 --preset paper \
      --set mpo.batch_size=128 --set num_envs=20

The workdir holds config.json (the run's full configuration), log.csv (one row per
evaluation), checkpoints/ (atomic; the newest two kept), policy.npz (the latest actor, for
analysis) and summary.json once training has finished.
"""

import csv
import dataclasses
import json
import os
import sys
import time

from absl import app
from absl import flags
import numpy as np

import arm_suite
from agents import checkpoint as ckpt
from agents import cli
from agents import files
from agents import policy as policy_lib
from agents.config import TrainConfig, apply_overrides, describe_fields
from agents.loop import METRIC_KEYS, Trainer
from agents.presets import PRESETS, get_preset

LOG_COLUMNS = (
    (
        "step",
        "updates",
        "episodes",
        "wall_s",
        "cpu_s",
        "steps_per_s",
        "train_return",
        "train_success",
        "train_length",
        "eval_return",
        "eval_success",
        "eval_length",
        "target_success",
        "converged",
    )
    + METRIC_KEYS
    + ("learner_share", "acting_share", "simulation_share")
)
# Settings that may change when a finished run is extended (`--workdir W --set total_steps=N`).
EXTENDABLE = ("total_steps",)


def convergence(rows, success=0.95, consecutive=2):
    """The first log row at which the run has converged, or None.

    Converged: greedy success on random training targets (`eval_success`) and on the paper's
    evaluation target (`target_success`) both >= `success` at `consecutive` evaluations in a row;
    the row returned is the last of that run of evaluations.

    Args:
      rows: log rows in step order (dicts with float-convertible 'eval_success' and
        'target_success'; a missing or empty value counts as not met).
    """
    streak = 0
    for row in rows:
        try:
            met = float(row["eval_success"]) >= success and float(row["target_success"]) >= success
        except (KeyError, TypeError, ValueError):
            met = False
        streak = streak + 1 if met else 0
        if streak >= consecutive:
            return row
    return None


def training_finished(summary, config):
    """Whether a run's summary.json says its training is complete under `config` (a
    TrainConfig): the step budget reached, or stopped after convergence."""
    if not summary:
        return False
    return summary.get("steps", 0) >= config.total_steps or bool(summary.get("stopped_early"))


def resolve_run(workdir, env=None, seed=None, preset=None, overrides=()):
    """The run's (env, seed, preset, overrides, TrainConfig): new from the arguments, or read
    from `workdir/config.json` when resuming (arguments must then agree with it)."""
    path = os.path.join(workdir, "config.json")
    if os.path.exists(path):
        try:
            with open(path) as f:
                saved = json.load(f)
            config = TrainConfig.from_dict(saved["config"])
        except (ValueError, KeyError, TypeError) as e:
            raise ckpt.CheckpointError(f"{path} is unreadable or from an incompatible version: {e}")
        given = dict(env=env, seed=seed, preset=preset)
        clash = {k: (v, saved[k]) for k, v in given.items() if v is not None and v != saved[k]}
        if overrides and list(overrides) != saved["overrides"]:
            extended = _extend(config, overrides)
            if extended is None:
                clash["overrides"] = (list(overrides), saved["overrides"])
        else:
            extended = None
        if clash:
            raise ValueError(
                f"{workdir} already holds a run with different settings "
                f"(given, saved): {clash}; resume with --workdir alone, extend a run "
                f"with --set {EXTENDABLE[0]}=N (N larger than {config.total_steps}), or "
                "use a new workdir"
            )
        if extended is not None and extended != config:
            config = extended
            kept = [o for o in saved["overrides"] if o.split("=", 1)[0].strip() not in EXTENDABLE]
            saved["overrides"] = kept + [f"total_steps={config.total_steps}"]
            saved["config"] = config.to_dict()
            files.write_json_atomic(path, saved)
        return saved["env"], saved["seed"], saved["preset"], saved["overrides"], config
    if env is None:
        raise ValueError(
            f"{workdir} holds no run yet: give --env (one of arm_suite.ALL, e.g. "
            f"{arm_suite.ALL[0]!r})"
        )
    arm_suite.parse_name(env)
    preset = preset or "quick"
    config = apply_overrides(get_preset(preset), list(overrides))
    os.makedirs(workdir, exist_ok=True)
    seed = 0 if seed is None else int(seed)
    files.write_json_atomic(
        path,
        dict(env=env, seed=seed, preset=preset, overrides=list(overrides), config=config.to_dict()),
    )
    return env, seed, preset, list(overrides), config


def _extend(config, overrides):
    """`config` with `overrides` applied if they change nothing but a larger total_steps, else
    None."""
    try:
        changed = apply_overrides(config, list(overrides))
    except ValueError:
        return None
    if changed.total_steps < config.total_steps:
        return None
    if dataclasses.replace(changed, total_steps=config.total_steps) != config:
        return None
    return changed


class _CsvLog:
    """log.csv with one row per evaluation; rows past a restored checkpoint are dropped."""

    def __init__(self, path, resume_step):
        self.path = path
        rows = []
        if os.path.exists(path):
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(float(r["step"])) <= resume_step]
        tmp = f"{path}.tmp"
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, LOG_COLUMNS)
            writer.writeheader()
            writer.writerows({k: r.get(k, "") for k in LOG_COLUMNS} for r in rows)
        os.replace(tmp, path)
        self.rows = rows

    def write(self, row):
        row = {k: row.get(k, "") for k in LOG_COLUMNS}
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, LOG_COLUMNS).writerow(row)
        self.rows.append(row)


def _progress(total, initial, enabled):
    if not enabled:
        return None
    from tqdm import tqdm  # deferred: only interactive runs draw a bar

    return tqdm(
        total=total,
        initial=initial,
        unit="step",
        dynamic_ncols=True,
        file=sys.stderr,
        smoothing=0.05,
    )


def train(
    workdir, env=None, seed=None, preset=None, overrides=(), progress=True, on_iteration=None
):
    """Trains (or resumes) the run in `workdir` to its step budget; returns the summary dict.

    on_iteration: optional callable(trainer) after every lockstep iteration (tests use it to
    simulate a kill).
    """
    env, seed, preset, overrides, config = resolve_run(workdir, env, seed, preset, overrides)
    summary_path = os.path.join(workdir, "summary.json")
    if os.path.exists(summary_path):
        with open(summary_path) as f:
            summary = json.load(f)
        if training_finished(summary, config):
            return summary
    trainer = Trainer(env, seed, config)
    ckpt_dir = os.path.join(workdir, "checkpoints")
    latest = ckpt.latest(ckpt_dir)
    wall_before = cpu_before = 0.0
    if latest is not None:
        arrays, meta = ckpt.load(latest)
        if meta.get("env") != env or meta.get("seed") != seed:
            raise ckpt.CheckpointError(
                f"checkpoint {latest} belongs to env {meta.get('env')!r} "
                f"seed {meta.get('seed')!r}, not {env!r} seed {seed!r}"
            )
        trainer.load_state(arrays, meta)
        wall_before = float(meta.get("wall_s", 0.0))
        cpu_before = float(meta.get("cpu_s", 0.0))
    log = _CsvLog(os.path.join(workdir, "log.csv"), trainer.steps)
    start, start_steps = time.perf_counter(), trainer.steps
    cpu_start = time.process_time()
    bar = _progress(config.total_steps, trainer.steps, progress)

    def wall():
        return wall_before + time.perf_counter() - start

    def cpu():
        # Process CPU time: a time-to-result that a loaded machine inflates less than wall time.
        return cpu_before + time.process_time() - cpu_start

    def save():
        meta = dict(trainer.state_meta(), env=env, seed=seed, wall_s=wall(), cpu_s=cpu())
        ckpt.save(ckpt_dir, trainer.steps, trainer.state_arrays(), meta, config.keep_checkpoints)
        policy_lib.save_policy(os.path.join(workdir, "policy.npz"), trainer)
        saved[0] = trainer.steps

    def evaluate_and_log():
        episodes = trainer.drain_episodes()
        evaluation = trainer.evaluate(config.eval_episodes)
        on_target = trainer.evaluate(config.eval_episodes, fixed_target=True)
        timers = trainer.timers
        busy = max(sum(timers.values()), 1e-9)
        elapsed = time.perf_counter() - start
        row = dict(
            step=trainer.steps,
            updates=trainer.updates,
            episodes=trainer.episodes,
            wall_s=round(wall(), 2),
            cpu_s=round(cpu(), 2),
            steps_per_s=round((trainer.steps - start_steps) / max(elapsed, 1e-9), 1),
            eval_return=evaluation["return"],
            eval_success=evaluation["success"],
            eval_length=evaluation["length"],
            target_success=on_target["success"],
            learner_share=timers["learner"] / busy,
            acting_share=timers["acting"] / busy,
            simulation_share=timers["simulation"] / busy,
            **trainer.metrics,
        )
        if episodes:
            returns, successes, lengths = (np.array(x, float) for x in zip(*episodes))
            row.update(
                train_return=returns.mean(),
                train_success=successes.mean(),
                train_length=lengths.mean(),
            )
        row["converged"] = int(
            convergence(log.rows + [row], config.converge_success, config.converge_consecutive)
            is not None
        )
        log.write({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        if bar is not None:
            bar.set_postfix(
                eval_success=f"{evaluation['success']:.2f}",
                target=f"{on_target['success']:.2f}",
                ret=f"{evaluation['return']:.1f}",
            )
        return row

    def converged_row():
        return convergence(log.rows, config.converge_success, config.converge_consecutive)

    def stop_early():
        row = converged_row()
        return (
            config.stop_after_converged > 0
            and row is not None
            and trainer.steps >= int(float(row["step"])) + config.stop_after_converged
        )

    last_row = {}
    saved = [trainer.steps if latest is not None else None]  # the step of the newest checkpoint
    try:
        stopped_early = stop_early()
        while trainer.steps < config.total_steps and not stopped_early:
            before = trainer.steps
            trainer.step()
            if bar is not None:
                bar.update(trainer.steps - before)
            if trainer.steps // config.eval_every > before // config.eval_every:
                last_row = evaluate_and_log()
            stopped_early = stop_early()
            if trainer.steps // config.checkpoint_every > before // config.checkpoint_every:
                save()
            if on_iteration is not None:
                on_iteration(trainer)
        if last_row.get("step") != trainer.steps and not (
            log.rows and int(float(log.rows[-1]["step"])) == trainer.steps
        ):
            last_row = evaluate_and_log()
        if saved[0] != trainer.steps:  # the final step is saved once
            save()
    finally:
        if bar is not None:
            bar.close()
    if not last_row and log.rows:
        last_row = log.rows[-1]
    done = converged_row()
    summary = dict(
        env=env,
        seed=seed,
        preset=preset,
        steps=trainer.steps,
        total_steps=config.total_steps,
        updates=trainer.updates,
        episodes=trainer.episodes,
        wall_s=wall(),
        cpu_s=cpu(),
        final_eval_success=_number(last_row.get("eval_success")),
        final_target_success=_number(last_row.get("target_success")),
        final_eval_return=_number(last_row.get("eval_return")),
        converged=done is not None,
        converged_step=None if done is None else int(float(done["step"])),
        converged_wall_s=None if done is None else _number(done["wall_s"]),
        converged_cpu_s=None if done is None else _number(done.get("cpu_s")),
        stopped_early=bool(stopped_early),
        timers=trainer.timers,
    )
    files.write_json_atomic(summary_path, summary)
    return summary


def _number(value):
    """A log value (float or CSV text) as a float, None if empty."""
    if value is None or value == "":
        return None
    return float(value)


FLAGS = flags.FLAGS


def _define_flags():
    """Defined by main() only (see `agents.cli.run`)."""
    if "workdir" in FLAGS:
        return
    flags.DEFINE_string("env", None, f"arm_suite environment, e.g. {arm_suite.ALL[0]}")
    flags.DEFINE_integer("seed", None, "random seed (default 0 for a new run)")
    flags.DEFINE_string("workdir", None, "run directory (config, logs, checkpoints)")
    flags.DEFINE_enum("preset", None, sorted(PRESETS), "training budget (default quick)")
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
        summary = train(
            FLAGS.workdir, FLAGS.env, FLAGS.seed, FLAGS.preset, FLAGS.set, progress=FLAGS.progress
        )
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

    cli.run(__name__, _define_flags, body, (ValueError, ckpt.CheckpointError), argv)


if __name__ == "__main__":
    main()
