r"""The factorial study: cells x seeds, each trained then evaluated, and one report.

  python -m analysis.study --cells 'baseline_pos_id*' --seeds 1          # 4 cells, study preset
  python -m analysis.study --cells 'hybrid_*' --seeds 3 --preset paper --backend ray \
      --ray_address auto --study_dir /shared/study
  python -m analysis.study --study_dir runs/study --status   # every job's state, any time

While jobs run, the driver prints one progress line per running job every minute (step,
greedy success, ETA; from each job's progress.json and log.csv).

`--study_dir` holds `<cell>/seed_<s>/` (one agents.train workdir each, with its
`evaluation/metrics.json`, `job.json` and `job.log`), `study.json` (the study's settings),
`failures.json` (the jobs that failed in the latest run), `report.md`, `report.csv` (the
paper-layout table), `results.csv` (one row per cell and seed) and `figures/`.

Rerunning the same command skips finished jobs (metrics written and training finished),
resumes interrupted ones from their checkpoints and retries failed ones; a study directory
keeps the preset, overrides and rollouts it was made with (other values are an error).  The
report covers every finished job in the study directory, whichever run made it.

Test hook: ARM_STUDY_INJECT_FAILURE='<pattern>[=<attempts>],...' makes the jobs of the
matching cells raise on their first <attempts> attempts (default: every attempt).
"""

import csv
import dataclasses
import fnmatch
import json
import math
import os
import sys
import time
from typing import Dict, List, Mapping, Optional, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")  # before arm_suite imports dm_control

from absl import flags
import numpy as np

import arm_suite
from agents import cli
from agents import files
from analysis import backends, figures, metrics, paper, table
from analysis.backends import Job

STUDY_FILE = "study.json"
FIXED_SETTINGS = ("preset", "overrides", "rollouts")
"""Settings a study directory keeps: rerunning with other values is an error."""
AGG_METRICS = (
    "p_line",
    "v_bell",
    "v_bell_margin",
    "u_triphasic",
    "u_triphasic_pairs",
    "movement_time",
    "success_rate",
)
LEARNED_SUCCESS = 0.5
"""A job whose evaluation success rate is below this is reported as not having learned."""
SUMMARY_KEYS = (
    "preset",
    "total_steps",
    "steps",
    "updates",
    "converged",
    "converged_step",
    "converged_wall_s",
    "converged_cpu_s",
    "final_eval_success",
    "final_target_success",
    "stopped_early",
    "cpu_s",
)
"""summary.json fields (agents.train) every result carries: the agent's budget and convergence."""
PROGRESS_EVERY_S = 60.0
"""The driver prints one progress line per running job this often (s)."""
RUNNING_WITHIN_S = 3 * backends.PROGRESS_EVERY_S + 30.0
"""A job whose progress.json is older than this (s) is not running any more."""
INJECT_ENV = "ARM_STUDY_INJECT_FAILURE"


def _log(message):
    print(f"[arm-study {time.strftime('%H:%M:%S')}] {message}", flush=True)


# ----------------------------------------------------------------------------- selection
def select_cells(patterns=None) -> List[str]:
    """Cell names matching fnmatch patterns (a comma-separated string or a list; a plain
    name matches itself), in arm_suite.ALL order.

    None or '' selects all 48.  Raises ValueError naming the valid cells when a pattern
    matches nothing.
    """
    if patterns is None or (isinstance(patterns, str) and not patterns.strip()):
        return list(arm_suite.ALL)
    if isinstance(patterns, str):
        patterns = patterns.split(",")
    patterns = [p.strip() for p in patterns if p.strip()]
    if not patterns:
        return list(arm_suite.ALL)
    unmatched = [p for p in patterns if not fnmatch.filter(arm_suite.ALL, p)]
    if unmatched:
        raise ValueError(
            f"cell pattern(s) {unmatched} match no cell; cells are "
            "<model>_<requirement>_id<k>, valid names: " + ", ".join(arm_suite.ALL)
        )
    return [c for c in arm_suite.ALL if any(fnmatch.fnmatchcase(c, p) for p in patterns)]


def parse_seeds(text) -> List[int]:
    """'3' -> [0, 1, 2] (a count); '0,5' or '7,' -> those seeds (a comma list)."""
    if isinstance(text, int):
        text = str(text)
    text = str(text).strip()
    try:
        if "," not in text:
            count = int(text)
            if count < 1:
                raise ValueError
            return list(range(count))
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ValueError(
            f"--seeds must be a count (e.g. 3 for seeds 0,1,2) or a comma list of "
            f"non-negative seeds (e.g. 0,5 or 7,), got {text!r}"
        ) from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds list must hold distinct non-negative integers, got {text!r}")
    return seeds


def parse_injections(text) -> Dict[str, int]:
    """ARM_STUDY_INJECT_FAILURE text -> {cell pattern: attempts that fail}."""
    out = {}
    for item in (text or "").split(","):
        if item.strip():
            pattern, _, attempts = item.strip().partition("=")
            out[pattern] = int(attempts) if attempts else 10**9
    return out


