"""Where the study's jobs (study.jobs.run_job) run.

- `LocalBackend(concurrency)`: one `multiprocessing` *spawn* process per job, `concurrency`
  at a time.  A job that dies (killed, segfault, out of memory) fails alone.
- `RayBackend(address, num_cpus)`: one `ray.remote` task per job (`max_calls=1`, i.e. a fresh
  worker process per task) on an existing cluster (`address`) or a local Ray instance.  The
  job writes its files under its workdir, which must be on storage that the driver and the
  workers share (the same path everywhere); its result dict is also returned to the driver.

- `PopulationBackend(concurrency, population_size)`: the jobs packed into populations
  (agents.population: one process trains up to `population_size` agents, their update rounds
  stacked: lax.map on a CPU, vmap on an accelerator), `concurrency` single-threaded
  population processes at a time (one per core by default).  Each job's result is reported
  as the job ends; a population process that dies fails its unreported jobs.

The backends have the same small interface: `submit(job)`, `has_capacity()`, `busy()`,
`next_done() -> (job, Outcome)`, `close()`.  Retries are the driver's (study.run): a failed job
is resubmitted as a new attempt, so every backend retries the same way.

Nothing here imports dm_control, JAX or Ray at module level.
"""

import dataclasses
import os
import signal
import socket
import threading
import time

from study.jobs import Outcome, last_lines, run_job_captured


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
    # Own process group: a terminal's Ctrl-C reaches the driver only, which then stops the jobs
    # (SIGTERM) and waits for their checkpoints.
    os.setpgrp()
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    from agents.training import install_stop_handlers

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
        _stop_processes(self._running)
        self._restore_sigterm()


def _stop_processes(running):
    """SIGTERM to every process of `running` ({receiving connection: (process, ...)}), then
    SIGKILL to those still alive STOP_GRACE_S (s) later; closes the connections and empties
    `running`."""
    for process, *_ in running.values():
        process.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for receive, (process, *_) in list(running.items()):
        _join_or_kill(process, deadline)
        receive.close()
    running.clear()


def _join_or_kill(process, deadline):
    """Waits for `process` until `deadline` (time.monotonic() s), then SIGKILLs it."""
    process.join(max(0.0, deadline - time.monotonic()))
    if process.is_alive():
        process.kill()
        process.join()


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


class Interrupted(KeyboardInterrupt):
    """SIGTERM of the driver, as a KeyboardInterrupt (what Ctrl-C raises) that knows its signal."""

    def __init__(self, signum):
        super().__init__(f"signal {signum}")
        self.signum = signum


def exit_status(interrupt):
    """The driver's exit status after `interrupt` (KeyboardInterrupt or `Interrupted`): 128 + the
    signal, the shell's convention for "ended by this signal"."""
    return 128 + getattr(interrupt, "signum", signal.SIGINT)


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
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, interrupt)
    return lambda: signal.signal(signal.SIGTERM, previous)


# --------------------------------------------------------------------------- populations


def _population_child(conn, jobs, log_path, parent_pid=None):
    """Entry point of a spawned population process: trains and evaluates `jobs` together,
    sending (index, Outcome) for each job as it ends. Its output goes to `log_path`."""
    os.setpgrp()  # as _local_child: the driver alone stops it
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    from agents.training import install_stop_handlers
    from study.jobs import _append_log, _Redirect, run_population_jobs

    install_stop_handlers()
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    for job in jobs:
        _append_log(
            job,
            f"--- {stamp} job start in a population of {len(jobs)} (pid {os.getpid()}); its "
            f"output: {log_path}",
        )
    with _Redirect(log_path):
        print(f"population of {len(jobs)}: " + ", ".join(j.name for j in jobs), flush=True)
        run_population_jobs(jobs, lambda index, outcome: conn.send((index, outcome)))
    conn.close()


def population_log_path(jobs):
    """Where a population process writes its output: `<study_dir>/populations/`, named by its
    first job and its start time (the study_dir of `<study_dir>/<cell>/seed_<s>` jobs)."""
    study_dir = os.path.dirname(os.path.dirname(jobs[0].workdir))
    name = f"{time.strftime('%Y%m%d-%H%M%S')}-{jobs[0].cell}-seed_{jobs[0].seed}-n{len(jobs)}.log"
    return os.path.join(study_dir, "populations", name)


