"""One job of the study: train one (cell, seed) agent, then evaluate it; and its state on disk.

`run_job(job)` is the job itself, run in a fresh process by every backend (study.backends):
JAX and fork do not mix, and a fresh process frees the learner's memory.  A job's files live in
its workdir `<study_dir>/<cell>/seed_<s>` (a training run's workdir, agents.workdir, with
`evaluation/metrics.json`, `job.json`, `job.log` and `progress.json` beside the training's
files).  `is_finished`, `load_result` and `scan_results` read that state back from the files
alone, whichever run (or process) wrote them.

Nothing here imports JAX or Ray at module level.
"""

import dataclasses
import os
import shutil
import sys
import time
import traceback
from typing import List, Optional, Tuple


import arm_suite  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402
from agents.files import WorkdirLock, read_json, to_json_types, write_json_atomic  # noqa: E402
from analysis.report import SUMMARY_KEYS  # noqa: E402

TRACEBACK_LINES = 12
"""How many last lines of a failed job's traceback are kept in failures.json / the report."""


class InjectedFailure(RuntimeError):
    """Raised by a job told to fail (a test hook: Job.fail_attempts)."""


@dataclasses.dataclass(frozen=True)
class Job:
    """One (cell, seed) agent of the study.

    workdir: absolute path of the run (`<study_dir>/<cell>/seed_<s>`).  attempt: 0 for the first
    try, 1.. for retries.  fail_attempts: test hook, the job raises InjectedFailure while
    attempt < fail_attempts (before any work).
    """

    cell: str
    seed: int
    workdir: str
    preset: str
    overrides: Tuple[str, ...] = ()
    rollouts: int = 1000
    video: bool = True
    attempt: int = 0
    fail_attempts: int = 0
    # (host, pid) of the study driver: a job on the same host stops when the driver dies.
    driver: Optional[Tuple[str, int]] = None
    # A converged job drops its checkpoints (~0.4 GB each, mostly replay) once evaluated
    # unless this is set; an unconverged one keeps its newest, which --extend_to trains on from.
    keep_checkpoints: bool = False
    # Snapshot steps after convergence (env steps) at which a converged job's policy is also
    # evaluated, deterministic and sampled, into drift.csv (analysis.drift): how far the
    # movement still moved before the stop.
    drift: Tuple[int, ...] = ()

    @property
    def name(self):
        return f"{self.cell}/seed_{self.seed}"


@dataclasses.dataclass
class Outcome:
    """A finished attempt: ok with the job's result dict, or not ok with the error text."""

    ok: bool
    result: Optional[dict] = None
    error: str = ""


def last_lines(text, n=TRACEBACK_LINES):
    return "\n".join(text.rstrip().splitlines()[-n:])


def checkpoint_step(workdir):
    """Step of the workdir's newest checkpoint (0 when there is none)."""
    pointer = os.path.join(workdir, workdir_lib.CHECKPOINT_DIR, "LATEST")
    try:
        with open(pointer) as f:
            return int(f.read().strip().split("_")[-1])
    except (OSError, ValueError):
        return 0


def figures_of(workdir):
    """Figure and video files the evaluation wrote (paths relative to the workdir), sorted."""
    root = os.path.join(workdir, "evaluation")
    found = []
    for base, _, files in os.walk(root):
        for name in files:
            if name.lower().endswith((".png", ".svg", ".pdf", ".mp4", ".gif")):
                found.append(os.path.relpath(os.path.join(base, name), workdir))
    return sorted(found)


PROGRESS_FILE = "progress.json"

PROGRESS_EVERY_S = 20.0
"""A job rewrites `<workdir>/progress.json` at most this often (s) while it trains."""


def write_progress(workdir, **fields):
    """`<workdir>/progress.json`: the job's phase and counters, read by the study's progress
    lines and its --status view (`study.status.job_progress`); `updated` is epoch s."""
    write_json_atomic(
        os.path.join(workdir, PROGRESS_FILE), dict(fields, updated=time.time(), pid=os.getpid())
    )