def job_dir(study_dir, cell, seed):
    return os.path.join(os.path.abspath(study_dir), cell, f"seed_{int(seed)}")


# ----------------------------------------------------------------------------- state on disk
def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def is_finished(workdir) -> bool:
    """Evaluation written and training finished (`agents.train.training_finished`: the step
    budget reached, or stopped early after convergence)."""
    summary = _read_json(os.path.join(workdir, "summary.json"))
    config = _read_json(os.path.join(workdir, "config.json"))
    if (
        not summary
        or not config
        or not os.path.exists(os.path.join(workdir, "evaluation", "metrics.json"))
    ):
        return False
    try:
        from agents.config import TrainConfig
        from agents.train import training_finished

        return training_finished(summary, TrainConfig.from_dict(config["config"]))
    except (KeyError, TypeError, ValueError):  # unreadable: the job reruns, agents.train says why
        return False


def load_result(workdir) -> Optional[dict]:
    """A finished job's result dict from disk (job.json, or summary + metrics), else None."""
    if not is_finished(workdir):
        return None
    result = _read_json(os.path.join(workdir, "job.json"))
    summary = _read_json(os.path.join(workdir, "summary.json"))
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
            figures=backends.figures_of(workdir),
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


def check_study_settings(study_dir, settings: Mapping, run_info: Mapping) -> dict:
    """Creates study.json, or checks the given settings against it; appends this run."""
    os.makedirs(study_dir, exist_ok=True)
    path = os.path.join(study_dir, STUDY_FILE)
    saved = _read_json(path)
    if saved is None:
        if os.path.exists(path):
            raise ValueError(f"{path} is unreadable; repair or delete it")
        saved = dict(settings, created=time.strftime("%Y-%m-%d %H:%M:%S"), runs=[])
    else:
        clash = {
            k: dict(given=settings[k], saved=saved.get(k))
            for k in FIXED_SETTINGS
            if settings[k] != saved.get(k)
        }
        if clash:
            raise ValueError(
                f"{study_dir} holds a study made with other settings {clash}: a study "
                f"directory keeps its {', '.join(FIXED_SETTINGS)}; rerun with the saved "
                "values or choose a new --study_dir"
            )
    saved["runs"].append(dict(run_info, started=time.strftime("%Y-%m-%d %H:%M:%S")))
    files.write_json_atomic(path, saved)
    return saved


# ----------------------------------------------------------------------------- the driver
def run_study(
    study_dir,
    cells=None,
    seeds=(0,),
    preset="study",
    overrides=(),
    rollouts=1000,
    video=True,
    backend="local",
    concurrency=None,
    ray_address="",
    ray_num_cpus=1,
    retries=2,
    inject_failures: Optional[Mapping[str, int]] = None,
    progress_every: float = PROGRESS_EVERY_S,
) -> dict:
    """Runs the selected (cell, seed) jobs not finished yet, then writes the report.

    While jobs run, one line per running job every `progress_every` s (0: none) gives its
    step, greedy success and ETA (`progress_line`).

    Args:
      cells: list of names or comma-separated patterns (see select_cells); None = all 48.
      seeds: list of seeds.  preset, overrides: training (agents.train).  rollouts, video:
        evaluation.  backend: 'local' (concurrency single-threaded processes, default one per
        core) or 'ray' (ray_address '' = a local instance; ray_num_cpus per task).  retries:
        extra attempts of a failed job.  inject_failures: test hook {cell pattern: attempts
        that fail}.

    Returns:
      dict(report (path), results (finished jobs in the study dir), failures (this run's),
      ran, skipped (job names)).
    """
    from agents.config import apply_overrides
    from agents.presets import get_preset

    cells = select_cells(cells)
    seeds = [int(s) for s in seeds]
    overrides = [str(o) for o in overrides]
    if backend not in backends.BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid: {backends.BACKENDS}")
    if not seeds or min(seeds) < 0:
        raise ValueError(f"seeds must be a non-empty list of non-negative integers, got {seeds!r}")
    if int(retries) < 0:
        raise ValueError(f"retries must be >= 0, got {retries!r}")
    if int(rollouts) < 1:
        raise ValueError(f"rollouts must be >= 1, got {rollouts!r}")
    apply_overrides(get_preset(preset), overrides)  # a bad preset / --set fails here, not 48x
    if concurrency is None:
        concurrency = os.cpu_count() or 1  # single-threaded jobs: one per core
    study_dir = os.path.abspath(study_dir)
    check_study_settings(
        study_dir,
        dict(preset=preset, overrides=overrides, rollouts=int(rollouts)),
        dict(cells=cells, seeds=seeds, backend=backend, video=bool(video)),
    )
    injections = dict(parse_injections(os.environ.get(INJECT_ENV)), **(inject_failures or {}))

    todo, skipped = [], []
    for cell in cells:
        for seed in seeds:
            workdir = job_dir(study_dir, cell, seed)
            if is_finished(workdir):
                skipped.append(f"{cell}/seed_{seed}")
                continue
            fail = max([n for p, n in injections.items() if fnmatch.fnmatchcase(cell, p)] or [0])
            todo.append(
                Job(
                    cell,
                    seed,
                    workdir,
                    preset,
                    tuple(overrides),
                    int(rollouts),
                    bool(video),
                    0,
                    fail,
                )
            )
    _log(
        f"{len(cells)} cell(s) x {len(seeds)} seed(s): {len(skipped)} finished, "
        f"{len(todo)} to run on {backend}"
        + (f" ({concurrency} at a time)" if backend == "local" else "")
    )

    failures = []
    if todo:
        runner = backends.make_backend(backend, concurrency, ray_address, ray_num_cpus)
        queue, done, total = list(todo), 0, len(todo)
        reporter = _ProgressReporter(progress_every)
        try:
            while queue or runner.busy():
                while queue and runner.has_capacity():
                    job = queue.pop(0)
                    step = backends.checkpoint_step(job.workdir)
                    _log(
                        f"start {job.name}"
                        + (f" (attempt {job.attempt + 1})" if job.attempt else "")
                        + (f", resuming from step {step}" if step else "")
                    )
                    runner.submit(job)
                    reporter.add(job)
                job, outcome = runner.next_done()
                reporter.remove(job)
                if outcome.ok:
                    done += 1
                    r = outcome.result
                    _log(
                        f"done {job.name} [{done}/{total}]: train {r['train_s']:.0f} s, eval "
                        f"{r['eval_s']:.0f} s, success {_num(r['metrics'].get('success_rate'))}"
                    )
                elif job.attempt < retries:
                    _log(
                        f"FAILED {job.name} attempt {job.attempt + 1}/{retries + 1}, retrying: "
                        f"{outcome.error.splitlines()[-1] if outcome.error else ''}"
                    )
                    queue.append(dataclasses.replace(job, attempt=job.attempt + 1))
                else:
                    done += 1
                    _log(
                        f"FAILED {job.name} after {job.attempt + 1} attempt(s) [{done}/{total}]: "
                        f"{outcome.error.splitlines()[-1] if outcome.error else ''}"
                    )
                    failures.append(
                        dict(
                            cell=job.cell,
                            seed=job.seed,
                            attempts=job.attempt + 1,
                            workdir=os.path.relpath(job.workdir, study_dir),
                            error=outcome.error,
                        )
                    )
        except KeyboardInterrupt:
            _log("interrupted: stopping running jobs; rerun the same command to resume them")
            raise
        finally:
            reporter.stop()
            runner.close()
    files.write_json_atomic(os.path.join(study_dir, "failures.json"), failures)
    results = scan_results(study_dir)
    report = write_report(study_dir, results, failures)
    _log(f"report: {report}")
    return dict(
        report=report,
        results=results,
        failures=failures,
        ran=[j.name for j in todo],
        skipped=skipped,
    )


