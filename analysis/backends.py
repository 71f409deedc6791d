"""Where the study's jobs run: one job = train one (cell, seed) agent, then evaluate it.

`run_job(job)` is the job itself, run in a fresh process by every backend (JAX and fork do
not mix, and a fresh process frees the learner's memory):

- `LocalBackend(concurrency)`: one `multiprocessing` *spawn* process per job, `concurrency`
  at a time.  A job that dies (killed, segfault, out of memory) fails alone.
- `RayBackend(address, num_cpus)`: one `ray.remote` task per job (`max_calls=1`, i.e. a fresh
  worker process per task) on an existing cluster (`address`) or a local Ray instance.  The
  job writes its files under its workdir, which must be on storage that the driver and the
  workers share (the same path everywhere); its result dict is also returned to the driver.

Both backends have the same small interface: `submit(job)`, `has_capacity()`, `busy()`,
`next_done() -> (job, Outcome)`, `close()`.  Retries are the driver's (analysis.study): a
failed job is resubmitted as a new attempt, so both backends retry the same way.

Nothing here imports dm_control, JAX or Ray at module level: the job process sets
MUJOCO_GL=egl before the first dm_control import.
"""

import dataclasses
import os
import signal
import socket
import sys
import threading
import time
import traceback
from typing import Optional, Tuple

from agents.files import WorkdirLock, write_json_atomic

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
    pointer = os.path.join(workdir, "checkpoints", "LATEST")
    try:
        with open(pointer) as f:
            return int(f.read().strip().split("_")[-1])
    except (OSError, ValueError):
        return 0


def _json_safe(value):
    """numpy scalars/arrays -> Python."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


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
    lines and its --status view (`analysis.study.job_progress`); `updated` is epoch s."""
    write_json_atomic(
        os.path.join(workdir, PROGRESS_FILE), dict(fields, updated=time.time(), pid=os.getpid())
    )


def progress_writer(workdir, every=PROGRESS_EVERY_S):
    """agents.train's on_iteration hook: progress.json with steps, total_steps and the env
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
    final_eval_success, eval_s, job_s (this call from its first import: setup, training and
    evaluation), metrics (the evaluation's metrics dict), figures.
    """
    start = time.perf_counter()
    if job.attempt < job.fail_attempts:
        raise InjectedFailure(
            f"injected failure of {job.name}, attempt {job.attempt} "
            f"(fails while attempt < {job.fail_attempts})"
        )
    os.environ.setdefault("MUJOCO_GL", "egl")  # before the first dm_control import
    # Held over training and evaluation (train takes it again, re-entrantly): a rerun of the
    # study never works beside a job process that outlived its driver.
    with WorkdirLock(job.workdir):
        return _run_job_locked(job, start)


