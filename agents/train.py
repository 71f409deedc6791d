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
analysis) and summary.json once training has finished.
"""

import csv
import dataclasses
import io
import json
import os
import signal
import sys
import time

from absl import app
from absl import flags
import numpy as np

from agents import checkpoint as ckpt
from agents import cli
from agents import environments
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


# env_seed(seed, i) = seed * 10007 + offset + i must stay a uint32 for numpy's RandomState,
# including the evaluation environments' seed + 7919 (agents.loop): 400,000 leaves room.
SEED_RANGE = (0, 400_000)


def check_seed(seed):
    """`seed` as an int; ValueError stating the valid range otherwise."""
    lo, hi = SEED_RANGE
    if isinstance(seed, bool) or int(seed) != seed or not lo <= int(seed) <= hi:
        raise ValueError(f"seed must be an integer in [{lo}, {hi}], got {seed!r}")
    return int(seed)


def resolve_run(workdir, env=None, seed=None, preset=None, overrides=()):
    """The run's (env, seed, preset, overrides, TrainConfig): new from the arguments, or read
    from `workdir/config.json` when resuming (arguments must then agree with it).

    Writes config.json for a new (or extended) run; `train` instead writes it only once the
    run has been built (see `_resolve`).
    """
    run, pending = _resolve(workdir, env, seed, preset, overrides)
    if pending is not None:
        os.makedirs(workdir, exist_ok=True)
        files.write_json_atomic(os.path.join(workdir, "config.json"), pending)
    return run


def _resolve(workdir, env=None, seed=None, preset=None, overrides=()):
    """`resolve_run` without writing: -> (run tuple, the config.json content to write or None).
    Every argument is validated here, so a bad flag fails before anything is written."""
    path = os.path.join(workdir, "config.json")
    if os.path.exists(path):
        try:
            with open(path) as f:
                saved = json.load(f)
            config = TrainConfig.from_dict(saved["config"])
            check_seed(saved["seed"])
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
        pending = None
        if extended is not None and extended != config:
            config = extended
            kept = [o for o in saved["overrides"] if o.split("=", 1)[0].strip() not in EXTENDABLE]
            saved["overrides"] = kept + [f"total_steps={config.total_steps}"]
            saved["config"] = config.to_dict()
            pending = saved
        run = (saved["env"], saved["seed"], saved["preset"], saved["overrides"], config)
        return run, pending
    if env is None:
        arm, suite_task = environments.example_names()
        raise ValueError(
            f"{workdir} holds no run yet: give --env (an arm_suite cell, e.g. {arm!r}, or a "
            f"dm_control suite task, e.g. {suite_task!r})"
        )
    environment = environments.get(env)
    preset = preset or "study"
    config = apply_overrides(get_preset(preset), list(overrides))
    if not environment.has_dep_sensor:
        # The presets ask for DEP (the paper's arm); elsewhere it is off unless asked for.
        if config.use_dep and any(o.split("=", 1)[0].strip() == "use_dep" for o in overrides):
            raise ValueError(
                f"use_dep=true needs a DEP sensor, and {env} declares none (DEP drives "
                "arm_suite's muscles from their lengths); drop --set use_dep=true"
            )
        config = dataclasses.replace(config, use_dep=False)
    if config.time_limit is None:  # the environment's own episode length, recorded
        config = dataclasses.replace(config, time_limit=environment.default_time_limit())
    seed = check_seed(0 if seed is None else seed)
    pending = dict(
        env=env, seed=seed, preset=preset, overrides=list(overrides), config=config.to_dict()
    )
    return (env, seed, preset, list(overrides), config), pending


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


def read_log(path):
    """The rows of a log.csv (dicts), [] if it does not exist; ValueError naming the file if it
    cannot be parsed. A last line without its newline (a kill mid-append) is dropped."""
    if not os.path.exists(path):
        return []
    try:
        with open(path, newline="") as f:
            text = f.read()
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        rows = list(csv.DictReader(io.StringIO(text)))
        for row in rows:
            if None in row or None in row.values() or "step" not in row:
                raise ValueError(f"row {row!r} does not match the header")
            int(float(row["step"]))
    except (OSError, UnicodeDecodeError, csv.Error, ValueError) as e:
        raise ValueError(
            f"{path} cannot be read as a training log ({e}); restore or delete it (the "
            "checkpoints do not depend on it)"
        ) from None
    return rows


def log_rows_until(path, step):
    """The rows of the log.csv at `path` up to and including `step` (see `read_log`)."""
    return [r for r in read_log(path) if int(float(r["step"])) <= step]


def write_log(path, rows):
    """Writes `rows` (dicts) as a log.csv with `LOG_COLUMNS` atomically."""
    tmp = files.temp_path(path)
    with open(tmp, "x", newline="") as f:
        writer = csv.DictWriter(f, LOG_COLUMNS)
        writer.writeheader()
        writer.writerows({k: r.get(k, "") for k in LOG_COLUMNS} for r in rows)
        f.flush()
        os.fsync(f.fileno())
    files.replace_durably(tmp, path)


class _CsvLog:
    """log.csv with one row per evaluation; rows past a restored checkpoint are dropped."""

    def __init__(self, path, resume_step):
        self.path = path
        self.rows = log_rows_until(path, resume_step)
        write_log(path, self.rows)

    def write(self, row):
        row = {k: row.get(k, "") for k in LOG_COLUMNS}
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, LOG_COLUMNS).writerow(row)
            f.flush()
            os.fsync(f.fileno())  # a row on disk before the checkpoint that follows it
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


class TrainingStopped(Exception):
    """Training stopped on request (SIGTERM/SIGINT, see `install_stop_handlers`) after saving a
    checkpoint of the step it reached; the same command resumes it."""

    def __init__(self, message, signum):
        super().__init__(message)
        self.signum = signum


# A stop request from a signal: honoured at the next lockstep iteration while a run is training
# (`listening`), so a checkpoint is never cut short by the signal itself.
_STOP = dict(signal=None, listening=False)


def _on_stop_signal(signum, frame):
    first = _STOP["signal"] is None
    _STOP["signal"] = _STOP["signal"] or signum
    if _STOP["listening"]:
        if first:
            print(
                f"agents.train: signal {signum}: stopping after a checkpoint of the current step",
                file=sys.stderr,
            )
        return  # repeated signals wait for the same checkpoint
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


def install_stop_handlers():
    """SIGTERM and SIGINT stop a training run cleanly: it saves a checkpoint of the step it
    reached and raises TrainingStopped (outside training they end the process as usual). For
    processes that run training in their main thread: the CLI and the study's job processes."""
    _STOP["signal"] = None
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, _on_stop_signal)