# ----------------------------------------------------------------------------- progress
def _last_log_row(workdir) -> dict:
    """The newest row of `<workdir>/log.csv` (agents.train's evaluation log), {} if none."""
    try:
        with open(os.path.join(workdir, "log.csv"), newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, csv.Error):
        return {}
    return rows[-1] if rows else {}


def job_progress(workdir, now=None) -> dict:
    """Where one job stands, from its files: state ('finished', 'training', 'evaluating',
    'interrupted', 'not started'), steps, total_steps, steps_per_s (env steps/s lately),
    eta_s (s, at that rate), eval_success / target_success (greedy success on random
    training targets / the fixed evaluation target at the last evaluation, eval_step) and
    age_s (s since the job last wrote progress.json)."""
    now = time.time() if now is None else now
    out = dict(state="not started", steps=None, total_steps=None, steps_per_s=None, eta_s=None)
    config = _read_json(os.path.join(workdir, "config.json")) or {}
    try:
        out["total_steps"] = int(config["config"]["total_steps"])
    except (KeyError, TypeError, ValueError):
        pass
    row = _last_log_row(workdir)
    out["eval_step"] = int(float(row["step"])) if row.get("step") else None
    out["eval_success"] = _float(row.get("eval_success")) if row else None
    out["target_success"] = _float(row.get("target_success")) if row.get("target_success") else None
    out["steps"] = out["eval_step"]
    if is_finished(workdir):
        summary = _read_json(os.path.join(workdir, "summary.json")) or {}
        out.update(state="finished", steps=summary.get("steps"), age_s=None)
        return out
    progress = _read_json(os.path.join(workdir, backends.PROGRESS_FILE))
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
        out["eta_s"] = max(0.0, (out["total_steps"] - out["steps"]) / float(rate))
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
    if p.get("eval_step") is not None:
        text += f", greedy success {_num(p.get('eval_success'))}"
        if p.get("target_success") is not None:
            text += f" (target {_num(p['target_success'])})"
        text += f" at step {p['eval_step']:,}"
    if p.get("steps_per_s"):
        text += f", {p['steps_per_s']:.0f} steps/s, ETA {_duration(p.get('eta_s'))}"
    return text


class _ProgressReporter:
    """A daemon thread printing `progress_line` for every running job every `every` s."""

    def __init__(self, every):
        import threading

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
                _log("progress " + progress_line(job.name, p))

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)


