"""Where each job of a study stands, from its files alone: the driver's progress lines and the
`--status` view (while a study runs or after it stopped).
"""

import math
import os
import threading
import time
from typing import Dict, List, Mapping, Sequence

import arm_suite
from agents import workdir as workdir_lib
from agents.files import read_json
from analysis.report import as_float, converged, fmt_num, success_of
from study import jobs, layout
from study.jobs import Job, is_finished, job_dir, load_result

RUNNING_WITHIN_S = 3 * jobs.PROGRESS_EVERY_S + 30.0
"""A job whose progress.json is older than this (s) is not running any more."""


def log(message):
    """The driver's log line: `[arm-study HH:MM:SS] message`."""
    print(f"[arm-study {time.strftime('%H:%M:%S')}] {message}", flush=True)


def _log_rows(workdir) -> List[dict]:
    """The rows of the run's log.csv (`agents.workdir.read_log`: a last line cut by a kill
    mid-append is dropped), [] if none or unreadable."""
    try:
        return workdir_lib.read_log(workdir)
    except ValueError:
        return []


def _converged_step(rows):
    """The step of the first log row the run itself marked converged, None if none."""
    for row in rows:
        if as_float(row.get("converged")) == 1.0:
            return int(float(row["step"]))
    return None


def job_progress(workdir, now=None) -> dict:
    """Where one job stands, from its files: state ('finished', 'training', 'evaluating',
    'interrupted', 'not started'), steps, total_steps, steps_per_s (env steps/s lately),
    eta_s (s, at that rate, to where the run will stop: its budget, or stop_after_converged
    steps past convergence once it has converged), eta_is_bound (True while a run that stops
    after convergence has not converged: eta_s is then the time to its budget, an upper
    bound), eval_success / target_success (greedy success on random training targets / the
    fixed evaluation target at the last evaluation, eval_step) and age_s (s since the job last
    wrote progress.json)."""
    now = time.time() if now is None else now
    out = dict(
        state="not started",
        steps=None,
        total_steps=None,
        steps_per_s=None,
        eta_s=None,
        eta_is_bound=False,
    )
    config = workdir_lib.read_config(workdir) or {}
    try:
        out["total_steps"] = int(config["config"]["total_steps"])
    except (KeyError, TypeError, ValueError):
        pass
    try:
        stop_after = int(config["config"].get("stop_after_converged") or 0)
    except (KeyError, TypeError, ValueError, AttributeError):
        stop_after = 0
    rows = _log_rows(workdir)
    row = rows[-1] if rows else {}
    out["eval_step"] = int(float(row["step"])) if row.get("step") else None
    # Empty in warm-up rows (no update yet, no evaluation: agents.workdir.LOG_COLUMNS).
    out["eval_success"] = as_float(row.get("eval_success")) if row.get("eval_success") else None
    out["target_success"] = (
        as_float(row.get("target_success")) if row.get("target_success") else None
    )
    out["steps"] = out["eval_step"]
    if is_finished(workdir):
        summary = workdir_lib.read_summary(workdir) or {}
        out.update(state="finished", steps=summary.get("steps"), age_s=None)
        return out
    progress = read_json(os.path.join(workdir, jobs.PROGRESS_FILE))
    if progress is None:
        if config or row:
            out["state"] = "interrupted"
        return out
    out["age_s"] = now - float(progress.get("updated", 0.0))
    if progress.get("steps") is not None:
        out["steps"] = max(int(progress["steps"]), out["steps"] or 0)
    out["total_steps"] = progress.get("total_steps") or out["total_steps"]
    running = out["age_s"] <= RUNNING_WITHIN_S
    if progress.get("phase") == "evaluating":
        # Evaluation writes no progress of its own: it runs until metrics.json appears.
        out["state"] = "evaluating" if running or out["age_s"] < 3600 else "interrupted"
        return out
    out["state"] = "training" if running else "interrupted"
    rate = progress.get("steps_per_s")
    if running and rate and out["total_steps"]:
        out["steps_per_s"] = float(rate)
        end = out["total_steps"]
        if stop_after > 0:
            converged_at = _converged_step(rows)
            if converged_at is None:
                out["eta_is_bound"] = True
            else:
                end = min(end, converged_at + stop_after)
        out["eta_s"] = max(0.0, (end - out["steps"]) / float(rate))
    return out


def _duration(seconds) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "n/a"
    seconds = int(round(seconds))
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


