"""Training one run in its workdir, resumably: `train`, the per-run bookkeeping
`TrainingRun` (restore, evaluation rows, convergence, checkpoints, summary) around a
`agents.loop.Trainer`, the workdir lock, and stopping cleanly on SIGTERM/SIGINT.

The files it writes and their formats are agents.workdir's (config.json, log.csv,
summary.json), agents.checkpoint's (checkpoints/) and agents.policy's (policy.npz,
snapshots/). The command line is agents.train; agents.population drives several
`TrainingRun`s in one process.
"""

import os
import signal
import sys
import time

import numpy as np

from agents import checkpoint as ckpt
from agents import files
from agents import machine
from agents import policy as policy_lib
from agents import workdir as workdir_lib
from agents.loop import Trainer


class TrainingStopped(Exception):
    """Training stopped on request (SIGTERM/SIGINT, see `install_stop_handlers`) after saving a
    checkpoint of the step it reached; the same command resumes it."""

    def __init__(self, message, signum):
        super().__init__(message)
        self.signum = signum


# The stop request. Module-global because signal dispositions are process-wide: one handler
# per process (`install_stop_handlers`), which must reach whichever run (`train`) or
# population (agents.population) is training in the main thread. signal: the number of the
# first stop signal received, None if none; listening: True while a training loop honours it
# at its next lockstep iteration (`listening_for_stop`), so a checkpoint is never cut short by
# the signal itself.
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


class listening_for_stop:
    """While in this block, a stop signal (see `install_stop_handlers`) is a request that the
    training loop honours at its next lockstep iteration, by a checkpoint, rather than an
    exception at whatever the process is doing."""

    def __enter__(self):
        _STOP["listening"] = True

    def __exit__(self, *exc):
        _STOP["listening"] = False


def _warn(message):
    print(f"agents.train: warning: {message}", file=sys.stderr)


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


def _number(value):
    """A log value (float or CSV text) as a float, None if empty."""
    if value is None or value == "":
        return None
    return float(value)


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
    workdir_lib.resolve(workdir, env, seed, preset, overrides)  # bad arguments: before any write
    with files.WorkdirLock(workdir), listening_for_stop():
        return _train_locked(workdir, env, seed, preset, overrides, progress, on_iteration)


def _train_locked(workdir, env, seed, preset, overrides, progress, on_iteration):
    run = TrainingRun(workdir, env, seed, preset, overrides, progress, on_iteration)
    if run.finished_summary is not None:
        return run.finished_summary
    try:
        while not run.done():
            before = run.trainer.steps
            run.trainer.step()
            run.after_step(before)
            if stop_requested() is not None:
                raise run.stop()
        return run.finish()
    finally:
        run.close()


class TrainingRun:
    """One run's workdir side around its `Trainer`: restore, then per lockstep iteration
    evaluate and log (log.csv), convergence, checkpoints (checkpoints/, policy.npz), and at the
    end the final row, checkpoint and summary.json. `train` drives one; `agents.population`
    drives several, whose Trainers it steps and updates together.

    Build it under the workdir's lock (agents.files.WorkdirLock), after
    `agents.workdir.resolve` has validated the arguments. When the run's training had already
    finished, only `finished_summary` is set (the summary.json content) and nothing else is
    built.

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
        run, pending = workdir_lib.resolve(workdir, env, seed, preset, overrides)
        env, seed, preset, overrides, config = run
        self.workdir, self.env, self.seed, self.preset = workdir, env, seed, preset
        self.config = config
        self.on_iteration, self.before_save = on_iteration, before_save
        self._cpu_clock = cpu_clock
        self.bar = None
        summary = workdir_lib.load_summary(workdir)
        self.finished_summary = None
        if pending is None and workdir_lib.training_finished(summary, config):
            self.finished_summary = summary
            return
        self.ckpt_dir = ckpt_dir = os.path.join(workdir, workdir_lib.CHECKPOINT_DIR)
        # Safe under the lock: no live writer owns these.
        for name in files.remove_temporaries(workdir) + ckpt.remove_temporaries(ckpt_dir):
            _warn(f"removed {name}, left by a killed writer")
        self.trainer = trainer = Trainer(env, seed, config)
        restored = ckpt.restore(ckpt_dir, warn=_warn)
        if restored is None:
            reason = workdir_lib.expected_checkpoint(workdir, config, summary)
            if reason is not None:
                raise ckpt.CheckpointError(
                    f"{workdir} has no checkpoint but held one ({reason}): refusing to restart "
                    "from step 0 over its files. Restore checkpoints/, use a fresh --workdir, or "
                    "delete log.csv, policy.npz and summary.json to restart this run from step 0"
                )
        if pending is not None:  # the run is built: its configuration can be recorded
            workdir_lib.write_config(workdir, pending)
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
            policy_lib.save_policy(os.path.join(workdir, workdir_lib.POLICY_FILE), trainer)
        self.log = workdir_lib.CsvLog(workdir, trainer.steps)
        self.start, self.start_steps = time.perf_counter(), trainer.steps
        self.cpu_start = cpu_clock()
        self.bar = _progress(config.total_steps, trainer.steps, progress)
        # The converged log row (or None), computed when the log changes rather than scanned on
        # every lockstep iteration.
        self.converged = workdir_lib.convergence(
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
        policy_lib.save_policy(os.path.join(self.workdir, workdir_lib.POLICY_FILE), trainer)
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
                self.converged = workdir_lib.convergence(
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
        signum = stop_requested()
        return TrainingStopped(
            f"stopped by signal {signum} at step {self.trainer.steps} (checkpoint "
            f"saved); resume with --workdir {self.workdir}",
            signum,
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
            cpu_kind=machine.cpu_kind(),  # of the process that finished the run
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
        workdir_lib.write_summary(self.workdir, summary)
        return summary

    def close(self):
        """Closes the progress bar (idempotent)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