def study_status(study_dir) -> List[dict]:
    """Every job of the study directory (the cells x seeds of every run in study.json, and
    any job directory on disk) with its `job_progress` and, for a job that failed in the
    latest run and has not finished since, state 'failed' and the error's last line."""
    study_dir = os.path.abspath(study_dir)
    settings = _read_json(os.path.join(study_dir, STUDY_FILE)) or {}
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
        for f in (_read_json(os.path.join(study_dir, "failures.json")) or [])
    }
    order = {c: i for i, c in enumerate(arm_suite.ALL)}
    rows = []
    for cell, seed in sorted(jobs, key=lambda j: (order.get(j[0], 10**6), j[1])):
        p = dict(job_progress(job_dir(study_dir, cell, seed)), cell=cell, seed=seed, note="")
        if p["state"] == "finished":
            r = load_result(job_dir(study_dir, cell, seed)) or {}
            p["note"] = f"success {_num(success_of(r))}, " + (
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
                "" if p.get("eval_step") is None else _num(p.get("eval_success")),
                "" if p.get("target_success") is None else _num(p["target_success"]),
                f"{p['steps_per_s']:.0f}" if p.get("steps_per_s") else "",
                _duration(p["eta_s"]) if p.get("eta_s") is not None else "",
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


# ----------------------------------------------------------------------------- aggregation
def _float(value):
    """Metric value -> float; None (an invalid value written as null) -> NaN."""
    try:
        return float("nan") if value is None else float(value)
    except (TypeError, ValueError):
        return float("nan")


def _num(value, digits=2):
    if value is None:
        return "n/a"
    v = _float(value)
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def success_of(result) -> Optional[float]:
    """Evaluation success rate (fixed target), else the last training evaluation's."""
    for value in (result["metrics"].get("success_rate"), result.get("final_eval_success")):
        if value is not None and math.isfinite(_float(value)):
            return _float(value)
    return None


def learned(result) -> Optional[bool]:
    s = success_of(result)
    return None if s is None else s >= LEARNED_SUCCESS


def converged(result) -> Optional[bool]:
    """The training's convergence flag (summary.json); None for runs that predate it."""
    value = result.get("converged")
    return None if value is None else bool(value)


def counts(result) -> bool:
    """Whether an agent enters Table I and the findings: it learned (evaluation success >=
    LEARNED_SUCCESS) and its training did not end unconverged."""
    return learned(result) is not False and converged(result) is not False


def aggregate(results: Sequence[Mapping]) -> List[dict]:
    """One dict per cell for analysis.table: mean over seeds of each metric, '<metric>_std'
    (sample std, only with >= 2 values), '<metric>_min' / '<metric>_max' (the seed spread),
    n_seeds; v_bell averages its valid seeds ('v_bell_n_valid'), NaN (invalid) when none is.
    The statistics are over the seeds that count (`counts`: n_converged of them) when there is
    one, else over all seeds (table.py then shows 'n/c' in place of the values)."""
    by_cell: Dict[str, List[Mapping]] = {}
    for r in results:
        by_cell.setdefault(r["cell"], []).append(r)
    cells = []
    for cell in [c for c in arm_suite.ALL if c in by_cell]:
        every = by_cell[cell]
        rs = [r for r in every if counts(r)] or every
        out = dict(
            arm_suite.parse_name(cell),
            cell=cell,
            n_seeds=len(every),
            n_converged=sum(counts(r) for r in every),
        )
        for m in AGG_METRICS:
            present = [r["metrics"][m] for r in rs if m in r["metrics"]]
            if not present:
                continue
            values = np.array([_float(v) for v in present])
            valid = values[np.isfinite(values)]
            out[m] = float(valid.mean()) if valid.size else float("nan")
            out[f"{m}_std"] = float(valid.std(ddof=1)) if valid.size >= 2 else None
            out[f"{m}_min"] = float(valid.min()) if valid.size else float("nan")
            out[f"{m}_max"] = float(valid.max()) if valid.size else float("nan")
            if m == "v_bell":
                out["v_bell_n_valid"] = int(valid.size)
        cells.append(out)
    return cells


# ----------------------------------------------------------------------------- findings
def _valid(value):
    return value is not None and math.isfinite(_float(value))


def _groups(cells):
    """{(model, requirement): {ID: cell dict}}."""
    out: Dict[tuple, Dict[int, Mapping]] = {}
    for c in cells:
        out.setdefault((c["model"], c["requirement"]), {})[c["index_of_difficulty"]] = c
    return out


def _correlations(ids, values):
    from scipy import stats

    ids, values = np.asarray(ids, float), np.asarray(values, float)
    if np.ptp(values) == 0:
        return float("nan"), float("nan")
    return float(stats.spearmanr(ids, values)[0]), float(np.corrcoef(ids, values)[0, 1])


def r_f_values(cells) -> Dict[tuple, float]:
    """R_F per (model, requirement) over the IDs with a finite movement time (>= 3 IDs)."""
    out = {}
    for key, by_id in _groups(cells).items():
        pts = sorted(
            (i, c["movement_time"]) for i, c in by_id.items() if _valid(c.get("movement_time"))
        )
        if len(pts) >= table.MIN_IDS_FOR_RF:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", metrics.MetricWarning)
                out[key] = metrics.fitts_correlation([p[0] for p in pts], [p[1] for p in pts])
    return out


def findings(cells: Sequence[Mapping]) -> List[dict]:
    """The paper's qualitative findings checked on our per-cell aggregates.

    Each item: claim, status ('PASS' | 'FAIL' | 'NOT RUN'), evidence (the numbers judged).
    (a) v_bell invalid in every pos cell run.  (b) u_triphasic = 1 (seed mean >= 0.5) in more
    than half the pos_vel / pos_vel_acc cells and in at most a quarter of the pos cells (the
    paper: 30/32 and 3/16); needs both kinds of cells.  (c) Spearman and Pearson of v_bell vs
    ID > 0 in every model x requirement with >= 3 valid IDs.  (d) R_F > 0.9 in every model x
    requirement with >= 3 IDs.  (e) p_line >= 0.9 in every cell.
    """
    out = []

    def add(claim, status, evidence):
        out.append(dict(claim=claim, status=status, evidence=evidence))

    pos = [c for c in cells if c["requirement"] == "pos" and "v_bell" in c]
    valid = [c for c in pos if _valid(c["v_bell"])]
    add(
        "(a) pos-only velocity profiles never drop under 10 % of peak (v_bell invalid in every "
        "pos cell)",
        "NOT RUN" if not pos else ("PASS" if not valid else "FAIL"),
        f"v_bell invalid in {len(pos) - len(valid)}/{len(pos)} pos cells"
        + (
            (
                "; valid in "
                + ", ".join(
                    f"{c['cell']} ({_num(c['v_bell'])}, {c['v_bell_n_valid']}/{c['n_seeds']} seeds)"
                    for c in valid
                )
            )
            if valid
            else ""
        ),
    )

    def triphasic(group):
        return [c for c in group if _valid(c.get("u_triphasic")) and c["u_triphasic"] >= 0.5]

    vel = [c for c in cells if c["requirement"] != "pos" and _valid(c.get("u_triphasic"))]
    pos_u = [c for c in cells if c["requirement"] == "pos" and _valid(c.get("u_triphasic"))]
    tv, tp = len(triphasic(vel)), len(triphasic(pos_u))
    evidence = (
        f"u_triphasic = 1 in {tv}/{len(vel)} pos_vel/pos_vel_acc cells (need > 50 %) "
        f"and {tp}/{len(pos_u)} pos cells (need <= 25 %)"
    )
    if not vel or not pos_u:
        status = "NOT RUN"
        evidence += "; needs both pos and pos_vel/pos_vel_acc cells"
    else:
        status = "PASS" if tv / len(vel) > 0.5 and tp / len(pos_u) <= 0.25 else "FAIL"
    add(
        "(b) triphasic muscle patterns appear with pos_vel and pos_vel_acc, rarely with pos",
        status,
        evidence,
    )

    parts, ok = [], True
    for (model, req), by_id in sorted(_groups(cells).items()):
        pts = sorted((i, c["v_bell"]) for i, c in by_id.items() if _valid(c.get("v_bell")))
        if len(pts) < table.MIN_IDS_FOR_RF:
            continue
        rho, r = _correlations(*zip(*pts))
        ok &= rho > 0 and r > 0
        parts.append(
            f"{model} {req}: Spearman {_num(rho)}, Pearson {_num(r)} over IDs {[p[0] for p in pts]}"
        )
    add(
        "(c) v_bell grows with ID (positive Spearman and Pearson of v_bell vs ID)",
        "NOT RUN" if not parts else ("PASS" if ok else "FAIL"),
        "; ".join(parts)
        or f"no model x requirement has a valid v_bell at >= {table.MIN_IDS_FOR_RF} IDs",
    )

    r_fs = r_f_values(cells)
    add(
        "(d) movement time follows Fitts's law (R_F > 0.9)",
        "NOT RUN"
        if not r_fs
        else ("PASS" if all(_valid(v) and v > 0.9 for v in r_fs.values()) else "FAIL"),
        "; ".join(
            f"{m} {q}: R_F {_num(v, 3)} (paper {_num(paper.paper_value('R_F', q, m), 3)})"
            for (m, q), v in sorted(r_fs.items())
        )
        or f"no model x requirement has movement times at >= {table.MIN_IDS_FOR_RF} IDs",
    )

    lines = [c for c in cells if "p_line" in c]
    low = [c for c in lines if not (_valid(c["p_line"]) and c["p_line"] >= 0.9)]
    add(
        "(e) hand paths are straight (p_line >= 0.9 in every cell)",
        "NOT RUN" if not lines else ("PASS" if not low else "FAIL"),
        (
            f"p_line >= 0.9 in {len(lines) - len(low)}/{len(lines)} cells"
            + (f", min {_num(min(_float(c['p_line']) for c in lines))}" if lines else "")
            + (
                "; below: " + ", ".join(f"{c['cell']} ({_num(c['p_line'])})" for c in low)
                if low
                else ""
            )
        ),
    )
    return out


# ----------------------------------------------------------------------------- report
RESULT_COLUMNS = (
    "cell",
    "model",
    "requirement",
    "index_of_difficulty",
    "seed",
    "status",
    "p_line",
    "v_bell",
    "u_triphasic",
    "u_triphasic_pairs",
    "movement_time",
    "success_rate",
    "u_triphasic_sequence",
    "final_eval_success",
    "final_target_success",
    "learned",
    "counts",
    "preset",
    "steps",
    "total_steps",
    "converged",
    "converged_step",
    "converged_wall_s",
    "converged_cpu_s",
    "stopped_early",
    "cpu_s",
    "updates",
    "train_wall_s",
    "eval_s",
    "job_s",
    "resumed_from_step",
    "attempts",
    "figures",
    "error",
)


def _result_row(r):
    row = dict(
        arm_suite.parse_name(r["cell"]),
        cell=r["cell"],
        seed=r["seed"],
        status="ok",
        learned=learned(r),
        attempts=r.get("attempt", 0) + 1,
        figures=";".join(f"{r['cell']}/seed_{r['seed']}/{f}" for f in r.get("figures", [])),
    )
    for k in AGG_METRICS:
        row[k] = r["metrics"].get(k)
    for k in (
        *SUMMARY_KEYS,
        "train_wall_s",
        "eval_s",
        "job_s",
        "resumed_from_step",
    ):
        row[k] = r.get(k)
    row["counts"] = counts(r)
    row["u_triphasic_sequence"] = " / ".join(
        f"{k} {v}" for k, v in (r["metrics"].get("u_triphasic_sequence") or {}).items()
    )
    return row


def write_results_csv(path, results, failures):
    """One row per (cell, seed): finished jobs, then this run's failures."""
    rows = [_result_row(r) for r in results]
    rows += [
        dict(
            arm_suite.parse_name(f["cell"]),
            cell=f["cell"],
            seed=f["seed"],
            status="failed",
            attempts=f["attempts"],
            error=f["error"].splitlines()[-1],
        )
        for f in failures
    ]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, RESULT_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in RESULT_COLUMNS})