def _run_job_locked(job, start):
    from agents.train import TrainingStopped, stop_requested, train
    from analysis.evaluate import evaluate_workdir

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
    t1 = time.perf_counter()
    if stop_requested() is not None:  # the driver is stopping: no evaluation to cut short
        raise TrainingStopped(f"{job.name}: stopped before evaluation", stop_requested())
    write_progress(job.workdir, phase="evaluating")
    metrics = evaluate_workdir(
        job.workdir,
        num_rollouts=job.rollouts,
        deterministic=True,
        seed=job.seed,
        video=job.video,
        progress=False,
    )
    t2 = time.perf_counter()
    result = _json_safe(
        dict(
            cell=job.cell,
            seed=job.seed,
            attempt=job.attempt,
            resumed_from_step=resumed_from,
            train_s=t1 - t0,
            train_wall_s=summary.get("wall_s"),
            steps=summary.get("steps"),
            updates=summary.get("updates"),
            final_eval_success=summary.get("final_eval_success"),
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
    return result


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


# --------------------------------------------------------------------------- local processes
# Each local job is one single-threaded process (XLA's CPU client and BLAS), one per core by
# default: N such jobs train more per second in total than N-threaded jobs one after the other.
# Values the user has set in the driver's environment are kept.
JOB_THREAD_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
STOP_GRACE_S = 120.0
"""Seconds a stopping job gets to write its checkpoint (a paper-preset one is ~420 MB)."""

_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid):
    """SIGTERM this process when `parent_pid` (its parent) dies, even by SIGKILL: Linux's
    parent-death signal, and a polling thread elsewhere (and for the fork-to-prctl race)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    watch_driver((socket.gethostname(), parent_pid), lambda: os.getppid() != parent_pid)


def watch_driver(driver, gone=None, interval=1.0, on_death=None):
    """Starts a daemon thread that calls `on_death` (default: SIGTERM to this process, a clean
    stop) once the driver `(host, pid)` is gone. Only a driver on this host can be watched;
    `gone` overrides the test (callable() -> bool). Returns the thread or None."""
    host, pid = driver
    if gone is None:
        if host != socket.gethostname():
            return None
        gone = lambda: not _pid_alive(pid)  # noqa: E731
    if on_death is None:
        on_death = lambda: os.kill(os.getpid(), signal.SIGTERM)  # noqa: E731

    def loop():
        while not gone():
            time.sleep(interval)
        on_death()

    thread = threading.Thread(target=loop, name="driver-watch", daemon=True)
    thread.start()
    return thread


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie (dead, not yet reaped) counts as gone
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def _local_child(conn, job, parent_pid=None):
    """Entry point of a spawned job process: runs the job, sends its Outcome back."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # Own process group: a terminal's Ctrl-C reaches the driver only, which then stops the jobs
    # (SIGTERM) and waits for their checkpoints.
    os.setpgrp()
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    from agents.train import install_stop_handlers

    install_stop_handlers()
    outcome = run_job_captured(job)
    conn.send(outcome)
    conn.close()


class LocalBackend:
    """Each job in its own spawned process, at most `concurrency` at once."""

    def __init__(self, concurrency, single_threaded=True):
        import multiprocessing

        if int(concurrency) < 1:
            raise ValueError(f"concurrency must be >= 1, got {concurrency!r}")
        self.concurrency = int(concurrency)
        self.single_threaded = bool(single_threaded)
        self._ctx = multiprocessing.get_context("spawn")
        self._running = {}  # receiving connection -> (process, job)
        self._restore_sigterm = _sigterm_as_interrupt()

    def has_capacity(self):
        return len(self._running) < self.concurrency

    def busy(self):
        return bool(self._running)

    def submit(self, job):
        receive, send = self._ctx.Pipe(duplex=False)
        process = self._ctx.Process(
            target=_local_child,
            args=(send, job, os.getpid()),
            name=f"arm-study {job.name}",
            daemon=False,
        )
        # spawn copies os.environ at start(); the thread settings must be there before the
        # child's first import of numpy (BLAS) and JAX (XLA).
        with _environment(job_thread_env() if self.single_threaded else {}):
            process.start()
        send.close()  # the child holds the only writer: its death reads as EOF here
        self._running[receive] = (process, job)

    def next_done(self):
        from multiprocessing.connection import wait

        ready = wait(list(self._running))[0]
        process, job = self._running.pop(ready)
        try:
            outcome = ready.recv()
        except (EOFError, OSError):
            outcome = None
        ready.close()
        process.join()
        if outcome is None:
            code = process.exitcode
            how = (
                f"killed by signal {-code}"
                if code is not None and code < 0
                else f"exit code {code}"
            )
            outcome = Outcome(
                False,
                error=f"the job process died ({how}) before reporting a "
                f"result; see {os.path.join(job.workdir, 'job.log')}",
            )
        return job, outcome

    def close(self):
        """Stops jobs still running: SIGTERM, i.e. a checkpoint of the step each reached (a
        rerun resumes them there), SIGKILL after STOP_GRACE_S."""
        for receive, (process, _) in list(self._running.items()):
            process.terminate()
        deadline = time.monotonic() + STOP_GRACE_S
        for receive, (process, _) in list(self._running.items()):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join()
            receive.close()
        self._running.clear()
        self._restore_sigterm()


def job_thread_env(environ=None):
    """JOB_THREAD_ENV less what `environ` (default os.environ) already sets."""
    environ = os.environ if environ is None else environ
    out = {k: v for k, v in JOB_THREAD_ENV.items() if k not in environ}
    if "XLA_FLAGS" in environ and "xla_cpu_multi_thread_eigen" not in environ["XLA_FLAGS"]:
        out["XLA_FLAGS"] = f"{environ['XLA_FLAGS']} {JOB_THREAD_ENV['XLA_FLAGS']}"
    return out


class _environment:
    """Sets environment variables for the `with` block, then restores them."""

    def __init__(self, values):
        self.values = values

    def __enter__(self):
        self._saved = {k: os.environ.get(k) for k in self.values}
        os.environ.update(self.values)

    def __exit__(self, *exc):
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _sigterm_as_interrupt():
    """Makes SIGTERM of the driver raise KeyboardInterrupt, so the study's cleanup (stopping
    the jobs) runs as for Ctrl-C; returns the function that restores the old handler. A no-op
    outside the main thread or where SIGTERM already has a handler."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.getsignal(signal.SIGTERM)
    if previous is not signal.SIG_DFL:
        return lambda: None

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)
    return lambda: signal.signal(signal.SIGTERM, previous)


# --------------------------------------------------------------------------- Ray
class RayBackend:
    """One `ray.remote` task per job (a fresh worker process each, `num_cpus` CPUs reserved).

    address: an existing cluster ('auto', 'ray://host:10001', ...) or '' / None for a local
    instance.  If Ray is already initialised (e.g. by a test or a notebook) that instance is
    used and left running; otherwise the one started here is shut down by `close()`.
    """

    def __init__(self, address=None, num_cpus=1):
        try:
            import ray
        except ImportError as e:
            raise RuntimeError(
                f'--backend ray needs Ray: pip install "ray[default]" (or use --backend local): {e}'
            ) from None
        if not num_cpus > 0:
            raise ValueError(f"ray_num_cpus must be > 0, got {num_cpus!r}")
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            ray.init(
                address=address or None,
                include_dashboard=False,
                runtime_env={"env_vars": {"MUJOCO_GL": "egl"}},
                log_to_driver=False,
            )
        self._task = ray.remote(num_cpus=num_cpus, max_calls=1, max_retries=0)(_ray_job)
        self._running = {}  # ObjectRef -> job
        self._restore_sigterm = _sigterm_as_interrupt()

    def has_capacity(self):
        return True  # Ray queues tasks until the cluster has the CPUs

    def busy(self):
        return bool(self._running)

    def submit(self, job):
        job = dataclasses.replace(job, driver=(socket.gethostname(), os.getpid()))
        self._running[self._task.remote(job)] = job

    def next_done(self):
        ready, _ = self._ray.wait(list(self._running), num_returns=1)
        job = self._running.pop(ready[0])
        try:
            outcome = self._ray.get(ready[0])
        except Exception as e:  # noqa: BLE001 -- worker crash, lost node, ...
            outcome = Outcome(False, error=last_lines(f"{type(e).__name__}: {e}"))
        return job, outcome

    def close(self):
        for ref in self._running:
            self._ray.cancel(ref, force=True)
        self._running.clear()
        if self._owns:
            self._ray.shutdown()
        self._restore_sigterm()


def _ray_job(job):
    """A Ray task: the job, ended when its driver dies. Ray cancels a dead driver's tasks
    itself only once it notices; the watch ends a same-host task within a second."""
    if job.driver is not None:
        watch_driver(job.driver, on_death=lambda: os.kill(os.getpid(), signal.SIGKILL))
    return run_job_captured(job)


BACKENDS = ("local", "ray")


def make_backend(name, concurrency=1, ray_address=None, ray_num_cpus=1):
    """The backend called `name` (one of BACKENDS)."""
    if name == "local":
        return LocalBackend(concurrency)
    if name == "ray":
        return RayBackend(ray_address, ray_num_cpus)
    raise ValueError(f"unknown backend {name!r}; valid: {BACKENDS}")