def progress_writer(workdir, every=PROGRESS_EVERY_S):
    """agents.training.train's on_iteration hook: progress.json with steps, total_steps and the env
    steps/s since the previous write, at most every `every` s (a clock read otherwise)."""
    last = {"time": None, "steps": 0}

    def hook(trainer):
        now = time.monotonic()
        if last["time"] is not None and now - last["time"] < every:
            return
        rate = None
        if last["time"] is not None:
            rate = (trainer.steps - last["steps"]) / max(now - last["time"], 1e-9)
        last.update(time=now, steps=trainer.steps)
        write_progress(
            workdir,
            phase="training",
            steps=int(trainer.steps),
            total_steps=int(trainer.config.total_steps),
            steps_per_s=rate,
        )

    return hook


def run_job(job: Job) -> dict:
    """Train (or resume, or skip if finished) then evaluate one job; returns its result dict,
    also written, less its metrics (see evaluation/metrics.json), to `<workdir>/job.json`.

    Result keys: cell, seed, attempt, resumed_from_step (the checkpoint step training resumed
    from, 0 for a fresh start), train_s (this call's training wall-clock), train_wall_s (the
    run's training wall-clock over all resumes, from summary.json), steps, updates,
    final_eval_success, resumes and resumes_exact (from summary.json: how many checkpoint
    resumes the run's state went through, and whether each was exact), eval_s, job_s (this call from its first import: setup, training and
    evaluation), metrics (the evaluation's metrics dict), figures.
    """
    start = time.perf_counter()
    _check_injected_failure(job)
    # Held over training and evaluation (train takes it again, re-entrantly): a rerun of the
    # study never works beside a job process that outlived its driver.
    with WorkdirLock(job.workdir):
        return _run_job_locked(job, start)


def _check_injected_failure(job):
    if job.attempt < job.fail_attempts:
        raise InjectedFailure(
            f"injected failure of {job.name}, attempt {job.attempt} "
            f"(fails while attempt < {job.fail_attempts})"
        )


def _run_job_locked(job, start):
    from agents.training import train

    resumed_from = checkpoint_step(job.workdir)
    t0 = time.perf_counter()
    summary = train(
        job.workdir,
        env=job.cell,
        seed=job.seed,
        preset=job.preset,
        overrides=list(job.overrides),
        progress=False,
        on_iteration=progress_writer(job.workdir),
    )
    return evaluate_trained(job, summary, resumed_from, start, t0)


def evaluate_trained(job, summary, resumed_from, start, train_start):
    """The job after its training: evaluation, then its result dict (see `run_job`), also
    written to job.json. Called under the job's workdir lock.

    summary: its training's summary.json content. resumed_from: the checkpoint step training
    resumed from. start, train_start: time.perf_counter() at the job's and at its training's
    start.
    """
    from agents.training import TrainingStopped, stop_requested
    from analysis.evaluate import evaluate_workdir

    t1 = time.perf_counter()
    if stop_requested() is not None:  # the driver is stopping: no evaluation to cut short
        raise TrainingStopped(f"{job.name}: stopped before evaluation", stop_requested())
    write_progress(job.workdir, phase="evaluating")
    if evaluated_step(job.workdir) == summary.get("steps") and os.path.exists(
        os.path.join(job.workdir, "job.json")
    ):
        # Evaluated by an earlier run of this job, which was killed before its drift points
        # were all evaluated: only those remain.
        _evaluate_drift(job)
        _drop_checkpoints_if_asked(job, summary)
        return load_result(job.workdir)
    kept = keep_previous_evaluation(job.workdir, summary.get("steps"))
    if kept:
        _append_log(job, f"the evaluation of an earlier policy was moved to {kept}")
    metrics = evaluate_workdir(
        job.workdir,
        num_rollouts=job.rollouts,
        deterministic=True,
        seed=job.seed,
        video=job.video,
        progress=False,
    )
    t2 = time.perf_counter()
    result = to_json_types(
        dict(
            cell=job.cell,
            seed=job.seed,
            attempt=job.attempt,
            resumed_from_step=resumed_from,
            train_s=t1 - train_start,
            train_wall_s=summary.get("wall_s"),
            steps=summary.get("steps"),
            updates=summary.get("updates"),
            final_eval_success=summary.get("final_eval_success"),
            resumes=summary.get("resumes"),
            resumes_exact=summary.get("resumes_exact"),
            eval_s=t2 - t1,
            job_s=t2 - start,
            metrics=dict(metrics),
            figures=figures_of(job.workdir),
        )
    )
    # The metrics stay in evaluation/metrics.json, their one home.
    write_json_atomic(
        os.path.join(job.workdir, "job.json"), {k: v for k, v in result.items() if k != "metrics"}
    )
    _evaluate_drift(job)
    _drop_checkpoints_if_asked(job, summary)
    return result