def _fitts_figures(study_dir, results) -> List[str]:
    """figures/fitts_<model>_<requirement>.png (MT against ID, one point per agent, the per-ID
    means, the Fitts line and R_F) per model x requirement with >= table.MIN_IDS_FOR_RF IDs
    whose agents count (`counts`); paths relative to the study directory."""
    groups: Dict[tuple, List[tuple]] = {}
    for r in results:
        if not counts(r):
            continue
        c = arm_suite.parse_name(r["cell"])
        mt = _float(r["metrics"].get("movement_time"))
        if math.isfinite(mt):
            groups.setdefault((c["model"], c["requirement"]), []).append(
                (c["index_of_difficulty"], mt)
            )
    paths = []
    for (model, req), pts in sorted(groups.items()):
        if len({p[0] for p in pts}) < table.MIN_IDS_FOR_RF:
            continue
        rel = os.path.join("figures", f"fitts_{model}_{req}.png")
        try:
            figures.plot_fitts(
                [p[0] for p in pts],
                [p[1] for p in pts],
                os.path.join(study_dir, rel),
                title=f"{model}, {req}: movement time against ID",
            )
            paths.append(rel)
        except Exception as e:  # noqa: BLE001 -- a figure must not lose the report
            _log(f"warning: Fitts figure for {model} {req} failed: {e}")
    return paths