def progress_line(name, p: Mapping) -> str:
    """One line of a job's progress, e.g. 'baseline_pos_id2/seed_0: training, step
    120,000/300,000 (40 %), greedy success 0.45 (target 0.60) at step 100,000, 612 steps/s,
    ETA 4m54s'."""
    text = f"{name}: {p['state']}"
    if p.get("steps") is not None:
        text += f", step {p['steps']:,}"
        if p.get("total_steps"):
            text += f"/{p['total_steps']:,} ({100 * p['steps'] / p['total_steps']:.0f} %)"
    if p.get("eval_step") is not None and p.get("eval_success") is not None:
        text += f", greedy success {fmt_num(p.get('eval_success'))}"
        if p.get("target_success") is not None:
            text += f" (target {fmt_num(p['target_success'])})"
        text += f" at step {p['eval_step']:,}"
    if p.get("steps_per_s"):
        text += f", {p['steps_per_s']:.0f} steps/s, ETA {_eta(p)}"
        if p.get("eta_is_bound"):
            text += " (to the budget; a run stops soon after it converges)"
    return text


def _eta(p) -> str:
    return ("<= " if p.get("eta_is_bound") else "") + _duration(p.get("eta_s"))


class ProgressReporter:
    """A daemon thread printing `progress_line` for every running job every `every` s."""

    def __init__(self, every):
        self.every = float(every or 0)
        self._jobs: Dict[str, Job] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if self.every > 0:
            self._thread = threading.Thread(target=self._loop, name="study-progress", daemon=True)
            self._thread.start()

    def add(self, job):
        with self._lock:
            self._jobs[job.name] = job

    def remove(self, job):
        with self._lock:
            self._jobs.pop(job.name, None)

    def _loop(self):
        while not self._stop.wait(self.every):
            with self._lock:
                jobs = list(self._jobs.values())
            for job in jobs:
                p = job_progress(job.workdir)
                if p["state"] == "interrupted":  # a queued Ray task, or one not yet started
                    p["state"] = "waiting"
                log("progress " + progress_line(job.name, p))

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)


def study_status(study_dir) -> List[dict]:
    """Every job of the study directory (the cells x seeds of every run in study.json, and
    any job directory on disk) with its `job_progress` and, for a job that failed in the
    latest run and has not finished since, state 'failed' and the error's last line."""
    study_dir = os.path.abspath(study_dir)
    settings = layout.read_settings(study_dir)
    jobs = set()
    for run in settings.get("runs", []):
        for cell in run.get("cells", []):
            jobs.update((cell, int(s)) for s in run.get("seeds", []))
    for cell in arm_suite.ALL:
        root = os.path.join(study_dir, cell)
        if os.path.isdir(root):
            jobs.update(
                (cell, int(n[5:]))
                for n in os.listdir(root)
                if n.startswith("seed_") and n[5:].isdigit()
            )
    failed = {
        (f["cell"], int(f["seed"])): f
        for f in (read_json(os.path.join(study_dir, "failures.json")) or [])
    }
    order = {c: i for i, c in enumerate(arm_suite.ALL)}
    rows = []
    for cell, seed in sorted(jobs, key=lambda j: (order.get(j[0], 10**6), j[1])):
        p = dict(job_progress(job_dir(study_dir, cell, seed)), cell=cell, seed=seed, note="")
        if p["state"] == "finished":
            r = load_result(job_dir(study_dir, cell, seed)) or {}
            p["note"] = f"success {fmt_num(success_of(r))}, " + (
                f"converged at step {r['converged_step']:,}"
                if r.get("converged_step") is not None
                else "not converged"
                if converged(r) is False
                else "convergence n/a"
            )
        elif (cell, seed) in failed and p["state"] in ("interrupted", "not started"):
            error = failed[(cell, seed)].get("error") or ""
            p["state"], p["note"] = "failed", (error.splitlines() or [""])[-1][:60]
        rows.append(p)
    return rows


def format_status(rows: Sequence[Mapping]) -> str:
    """`study_status` as an aligned text table (lines under 120 characters) and a tally."""
    header = ("job", "state", "steps", "greedy", "target", "steps/s", "ETA", "note")
    body = []
    for p in rows:
        steps = "" if p.get("steps") is None else f"{p['steps']:,}"
        if steps and p.get("total_steps"):
            steps += f"/{p['total_steps']:,}"
        body.append(
            (
                f"{p['cell']}/seed_{p['seed']}",
                p["state"],
                steps,
                "" if p.get("eval_success") is None else fmt_num(p["eval_success"]),
                "" if p.get("target_success") is None else fmt_num(p["target_success"]),
                f"{p['steps_per_s']:.0f}" if p.get("steps_per_s") else "",
                _eta(p) if p.get("eta_s") is not None else "",
                p.get("note", ""),
            )
        )
    widths = [max(len(str(c)) for c in col) for col in zip(header, *body)]
    lines = [
        "  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip() for row in [header] + body
    ]
    tally: Dict[str, int] = {}
    for p in rows:
        tally[p["state"]] = tally.get(p["state"], 0) + 1
    lines.append(f"{len(rows)} job(s): " + ", ".join(f"{n} {s}" for s, n in sorted(tally.items())))
    return "\n".join(lines)