def _drop_checkpoints_if_asked(job, summary):
    if not job.keep_checkpoints:
        removed = drop_checkpoints(job.workdir, summary)
        if removed:
            _append_log(job, f"evaluated: removed {', '.join(removed)} (keep_checkpoints off)")


DRIFT_ACTIONS = ("deterministic", "sampled")


def _drift_steps(workdir, drift_offsets) -> Tuple[List[int], List[int]]:
    """(asked, kept): the env steps at `drift_offsets` steps after a converged run's
    convergence, and those of them it kept a snapshot at; ([], []) for a run that has not
    converged."""
    from agents.policy import snapshot_steps
    from analysis import drift

    summary = workdir_lib.read_summary(workdir) or {}
    if not drift_offsets or not summary.get("converged"):
        return [], []
    start = drift.converged_step(workdir)
    asked = [start + int(d) for d in drift_offsets]
    snapshots = set(snapshot_steps(workdir))
    return asked, [s for s in asked if s in snapshots]


def _not_evaluated(workdir, steps) -> List[int]:
    """The `steps` lacking a drift.csv row for either action of DRIFT_ACTIONS."""
    from analysis import drift

    done = {(int(r["step"]), r["action"]) for r in drift.read_drift(workdir)}
    return [s for s in steps if any((s, a) not in done for a in DRIFT_ACTIONS)]


def drift_pending(workdir, drift_offsets) -> List[int]:
    """Snapshot steps (env steps) of a converged run, at `drift_offsets` steps after its
    convergence, that lack a drift.csv row for either action of DRIFT_ACTIONS; [] for a run
    that has not converged, or has no snapshot at those steps (nothing can be evaluated)."""
    return _not_evaluated(workdir, _drift_steps(workdir, drift_offsets)[1])


def _evaluate_drift(job):
    """drift.csv rows for the job's snapshots at `job.drift` steps after convergence (those
    it keeps; a run without snapshots gets none, with a note in job.log)."""
    from analysis import drift

    asked, kept = _drift_steps(job.workdir, job.drift)
    if len(kept) < len(asked):
        _append_log(
            job,
            f"drift: snapshots kept at {len(kept)} of the {len(asked)} steps asked "
            "(train with --set snapshot_every=N)",
        )
    todo = _not_evaluated(job.workdir, kept)
    if todo:
        rows = drift.drift(job.workdir, todo, job.rollouts, DRIFT_ACTIONS, seed=job.seed)
        drift.write_drift(job.workdir, rows)


def drop_checkpoints(workdir, summary) -> List[str]:
    """A finished, evaluated job's disk (its replay, ~0.4 GB per checkpoint, is most of a
    study's): a converged job loses checkpoints/ altogether, an unconverged one keeps only its
    newest checkpoint, which `--extend_to` trains on from.  What a user of the job needs
    (policy, logs, evaluation, snapshots) stays.  Returns the removed paths (relative)."""
    from agents import checkpoint as ckpt

    folder = os.path.join(workdir, workdir_lib.CHECKPOINT_DIR)
    if not os.path.isdir(folder):
        return []
    if summary and summary.get("converged"):
        shutil.rmtree(folder)
        return [f"{workdir_lib.CHECKPOINT_DIR}/"]
    steps = sorted(ckpt.saved_steps(folder))
    removed = []
    for step in steps[:-1]:
        name = f"step_{step}"
        shutil.rmtree(os.path.join(folder, name))
        removed.append(f"{workdir_lib.CHECKPOINT_DIR}/{name}")
    return removed