def _md_table(header, rows):
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _spread(c, metric, digits=2):
    """'mean±std [min, max]' over a cell's counted seeds; '-' when undefined."""
    mean = c.get(metric)
    if mean is None:
        return "n/a"
    text = _num(mean, digits)
    if c.get(f"{metric}_std") is not None:
        text += f"±{_num(c[f'{metric}_std'], digits)}"
        text += f" [{_num(c.get(f'{metric}_min'), digits)}, {_num(c.get(f'{metric}_max'), digits)}]"
    return text


def _budget(r) -> str:
    """'study, 1,200,000/4,000,000 steps, converged at 900,000' for the agents table."""
    steps, total = r.get("steps"), r.get("total_steps")
    text = f"{r.get('preset') or 'n/a'}, "
    text += f"{steps:,}" if isinstance(steps, int) else "n/a"
    text += f"/{total:,} steps" if isinstance(total, int) else " steps"
    if r.get("converged_step") is not None:
        text += f", converged at {r['converged_step']:,}"
        if r.get("stopped_early"):
            text += " (stopped early)"
    elif converged(r) is False:
        text += ", **not converged**"
    return text


def write_report(study_dir, results, failures) -> str:
    """report.md (+ report.csv, table.md, results.csv, figures/); returns report.md's path."""
    study_dir = os.path.abspath(study_dir)
    settings = _read_json(os.path.join(study_dir, STUDY_FILE)) or {}
    cells = aggregate(results)
    table_md = os.path.join(study_dir, "table.md")
    table.write_table(cells, table_md, os.path.join(study_dir, "report.csv"))
    write_results_csv(os.path.join(study_dir, "results.csv"), results, failures)
    fitts = _fitts_figures(study_dir, results)

    left_out = [r for r in results if not counts(r)]
    presets = sorted({str(r.get("preset")) for r in results if r.get("preset")})
    md = [
        "# Arm-reaching study report",
        "",
        f"Study directory `{study_dir}`; preset `{settings.get('preset')}`, overrides "
        f"`{settings.get('overrides')}`, {settings.get('rollouts')} evaluation rollouts per "
        f"agent. {len(results)} finished job(s) over {len(cells)} cell(s), {len(failures)} "
        f"failed in the latest run. Written {time.strftime('%Y-%m-%d %H:%M:%S')}."
        + (f" Agents trained with preset(s) {', '.join(presets)}." if presets else ""),
        "",
    ]
    if left_out:
        md += [
            f"**Warning: {len(left_out)} of {len(results)} agent(s) did not converge or did "
            f"not learn** (training not converged, or evaluation success < "
            f"{LEARNED_SUCCESS:.0%}): "
            + ", ".join(
                f"{r['cell']} seed {r['seed']} (success {_num(success_of(r))}"
                + (", not converged" if converged(r) is False else "")
                + ")"
                for r in left_out
            )
            + ". Their metrics describe an agent that does not reach the target: Table I "
            f"shows `{table.NOT_CONVERGED}` for a cell with no other seed, `[k/n]` when k of "
            "n seeds count.",
            "",
        ]
    md += [
        "## Table I: ours (paper)",
        "",
        "One table per model, mean over the seeds that count, the paper's value in brackets; "
        f"`{table.NOT_CONVERGED}` = no seed converged, `[k/n]` = k of n seeds count, `*` = two "
        "or three triphasic muscle pairs, `-` = invalid (v_bell: the speed never falls under "
        "10 % of its peak). The paper's full layout with the seed spread: `table.md`; as "
        "CSV: `report.csv`; per cell and seed: `results.csv`.",
        "",
        table.to_compact_markdown(cells),
        "## Seed spread per cell",
        "",
        "Mean ± sample std [min, max] over the seeds that count (over all seeds for a cell "
        "where none does). v_bell margin: how far (m/s) the deepest dip on either side of the "
        "peak falls under the 10 %-of-peak threshold (< 0: invalid).",
        "",
    ]
    rows = [
        [
            c["cell"],
            f"{c['n_converged']}/{c['n_seeds']}",
            _spread(c, "p_line"),
            _spread(c, "v_bell"),
            _spread(c, "v_bell_margin", 3),
            _spread(c, "u_triphasic"),
            _spread(c, "movement_time", 3),
            _spread(c, "success_rate"),
        ]
        for c in cells
    ]
    md += [
        _md_table(
            (
                "cell",
                "count/seeds",
                "p_line",
                "v_bell",
                "v_bell margin (m/s)",
                "u_triphasic",
                "MT (s)",
                "success",
            ),
            rows,
        )
        if rows
        else "(none finished)",
        "",
        "## The paper's findings, checked on our cells",
        "",
    ]
    if left_out:
        # An agent that never reaches the target has paths and profiles, but not of a reach.
        md += [
            "Judged on the agents that converged and learned only (evaluation success >= "
            f"{LEARNED_SUCCESS:.0%}); left out: "
            + ", ".join(f"{r['cell']} seed {r['seed']}" for r in left_out)
            + ".",
            "",
        ]
    learned_cells = aggregate([r for r in results if counts(r)])
    for item in findings(learned_cells):
        md += [f"- **{item['status']}** {item['claim']}.  ", f"  {item['evidence']}."]
    md += [""]
    if fitts:
        md += ["## Movement time vs ID", ""] + [f"![{p}]({p})" for p in fitts] + [""]

    md += [
        "## Agents (per cell and seed)",
        "",
        "Training: preset, steps trained / budget, step at convergence. Success: evaluation "
        "rollouts reaching the fixed target; target: the training's last greedy success on "
        "it. u_triphasic: score (triphasic pairs) and each pair's phase sequence S / B / E.",
        "",
    ]
    rows = []
    for r in results:
        m, s = r["metrics"], success_of(r)
        fig = " ".join(
            f"[{os.path.splitext(os.path.basename(f))[0]}]({r['cell']}/seed_{r['seed']}/{f})"
            for f in r.get("figures", [])
        )
        sequence = m.get("u_triphasic_sequence") or {}
        rows.append(
            [
                r["cell"],
                r["seed"],
                _budget(r),
                _num(m.get("p_line")),
                _num(m.get("v_bell")),
                _num(m.get("v_bell_margin"), 3),
                f"{_num(m.get('u_triphasic'), 0)} ({_num(m.get('u_triphasic_pairs'), 0)}) "
                + " / ".join(sequence.get(k, "?") for k in ("S", "B", "E")),
                _num(m.get("movement_time"), 3),
                _num(s),
                _num(r.get("final_target_success")),
                "yes" if counts(r) else "**NO**",
                fig or "-",
                "; ".join(m.get("notes") or []) or "-",
            ]
        )
    md += [
        _md_table(
            (
                "cell",
                "seed",
                "training",
                "p_line",
                "v_bell",
                "v_bell margin",
                "u_triphasic (pairs) S / B / E",
                "MT (s)",
                "success",
                "target",
                "counts",
                "figures",
                "notes",
            ),
            rows,
        )
        if rows
        else "(none finished)",
        "",
    ]

    md += [
        "## Compute per cell",
        "",
        "Summed over seeds: training wall-clock of the training loop over all resumes "
        "(summary.json), environment steps, gradient updates, evaluation wall-clock, and job "
        "wall-clock (the last job process from its first import: setup, JAX compilation, "
        "training and evaluation; n/a for jobs run outside the study).",
        "",
    ]
    keys = ("train_wall_s", "steps", "updates", "eval_s", "job_s")
    rows, totals = [], np.zeros(len(keys))
    for c in cells:
        rs = [r for r in results if r["cell"] == c["cell"]]
        vals = [sum(_float(r.get(k)) for r in rs) for k in keys]
        totals += np.nan_to_num(vals)
        rows.append([c["cell"], len(rs)] + [_num(v, 0) for v in vals])
    if rows:
        rows.append(["**total**", len(results)] + [_num(v, 0) for v in totals])
    md += [
        _md_table(
            ("cell", "seeds", "training s", "env steps", "updates", "evaluation s", "job s"), rows
        )
        if rows
        else "(none finished)",
        "",
    ]

    md += ["## Failures (latest run)", ""]
    if failures:
        for f in failures:
            md += [
                f"- `{f['cell']}` seed {f['seed']}: failed {f['attempts']} attempt(s); log "
                f"`{f['workdir']}/job.log`",
                "",
                "  ```",
                *("  " + line for line in f["error"].splitlines()),
                "  ```",
            ]
    else:
        md += ["None."]
    path = os.path.join(study_dir, "report.md")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(md) + "\n")
    return path