def pack(jobs, groups, size):
    """Splits `jobs` (in order) into at most `groups` populations of at most `size` jobs, as
    even as possible; jobs beyond groups * size are left out. Jobs of other presets or
    overrides never share a population (they would differ in config)."""
    by_config = {}
    for job in jobs:
        by_config.setdefault((job.preset, tuple(job.overrides)), []).append(job)
    out = []
    for same in by_config.values():
        count = min(groups - len(out), -(-len(same) // size))
        if count <= 0:
            break
        same = same[: count * size]
        base, extra = divmod(len(same), count)
        at = 0
        for k in range(count):
            n = base + (k < extra)
            out.append(same[at : at + n])
            at += n
    return out


class PopulationBackend:
    """The jobs packed into populations, one process each, at most `concurrency` at once.

    Submitted jobs wait until `next_done` starts them: then the waiting jobs are split evenly
    into as many populations as there are free slots (each at most `population_size`), so
    N <= concurrency jobs run one per process, as on the local backend. A job that a retry
    resubmits joins a later population.
    """

    def __init__(self, concurrency, population_size, single_threaded=True):
        import multiprocessing

        if int(concurrency) < 1:
            raise ValueError(f"concurrency must be >= 1, got {concurrency!r}")
        if int(population_size) < 1:
            raise ValueError(f"population_size must be >= 1, got {population_size!r}")
        self.concurrency, self.population_size = int(concurrency), int(population_size)
        self.single_threaded = bool(single_threaded)
        self._ctx = multiprocessing.get_context("spawn")
        self._waiting = []  # submitted jobs not started yet
        self._running = {}  # receiving connection -> [process, jobs, unreported indices, log]
        self._done = []  # (job, Outcome) received or made, not yet returned
        self._exiting = []  # processes that reported every job (ending)
        self._restore_sigterm = _sigterm_as_interrupt()

    def has_capacity(self):
        free = self.concurrency - len(self._running)
        return len(self._waiting) < free * self.population_size

    def busy(self):
        return bool(self._waiting or self._running or self._done)

    def submit(self, job):
        self._waiting.append(job)

    def _start_waiting(self):
        free = self.concurrency - len(self._running)
        if not self._waiting or free <= 0:
            return
        for jobs in pack(self._waiting, free, self.population_size):
            log_path = population_log_path(jobs)
            os.makedirs(os.path.dirname(log_path), exist_ok=True)
            receive, send = self._ctx.Pipe(duplex=False)
            process = self._ctx.Process(
                target=_population_child,
                args=(send, jobs, log_path, os.getpid()),
                name=f"arm-study population {jobs[0].name}+{len(jobs) - 1}",
                daemon=False,
            )
            with _environment(job_thread_env() if self.single_threaded else {}):
                process.start()
            send.close()
            self._running[receive] = [process, jobs, set(range(len(jobs))), log_path]
            started = {id(j) for j in jobs}
            self._waiting = [j for j in self._waiting if id(j) not in started]

    def next_done(self):
        from multiprocessing.connection import wait

        self._start_waiting()
        while not self._done:
            ready = wait(list(self._running))[0]
            entry = self._running[ready]
            process, jobs, unreported, log_path = entry
            try:
                index, outcome = ready.recv()
            except (EOFError, OSError):
                del self._running[ready]
                ready.close()
                process.join()
                code = process.exitcode
                how = (
                    f"killed by signal {-code}"
                    if code is not None and code < 0
                    else f"exit code {code}"
                )
                for index in sorted(unreported):
                    self._done.append(
                        (
                            jobs[index],
                            Outcome(
                                False,
                                error=f"the population process died ({how}) before reporting "
                                f"this job's result; see {log_path}",
                            ),
                        )
                    )
                continue
            unreported.discard(index)
            self._done.append((jobs[index], outcome))
            if not unreported:  # all reported: the process is ending, its slot is free
                del self._running[ready]
                ready.close()
                self._exiting.append(process)
        self._exiting = [p for p in self._exiting if p.is_alive()]
        return self._done.pop(0)

    def close(self):
        """Stops the population processes still running: SIGTERM, i.e. a checkpoint of the step
        each agent reached, SIGKILL after STOP_GRACE_S."""
        _stop_processes(self._running)
        self._waiting.clear()
        for process in self._exiting:  # already ending: no SIGTERM, the same grace
            _join_or_kill(process, time.monotonic() + STOP_GRACE_S)
        self._exiting.clear()
        self._restore_sigterm()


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
            if not address:
                # Ray starts its workers at nice 15; on a machine doing anything else a local
                # study's jobs (its whole work) would then starve. An existing cluster keeps
                # its own setting, and so does a user who set this.
                os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(
                address=address or None,
                include_dashboard=False,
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


BACKENDS = ("local", "population", "ray")

DEFAULT_POPULATION_SIZE = 8
"""Agents per population process by default. Memory bounds it: an agent's replay holds up to
~0.42 GB at the study and paper presets (1e6 transitions of 48 + 48 + 6 + 1 floats)."""


def make_backend(name, concurrency=1, ray_address=None, ray_num_cpus=1, population_size=None):
    """The backend called `name` (one of BACKENDS)."""
    if name == "local":
        return LocalBackend(concurrency)
    if name == "population":
        return PopulationBackend(concurrency, population_size or DEFAULT_POPULATION_SIZE)
    if name == "ray":
        return RayBackend(ray_address, ray_num_cpus)
    raise ValueError(f"unknown backend {name!r}; valid: {BACKENDS}")