def run_population_jobs(jobs: List[Job], report) -> None:
    """Trains `jobs` (one preset and overrides) as one population (agents.population) and
    evaluates each as soon as its training ends; `report(index, Outcome)` once per job, as it
    ends (a job with an injected failure at once). The population stops, after a checkpoint of
    every agent, on a stop request; its unreported jobs are then reported as failed.

    A job's result dict is `run_job`'s; train_s counts from the population's start.
    """
    from agents.population import Member, train_population

    start = time.perf_counter()
    reported = set()

    def send(index, outcome):
        reported.add(index)
        report(index, outcome)

    def failure(index, text):
        _append_log(jobs[index], text)
        send(index, Outcome(False, error=last_lines(text)))

    members, indices = [], []
    for index, job in enumerate(jobs):
        try:
            _check_injected_failure(job)
        except InjectedFailure:
            failure(index, traceback.format_exc())
            continue
        members.append(
            Member(
                job.workdir,
                job.cell,
                job.seed,
                job.preset,
                tuple(job.overrides),
                on_iteration=progress_writer(job.workdir),
            )
        )
        indices.append(index)
    resumed_from = {i: checkpoint_step(jobs[i].workdir) for i in indices}
    train_start = time.perf_counter()

    def finished(k, summary):
        # Evaluated under the job's lock; reported once train_population has released it.
        index = indices[k]
        try:
            result = evaluate_trained(jobs[index], summary, resumed_from[index], start, train_start)
        except Exception:  # noqa: BLE001 -- this job's failure
            text = traceback.format_exc()
            _append_log(jobs[index], text)
            return lambda: send(index, Outcome(False, error=last_lines(text)))
        return lambda: send(index, Outcome(True, result))

    def failed(k, error):
        text = "".join(traceback.format_exception(type(error), error, error.__traceback__))
        failure(indices[k], text)

    try:
        if members:
            train_population(members, progress=False, on_finished=finished, on_failed=failed)
    except BaseException:  # noqa: BLE001 -- every job still running fails with the population
        text = traceback.format_exc()
        print(text, file=sys.stderr)
        for index in range(len(jobs)):
            if index not in reported:
                failure(index, f"the population of {len(jobs)} job(s) failed:\n{text}")


def _append_log(job, text):
    """Appends `text` to the job's job.log (a population's own output goes to its log)."""
    os.makedirs(job.workdir, exist_ok=True)
    with open(os.path.join(job.workdir, "job.log"), "a") as f:
        f.write(text if text.endswith("\n") else text + "\n")


class _Redirect:
    """Sends the process's stdout/stderr (file descriptors, so C output too) to a log file."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        os.makedirs(os.path.dirname(self.path), exist_ok=True)
        sys.stdout.flush(), sys.stderr.flush()
        self._saved = [os.dup(1), os.dup(2)]
        self._file = open(self.path, "a")
        self._file.write(
            f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} job start (pid {os.getpid()})\n"
        )
        self._file.flush()
        os.dup2(self._file.fileno(), 1)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(self._saved[0], 1)
        os.dup2(self._saved[1], 2)
        for fd in self._saved:
            os.close(fd)
        self._file.close()


def run_job_captured(job: Job) -> Outcome:
    """`run_job` that never raises: the failure's traceback becomes the Outcome's error.
    The job's own output goes to `<workdir>/job.log`."""
    with _Redirect(os.path.join(job.workdir, "job.log")):
        try:
            return Outcome(True, run_job(job))
        except BaseException:  # noqa: BLE001 -- every failure is the job's, reported by the driver
            text = traceback.format_exc()
            print(text, file=sys.stderr)
            return Outcome(False, error=last_lines(text))


# ----------------------------------------------------------------------------- state on disk


def job_dir(study_dir, cell, seed):
    return os.path.join(os.path.abspath(study_dir), cell, f"seed_{int(seed)}")