# ----------------------------------------------------------------------------- CLI
FLAGS = flags.FLAGS


def _define_flags():
    """The CLI's flags, defined by main() only: agents.train and analysis.evaluate define
    flags of the same names, and job processes import this module (as spawn's __mp_main__)
    and those."""
    if "study_dir" in FLAGS:
        return
    flags.DEFINE_string(
        "cells",
        "",
        "comma-separated fnmatch patterns over the 48 cell names "
        "<model>_<requirement>_id<k>, e.g. 'baseline_pos_id*,*_pos_vel_id5'; "
        "empty = all 48",
    )
    flags.DEFINE_string(
        "seeds",
        "1",
        "number of seeds per cell (3 = seeds 0,1,2) or a comma list (0,5; a single seed: 7,)",
    )
    flags.DEFINE_string(
        "preset",
        "study",
        "training preset (agents/presets.py): study (the default: the paper's DEP warm-up, then "
        "a cheaper learner), paper, tiny",
    )
    flags.DEFINE_bool(
        "status",
        False,
        "print every job's state (steps, greedy success, ETA) from --study_dir and exit; "
        "works while a study runs or after it stopped",
    )
    flags.DEFINE_multi_string("set", [], "training config override field=value (agents.train)")
    flags.DEFINE_integer("rollouts", 1000, "evaluation rollouts per agent")
    flags.DEFINE_string("study_dir", "runs/study", "directory of the study (jobs and report)")
    flags.DEFINE_enum("backend", "local", list(backends.BACKENDS), "where jobs run")
    flags.DEFINE_integer(
        "concurrency", None, "local backend: single-threaded jobs at once (default: one per core)"
    )
    flags.DEFINE_string(
        "ray_address",
        "",
        "ray backend: cluster address ('auto', "
        "'ray://host:10001'); empty = start a local Ray instance",
    )
    flags.DEFINE_float("ray_num_cpus", 1, "ray backend: CPUs reserved per job")
    flags.DEFINE_integer("retries", 2, "extra attempts of a failed job")
    flags.DEFINE_bool("novideo", False, "skip the evaluation videos")


def main(argv=None):
    """Console entry point (`arm-study`, `python -m analysis.study`)."""

    def body():
        if FLAGS.status:
            print(format_status(study_status(FLAGS.study_dir)))
            return
        out = run_study(
            FLAGS.study_dir,
            select_cells(FLAGS.cells),
            parse_seeds(FLAGS.seeds),
            FLAGS.preset,
            FLAGS.set,
            FLAGS.rollouts,
            not FLAGS.novideo,
            FLAGS.backend,
            FLAGS.concurrency,
            FLAGS.ray_address,
            FLAGS.ray_num_cpus,
            FLAGS.retries,
        )
        print(out["report"])
        if out["failures"]:
            print(
                f"{len(out['failures'])} job(s) failed: see {FLAGS.study_dir}/failures.json",
                file=sys.stderr,
            )
            sys.exit(1)

    cli.run(__name__, _define_flags, body, (ValueError,), argv)


if __name__ == "__main__":
    main()