def stop_requested():
    """The signal number of a pending stop request, or None."""
    return _STOP["signal"]


def _warn(message):
    print(f"agents.train: warning: {message}", file=sys.stderr)


def _read_summary(path):
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            summary = json.load(f)
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ckpt.CheckpointError(
            f"{path} is unreadable ({e}); delete it to let the run finish again from its checkpoint"
        ) from None
    return summary


def _expected_checkpoint(workdir, config, summary):
    """Why this workdir must have a checkpoint (a reason string), or None if a fresh start
    loses nothing (a run killed before its first checkpoint)."""
    if summary is not None:
        return "summary.json exists"
    if os.path.exists(os.path.join(workdir, policy_lib.POLICY_FILE)):
        return f"{policy_lib.POLICY_FILE} (written with every checkpoint) exists"
    logged = [int(float(r["step"])) for r in read_log(os.path.join(workdir, "log.csv"))]
    if logged and max(logged) >= config.checkpoint_every:
        return f"log.csv reaches step {max(logged)}, past the first checkpoint"
    return None


def train(
    workdir, env=None, seed=None, preset=None, overrides=(), progress=True, on_iteration=None
):
    """Trains (or resumes) the run in `workdir` to its step budget; returns the summary dict.

    Holds the workdir's lock (agents.files.WorkdirLock) throughout: a second process on the
    same workdir fails at once with WorkdirBusy. Nothing is written before the arguments are
    validated and the run is built.

    on_iteration: optional callable(trainer) after every lockstep iteration (tests use it to
    simulate a kill).
    """
    workdir = os.fspath(workdir)
    _resolve(workdir, env, seed, preset, overrides)  # fail on bad arguments before any write
    with files.WorkdirLock(workdir), listening_for_stop():
        return _train_locked(workdir, env, seed, preset, overrides, progress, on_iteration)