def is_finished(workdir) -> bool:
    """Training finished (`agents.workdir.training_finished`: the step budget reached, or
    stopped early after convergence) and an evaluation of its final policy written (one of an
    earlier policy, e.g. before `agents.train --set total_steps=N` extended the run, does not
    count: the study evaluates the job again)."""
    summary = workdir_lib.read_summary(workdir)
    if not summary or evaluated_step(workdir) != summary.get("steps"):
        return False
    config = workdir_lib.read_train_config(workdir)
    # Unreadable: the job reruns, and its training says why.
    return config is not None and workdir_lib.training_finished(summary, config)


def evaluated_step(workdir) -> Optional[int]:
    """Training step of the policy that `<workdir>/evaluation/metrics.json` evaluated (None
    when there is no readable evaluation)."""
    metrics = read_json(os.path.join(workdir, "evaluation", "metrics.json"))
    try:
        return int(metrics["policy_steps"])
    except (TypeError, KeyError, ValueError):
        return None


def keep_previous_evaluation(workdir, steps) -> Optional[str]:
    """Before a policy trained to `steps` is evaluated: an evaluation of another (earlier)
    policy is moved to `evaluation_step_<its step>/` rather than overwritten, so extending a
    job keeps the result it replaces. Returns the new path, or None when nothing moved."""
    old = evaluated_step(workdir)
    if old is None or old == steps:
        return None
    source = os.path.join(workdir, "evaluation")
    target = os.path.join(workdir, f"evaluation_step_{old}")
    suffix = 1
    while os.path.exists(target):  # evaluated at that step before, with other settings
        target = os.path.join(workdir, f"evaluation_step_{old}.{suffix}")
        suffix += 1
    os.rename(source, target)
    return target


def extension_budget(workdir, extend_to) -> Optional[int]:
    """The step budget a job must be given to honour the study's `--extend_to N`: N when the
    job has not converged (no summary.json, or one with converged false) and its saved budget
    (config.json) is below N; None when it needs no extension (converged, or budget >= N)."""
    if not extend_to:
        return None
    summary = workdir_lib.read_summary(workdir)
    if summary and summary.get("converged"):
        return None
    config = workdir_lib.read_config(workdir)
    try:
        saved = int(config["config"]["total_steps"])
    except (TypeError, KeyError, ValueError):  # not started (or unreadable: train says why)
        saved = None
    if saved is not None and saved >= int(extend_to):
        return None
    return int(extend_to)


def load_result(workdir) -> Optional[dict]:
    """A finished job's result dict from disk (job.json, or summary + metrics), else None."""
    if not is_finished(workdir):
        return None
    result = read_json(os.path.join(workdir, "job.json"))
    summary = workdir_lib.read_summary(workdir)
    if result is None:  # trained and evaluated outside the study
        result = dict(
            cell=summary["env"],
            seed=summary["seed"],
            attempt=0,
            resumed_from_step=None,
            train_s=None,
            train_wall_s=summary.get("wall_s"),
            steps=summary.get("steps"),
            updates=summary.get("updates"),
            final_eval_success=summary.get("final_eval_success"),
            eval_s=None,
            figures=figures_of(workdir),
        )
    from analysis.evaluate import load_metrics  # nulls of invalid values back to NaN

    for key in SUMMARY_KEYS:  # the summary is the record of the training, whoever ran it
        result[key] = summary.get(key)
    result["metrics"] = load_metrics(workdir)
    return result


def scan_results(study_dir) -> List[dict]:
    """Every finished job under study_dir, in arm_suite.ALL then seed order."""
    found = []
    for cell in arm_suite.ALL:
        root = os.path.join(study_dir, cell)
        if not os.path.isdir(root):
            continue
        seeds = sorted(
            int(n[5:]) for n in os.listdir(root) if n.startswith("seed_") and n[5:].isdigit()
        )
        for seed in seeds:
            result = load_result(os.path.join(root, f"seed_{seed}"))
            if result is not None:
                found.append(result)
    return found