class listening_for_stop:
    """While in this block, a stop signal (see `install_stop_handlers`) is a request that the
    training loop honours at its next lockstep iteration, by a checkpoint, rather than an
    exception at whatever the process is doing."""

    def __enter__(self):
        _STOP["listening"] = True

    def __exit__(self, *exc):
        _STOP["listening"] = False


def _train_locked(workdir, env, seed, preset, overrides, progress, on_iteration):
    run = TrainingRun(workdir, env, seed, preset, overrides, progress, on_iteration)
    if run.finished_summary is not None:
        return run.finished_summary
    try:
        while not run.done():
            before = run.trainer.steps
            run.trainer.step()
            run.after_step(before)
            if _STOP["signal"] is not None:
                raise run.stop()
        return run.finish()
    finally:
        run.close()


class TrainingRun:
    """One run's workdir side around its `Trainer`: restore, then per lockstep iteration
    evaluate and log (log.csv), convergence, checkpoints (checkpoints/, policy.npz), and at the
    end the final row, checkpoint and summary.json. `train` drives one; `agents.population`
    drives several, whose Trainers it steps and updates together.

    Build it under the workdir's lock (agents.files.WorkdirLock), after `_resolve` has
    validated the arguments. When the run's training had already finished, only
    `finished_summary` is set (the summary.json content) and nothing else is built.

    Args (beyond `train`'s):
      cpu_clock: callable() -> s of CPU time charged to this run so far in this process
        (default: the process's CPU time; a population charges each agent its share).
      before_save: optional callable() run before each checkpoint (a population writes the
        agent's learner state into its Trainer there).
    """

    def __init__(
        self,
        workdir,
        env,
        seed,
        preset,
        overrides,
        progress=False,
        on_iteration=None,
        cpu_clock=time.process_time,
        before_save=None,
    ):
        # Resolved again under the lock: the run may have been created or extended meanwhile.
        run, pending = _resolve(workdir, env, seed, preset, overrides)
        env, seed, preset, overrides, config = run
        self.workdir, self.env, self.seed, self.preset = workdir, env, seed, preset
        self.config = config
        self.on_iteration, self.before_save = on_iteration, before_save
        self._cpu_clock = cpu_clock
        self.bar = None
        self.summary_path = os.path.join(workdir, "summary.json")
        summary = _read_summary(self.summary_path)
        self.finished_summary = None
        if pending is None and training_finished(summary, config):
            self.finished_summary = summary
            return
        self.ckpt_dir = ckpt_dir = os.path.join(workdir, "checkpoints")
        # Safe under the lock: no live writer owns these.
        for name in files.remove_temporaries(workdir) + ckpt.remove_temporaries(ckpt_dir):
            _warn(f"removed {name}, left by a killed writer")
        self.trainer = trainer = Trainer(env, seed, config)
        restored = ckpt.restore(ckpt_dir, warn=_warn)
        if restored is None:
            reason = _expected_checkpoint(workdir, config, summary)
            if reason is not None:
                raise ckpt.CheckpointError(
                    f"{workdir} has no checkpoint but held one ({reason}): refusing to restart "
                    "from step 0 over its files. Restore checkpoints/, use a fresh --workdir, or "
                    "delete log.csv, policy.npz and summary.json to restart this run from step 0"
                )
        if pending is not None:  # the run is built: its configuration can be recorded
            files.write_json_atomic(os.path.join(workdir, "config.json"), pending)
        self.wall_before = self.cpu_before = 0.0
        if restored is not None:
            latest, arrays, meta = restored
            if meta.get("env") != env or meta.get("seed") != seed:
                raise ckpt.CheckpointError(
                    f"checkpoint {latest} belongs to env {meta.get('env')!r} "
                    f"seed {meta.get('seed')!r}, not {env!r} seed {seed!r}"
                )
            trainer.load_state(arrays, meta)
            del arrays
            if not trainer.resume_exact:
                _warn(
                    f"resuming from {latest} is not exact ({trainer.resume_problem}): the run "
                    "goes on, but not as the uninterrupted run would have (summary.json records "
                    "it)"
                )
            self.wall_before = float(meta.get("wall_s", 0.0))
            self.cpu_before = float(meta.get("cpu_s", 0.0))
            # A kill between a checkpoint and its policy.npz, or a fall-back to an older
            # checkpoint, leaves policy.npz from another step: make it the restored one's.
            policy_lib.save_policy(os.path.join(workdir, policy_lib.POLICY_FILE), trainer)
        self.log = _CsvLog(os.path.join(workdir, "log.csv"), trainer.steps)
        self.start, self.start_steps = time.perf_counter(), trainer.steps
        self.cpu_start = cpu_clock()
        self.bar = _progress(config.total_steps, trainer.steps, progress)
        # The converged log row (or None), computed when the log changes rather than scanned on
        # every lockstep iteration.
        self.converged = convergence(
            self.log.rows, config.converge_success, config.converge_consecutive
        )
        self.saved = trainer.steps if restored is not None else None  # the newest checkpoint
        self.stopped_early = self.stop_early()

    def wall(self):
        return self.wall_before + time.perf_counter() - self.start

    def cpu(self):
        # Process CPU time: a time-to-result that a loaded machine inflates less than wall time.
        return self.cpu_before + self._cpu_clock() - self.cpu_start

    def save(self):
        trainer = self.trainer
        if self.before_save is not None:
            self.before_save()
        meta = dict(
            trainer.state_meta(), env=self.env, seed=self.seed, wall_s=self.wall(), cpu_s=self.cpu()
        )
        ckpt.save(
            self.ckpt_dir, trainer.steps, trainer.state_arrays(), meta, self.config.keep_checkpoints
        )
        policy_lib.save_policy(os.path.join(self.workdir, "policy.npz"), trainer)
        self.saved = trainer.steps

    def snapshot(self):
        """Keeps the current policy as snapshots/policy_<step>.npz (config.snapshot_every). A
        kill before the next checkpoint redoes the steps and rewrites the same file."""
        if self.before_save is not None and self.saved != self.trainer.steps:
            self.before_save()
        path = policy_lib.snapshot_path(self.workdir, self.trainer.steps)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        policy_lib.save_policy(path, self.trainer)

    def evaluate_and_log(self, final=False):
        """One log row: the training episodes since the last row and, once the learner has
        updated (or at the `final` row), the greedy evaluations. Before the first update the
        greedy policy is the initial actor, whose score says nothing of learning: the study
        preset's 1e6-step warm-up spent ~1.6 CPU-min on ten such evaluations, so its rows
        carry the training columns only (their evaluation columns are empty)."""
        trainer, config, log = self.trainer, self.config, self.log
        episodes = trainer.drain_episodes()
        # Only arm_suite cells have a fixed target, and only their episodes end in success.
        has_target = trainer.environment.has_fixed_target
        evaluated = trainer.updates > 0 or final
        evaluation, on_target = dict.fromkeys(("return", "success", "length")), None
        if evaluated:
            evaluation = trainer.evaluate(config.eval_episodes)
            on_target = trainer.evaluate(config.eval_episodes, fixed_target=True)  # None: none
        timers = trainer.timers
        busy = max(sum(timers.values()), 1e-9)
        elapsed = time.perf_counter() - self.start
        row = dict(
            step=trainer.steps,
            updates=trainer.updates,
            episodes=trainer.episodes,
            wall_s=round(self.wall(), 2),
            cpu_s=round(self.cpu(), 2),
            steps_per_s=round((trainer.steps - self.start_steps) / max(elapsed, 1e-9), 1),
            eval_return=evaluation["return"],
            eval_success=evaluation["success"],
            eval_length=evaluation["length"],
            target_success=None if on_target is None else on_target["success"],
            learner_share=timers["learner"] / busy,
            acting_share=timers["acting"] / busy,
            simulation_share=timers["simulation"] / busy,
            **trainer.metrics,
        )
        if episodes:
            returns, successes, lengths = (np.array(x, float) for x in zip(*episodes))
            row.update(train_return=returns.mean(), train_length=lengths.mean())
            if has_target:
                row["train_success"] = successes.mean()
        if has_target:  # convergence needs the fixed target
            if self.converged is None:  # the first converged row stays the converged row
                self.converged = convergence(
                    log.rows + [row], config.converge_success, config.converge_consecutive
                )
            row["converged"] = int(self.converged is not None)
        log.write({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        if self.bar is not None and evaluated:
            shown = dict(ret=f"{evaluation['return']:.1f}")
            if has_target:
                shown.update(
                    eval_success=f"{evaluation['success']:.2f}",
                    target=f"{on_target['success']:.2f}",
                )
            self.bar.set_postfix(**shown)

    def stop_early(self):
        row = self.converged
        return (
            self.config.stop_after_converged > 0
            and row is not None
            and self.trainer.steps >= int(float(row["step"])) + self.config.stop_after_converged
        )

    def done(self):
        """Whether training is over: the step budget reached, or stopped after convergence."""
        return self.trainer.steps >= self.config.total_steps or self.stopped_early

    def after_step(self, before):
        """The bookkeeping after one lockstep iteration that began at step `before`: progress,
        evaluation and log row, early stop, checkpoint, the on_iteration hook."""
        trainer, config = self.trainer, self.config
        if self.bar is not None:
            self.bar.update(trainer.steps - before)
        if trainer.steps // config.eval_every > before // config.eval_every:
            self.evaluate_and_log(final=trainer.steps >= config.total_steps)
        self.stopped_early = self.stop_early()
        if trainer.steps // config.checkpoint_every > before // config.checkpoint_every:
            self.save()
        every = config.snapshot_every
        if every and trainer.steps // every > before // every:
            self.snapshot()
        if self.on_iteration is not None:
            self.on_iteration(trainer)

    def stop(self):
        """Saves the step reached (once) on a stop request; returns the TrainingStopped to
        raise."""
        if self.saved != self.trainer.steps:
            self.save()
        return TrainingStopped(
            f"stopped by signal {_STOP['signal']} at step {self.trainer.steps} (checkpoint "
            f"saved); resume with --workdir {self.workdir}",
            _STOP["signal"],
        )

    def finish(self):
        """The final log row and checkpoint (each once), then summary.json; returns the summary."""
        trainer, config, log = self.trainer, self.config, self.log
        try:
            if not (log.rows and int(float(log.rows[-1]["step"])) == trainer.steps):
                self.evaluate_and_log(final=True)
            if self.saved != trainer.steps:  # the final step is saved once
                self.save()
        finally:
            self.close()
        # The final values as logged (6 significant digits), whether this process logged the row
        # or a killed one did: the summary of a resumed run is the uninterrupted run's.
        last_row = log.rows[-1] if log.rows else {}
        done = self.converged
        summary = dict(
            env=self.env,
            seed=self.seed,
            preset=self.preset,
            steps=trainer.steps,
            total_steps=config.total_steps,
            updates=trainer.updates,
            episodes=trainer.episodes,
            wall_s=self.wall(),
            cpu_s=self.cpu(),
            final_eval_success=_number(last_row.get("eval_success")),
            final_target_success=_number(last_row.get("target_success")),
            final_eval_return=_number(last_row.get("eval_return")),
            converged=done is not None,
            converged_step=None if done is None else int(float(done["step"])),
            converged_wall_s=None if done is None else _number(done["wall_s"]),
            converged_cpu_s=None if done is None else _number(done.get("cpu_s")),
            stopped_early=bool(self.stopped_early),
            resumes=trainer.resumes,
            resumes_exact=trainer.resumes_exact,
            timers=trainer.timers,
        )
        files.write_json_atomic(self.summary_path, summary)
        return summary

    def close(self):
        """Closes the progress bar (idempotent)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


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
        install_stop_handlers()
        try:
            summary = train(
                FLAGS.workdir,
                FLAGS.env,
                FLAGS.seed,
                FLAGS.preset,
                FLAGS.set,
                progress=FLAGS.progress,
            )
        except TrainingStopped as e:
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
