r"""The factorial study: cells x seeds, each trained then evaluated, and one report.

  python -m study --cells 'baseline_pos_id*' --seeds 1          # 4 cells, study preset
  python -m study --cells 'hybrid_*' --seeds 3 --preset paper --backend ray \
      --ray_address auto --study_dir /shared/study
  python -m study --cells '*' --seeds 1 --backend population --population_size 24
  python -m study --study_dir runs/study --status   # every job's state, any time
  python -m study --study_dir results --report      # the report of the finished jobs only

(`arm-study` is the same command.)  While jobs run, the driver
prints one progress line per running job every minute (step, greedy success, ETA; from each
job's progress.json and log.csv).

`--study_dir` holds `<cell>/seed_<s>/` (one training workdir each, agents.workdir, with its
`evaluation/metrics.json`, `job.json` and `job.log`), `study.json` (the study's settings),
`failures.json` (the jobs that failed in the latest run), `report.md`, `report.csv` (the
paper-layout table), `results.csv` (one row per cell and seed) and `figures/`.

Rerunning the same command skips finished jobs (metrics written and training finished),
resumes interrupted ones from their checkpoints and retries failed ones; a study directory
keeps the preset, overrides and rollouts it was made with (other values are an error).  The
report (analysis.report) covers every finished job in the study directory, whichever run made
it.  `--extend_to N` gives the jobs that have not converged a larger budget: they train on from
their checkpoints to N steps and are evaluated again (the earlier evaluation is kept as
`evaluation_step_<step>/`); converged jobs are left as they are.

  python -m study --cells '*_id5' --seeds 3 --extend_to 9000000   # after a first pass

Test hook: ARM_STUDY_INJECT_FAILURE='<pattern>[=<attempts>],...' makes the jobs of the
matching cells raise on their first <attempts> attempts (default: every attempt).
"""

import dataclasses
import fnmatch
import os
import sys
import time
from typing import Dict, List, Mapping, Optional


from absl import flags  # noqa: E402

import arm_suite  # noqa: E402
from agents import cli, files  # noqa: E402
from analysis.report import fmt_num, write_report  # noqa: E402
from study import backends, jobs, layout  # noqa: E402
from study import results as results_lib  # noqa: E402
from study.jobs import Job, is_finished, job_dir, scan_results  # noqa: E402
from study.status import (  # noqa: E402
    ProgressReporter,
    format_status,
    log,
    study_status,
)


FIXED_SETTINGS = ("preset", "overrides", "rollouts")
"""Settings a study directory keeps: rerunning with other values is an error."""

PROGRESS_EVERY_S = 60.0
"""The driver prints one progress line per running job this often (s)."""

INJECT_ENV = "ARM_STUDY_INJECT_FAILURE"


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


def check_study_settings(study_dir, settings: Mapping, run_info: Mapping) -> dict:
    """Creates study.json, or checks the given settings against it; appends this run."""
    os.makedirs(study_dir, exist_ok=True)
    path = os.path.join(study_dir, layout.SETTINGS_FILE)
    saved = files.read_json(path)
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


def _finished_elsewhere(job, study_dir, results_dir, drift) -> bool:
    """Whether `job`, not started here, was published to `results_dir` by another driver
    since this one started; it is then restored into `study_dir` (study.results.restore_job)."""
    if not results_dir or job.attempt or jobs.checkpoint_step(job.workdir):
        return False
    relative = results_lib.job_relpath(job.cell, job.seed)
    return (
        results_lib.restore_job(results_dir, study_dir, relative)
        and is_finished(job.workdir)
        and not jobs.drift_pending(job.workdir, drift)
    )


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
    population_size=None,
    extend_to=None,
    results_dir=None,
    commit_results=False,
    keep_checkpoints=False,
    drift=(),
) -> dict:
    """Runs the selected (cell, seed) jobs not finished yet, then writes the report.

    While jobs run, one line per running job every `progress_every` s (0: none) gives its
    step, greedy success and ETA (`progress_line`).

    Args:
      cells: list of names or comma-separated patterns (see select_cells); None = all 48.
      seeds: list of seeds.  preset, overrides: training (agents.train).  rollouts, video:
        evaluation.  backend: 'local' (concurrency single-threaded processes, default one per
        core), 'population' (concurrency single-threaded processes, each training up to
        population_size jobs as one agents.population; default
        backends.DEFAULT_POPULATION_SIZE) or 'ray' (ray_address '' = a local instance;
        ray_num_cpus per task).  retries: extra attempts of a failed job.  inject_failures:
        test hook {cell pattern: attempts that fail}.  extend_to: a step budget N (None: off);
        every selected job that has not converged and whose budget is below N trains on to N
        steps (from its last checkpoint; `agents.train --set total_steps=N`) and is evaluated
        again, its earlier evaluation kept as `evaluation_step_<step>/`; converged jobs are
        left as they are.  results_dir: a folder (e.g. the repository's `results/`) that
        receives each finished job's small files and policy as it finishes
        (study.results.publish), and from which the study directory's missing jobs are first
        restored (so a study whose machine was lost resumes from it); its report is written
        at the end.  commit_results: commit each published job in the git work tree that holds
        results_dir.  keep_checkpoints: keep converged jobs' checkpoints (extending them
        needs one); by default they are removed once the job is evaluated.  drift: steps after
        convergence (env steps) at which each converged job's policy snapshots are also
        evaluated, deterministic and sampled, into its drift.csv (analysis.drift; the
        training needs snapshot_every).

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
    if population_size is not None and backend != "population":
        raise ValueError(
            f"population_size is a setting of the population backend, not of {backend!r}"
        )
    if population_size is not None and int(population_size) < 1:
        raise ValueError(f"population_size must be >= 1, got {population_size!r}")
    study_config = apply_overrides(get_preset(preset), overrides)  # fails here, not 48x
    if extend_to is not None:
        if int(extend_to) <= study_config.total_steps:
            raise ValueError(
                f"extend_to must exceed the study's budget of {study_config.total_steps} steps "
                f"(preset {preset!r} with its overrides), got {extend_to!r}"
            )
        extend_to = int(extend_to)
    if concurrency is None:
        concurrency = os.cpu_count() or 1  # single-threaded jobs: one per core
    study_dir = os.path.abspath(study_dir)
    saved_settings = check_study_settings(
        study_dir,
        dict(preset=preset, overrides=overrides, rollouts=int(rollouts)),
        dict(cells=cells, seeds=seeds, backend=backend, video=bool(video), extend_to=extend_to),
    )
    injections = dict(parse_injections(os.environ.get(INJECT_ENV)), **(inject_failures or {}))
    if commit_results and not results_dir:
        raise ValueError("commit_results needs results_dir (the folder to commit)")
    if results_dir:
        results_dir = os.path.abspath(results_dir)
        if commit_results and results_lib.git_toplevel(os.path.dirname(results_dir)) is None:
            raise ValueError(f"commit_results: {results_dir} is not inside a git work tree")
        published = files.read_json(os.path.join(results_dir, layout.SETTINGS_FILE)) or {}
        clash = {
            k: dict(given=saved_settings[k], published=published[k])
            for k in FIXED_SETTINGS
            if k in published and published[k] != saved_settings[k]
        }
        if clash:
            raise ValueError(
                f"{results_dir} holds jobs of a study with other settings {clash}: one results "
                "folder holds one protocol; choose another --results_dir"
            )
        restored = results_lib.restore(results_dir, study_dir)
        if restored:
            log(f"restored {len(restored)} finished job(s) from {results_dir}")

    todo, skipped, extended = [], [], []
    for cell in cells:
        for seed in seeds:
            workdir = job_dir(study_dir, cell, seed)
            budget = jobs.extension_budget(workdir, extend_to)
            # A job killed after its evaluation but before its drift points runs again for
            # those alone (jobs.run_job).
            if budget is None and is_finished(workdir) and not jobs.drift_pending(workdir, drift):
                skipped.append(f"{cell}/seed_{seed}")
                missing = results_lib.unpublished(workdir, results_dir) if results_dir else []
                if missing:  # finished, but killed before it was published
                    job = Job(cell, seed, workdir, preset)
                    _publish(job, study_dir, results_dir, commit_results, names=missing)
                continue
            # An extension is one more override: an existing run accepts a larger total_steps
            # and refuses every other change (agents.workdir.resolve).
            job_overrides = tuple(overrides) + ((f"total_steps={budget}",) if budget else ())
            if budget:
                extended.append(f"{cell}/seed_{seed}")
            fail = max([n for p, n in injections.items() if fnmatch.fnmatchcase(cell, p)] or [0])
            todo.append(
                Job(
                    cell,
                    seed,
                    workdir,
                    preset,
                    job_overrides,
                    int(rollouts),
                    bool(video),
                    0,
                    fail,
                    keep_checkpoints=bool(keep_checkpoints),
                    drift=tuple(int(d) for d in drift),
                )
            )
    log(
        f"{len(cells)} cell(s) x {len(seeds)} seed(s): {len(skipped)} finished, "
        f"{len(todo)} to run on {backend}"
        + (
            f" ({len(extended)} not converged, trained on to {extend_to} steps)"
            if extend_to
            else ""
        )
        + (f" ({concurrency} at a time)" if backend == "local" else "")
        + (
            f" (populations of up to {population_size or backends.DEFAULT_POPULATION_SIZE} "
            f"jobs, {concurrency} at a time)"
            if backend == "population"
            else ""
        )
    )

    failures = []
    if todo:
        runner = backends.make_backend(
            backend, concurrency, ray_address, ray_num_cpus, population_size
        )
        queue, done, total = list(todo), 0, len(todo)
        reporter = ProgressReporter(progress_every)
        try:
            while queue or runner.busy():
                while queue and runner.has_capacity():
                    job = queue.pop(0)
                    if _finished_elsewhere(job, study_dir, results_dir, drift):
                        # Another driver sharing the results folder finished it meanwhile.
                        log(f"skip {job.name}: finished meanwhile, restored from {results_dir}")
                        skipped.append(job.name)
                        total -= 1
                        continue
                    step = jobs.checkpoint_step(job.workdir)
                    log(
                        f"start {job.name}"
                        + (f" (attempt {job.attempt + 1})" if job.attempt else "")
                        + (f", resuming from step {step}" if step else "")
                    )
                    runner.submit(job)
                    reporter.add(job)
                if not runner.busy():  # every job left in the queue was finished elsewhere
                    continue
                job, outcome = runner.next_done()
                reporter.remove(job)
                if outcome.ok:
                    done += 1
                    r = outcome.result
                    log(
                        f"done {job.name} [{done}/{total}]: train {r['train_s']:.0f} s, eval "
                        f"{r['eval_s']:.0f} s, success {fmt_num(r['metrics'].get('success_rate'))}"
                    )
                    if results_dir:
                        _publish(job, study_dir, results_dir, commit_results)
                elif job.attempt < retries:
                    log(
                        f"FAILED {job.name} attempt {job.attempt + 1}/{retries + 1}, retrying: "
                        f"{outcome.error.splitlines()[-1] if outcome.error else ''}"
                    )
                    queue.append(dataclasses.replace(job, attempt=job.attempt + 1))
                else:
                    done += 1
                    log(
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
            log("interrupted: stopping running jobs; rerun the same command to resume them")
            raise
        finally:
            reporter.stop()
            runner.close()
    files.write_json_atomic(os.path.join(study_dir, "failures.json"), failures)
    results = scan_results(study_dir)
    report = write_report(
        study_dir, results, failures, log=log, settings=layout.read_settings(study_dir)
    )
    log(f"report: {report}")
    if results_dir:
        published = report_of(results_dir, log=lambda m: None)
        log(f"report of {results_dir}: {published}")
        if commit_results:
            _commit_report(results_dir)
    return dict(
        report=report,
        results=results,
        failures=failures,
        ran=[j.name for j in todo if j.name not in skipped],
        skipped=skipped,
    )


REPORT_FILES = ("report.md", "report.csv", "table.md", "results.csv")
"""What analysis.report writes beside the jobs (with figures/)."""


def report_of(study_dir, log=print) -> str:
    """Writes the report of the finished jobs in `study_dir` (a study directory or a results
    folder) and returns report.md's path; nothing is trained."""
    results = scan_results(study_dir)
    return write_report(study_dir, results, [], log=log, settings=layout.read_settings(study_dir))


def _commit_report(results_dir):
    figures_dir = os.path.join(results_dir, "figures")
    paths = [os.path.join(results_dir, n) for n in REPORT_FILES]
    if os.path.isdir(figures_dir):
        paths += [os.path.join(figures_dir, n) for n in sorted(os.listdir(figures_dir))]
    try:
        if results_lib.commit([p for p in paths if os.path.exists(p)], "results: report"):
            log(f"committed the report of {results_dir}")
    except results_lib.ResultsError as e:
        log(f"could not commit the report of {results_dir}: {e}")


def _publish(job, study_dir, results_dir, commit, names=results_lib.RESULT_FILES):
    """Copies a finished job (its result files in `names`, and the study's settings) to
    results_dir, and commits them if asked.  A failure here is logged, never fatal: the job
    itself is safe in study_dir."""
    try:
        paths = results_lib.publish(job.workdir, results_dir, names)
        settings = os.path.join(study_dir, layout.SETTINGS_FILE)
        if paths and not os.path.exists(os.path.join(results_dir, layout.SETTINGS_FILE)):
            paths += results_lib.publish_settings(settings, results_dir)
        if commit and results_lib.commit(paths, f"results: {job.cell} seed {job.seed}"):
            log(f"committed {job.name} in {results_dir}")
        elif paths:
            log(f"published {job.name} in {results_dir}")
    except (OSError, results_lib.ResultsError) as e:
        log(f"could not publish {job.name} in {results_dir}: {e}")


FLAGS = flags.FLAGS


def _define_flags():
    """The CLI's flags, defined by main() only (see agents.cli.run): job processes import
    this module (as spawn's __mp_main__) beside other entry points whose flags share names
    with these (analysis.evaluate's)."""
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
        "a cheaper learner), protocol (the full study's: study trained 1.6e6 steps past "
        "convergence, with policy snapshots), paper, tiny",
    )
    flags.DEFINE_bool(
        "status",
        False,
        "print every job's state (steps, greedy success, ETA) from --study_dir and exit; "
        "works while a study runs or after it stopped",
    )
    flags.DEFINE_bool(
        "report",
        False,
        "write the report of the finished jobs in --study_dir (a study directory or a results "
        "folder) and exit; nothing is trained",
    )
    flags.DEFINE_multi_string("set", [], "training config override field=value (agents.train)")
    flags.DEFINE_integer("rollouts", 1000, "evaluation rollouts per agent")
    flags.DEFINE_string("study_dir", "runs/study", "directory of the study (jobs and report)")
    flags.DEFINE_enum("backend", "local", list(backends.BACKENDS), "where jobs run")
    flags.DEFINE_integer(
        "concurrency",
        None,
        "local backend: single-threaded jobs at once; population backend: single-threaded "
        "population processes at once (default: one per core)",
    )
    flags.DEFINE_integer(
        "population_size",
        None,
        "population backend: jobs trained together in one process, their update rounds "
        "stacked (lax.map on a CPU, vmap on an accelerator); default "
        f"{backends.DEFAULT_POPULATION_SIZE} (each agent's replay takes up to ~0.42 GB at the "
        "study and paper presets)",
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
    flags.DEFINE_integer(
        "extend_to",
        None,
        "train every selected job that has not converged on to this many steps (from its "
        "last checkpoint) and evaluate it again; converged jobs are kept as they are. Must "
        "exceed the study's budget (the preset's total_steps with --set)",
    )
    flags.DEFINE_string(
        "results_dir",
        "",
        "folder that receives each finished job's small files and policy (~100 KB) as it "
        "finishes, e.g. the repository's results/; missing jobs of --study_dir are first "
        "restored from it, and its report is written at the end",
    )
    flags.DEFINE_bool("commit_results", False, "commit each job published in --results_dir (git)")
    flags.DEFINE_list(
        "drift",
        [],
        "steps after convergence at which each converged job's policy snapshots are also "
        "evaluated (deterministic and sampled) into its drift.csv, e.g. 0,400000,800000; needs "
        "--set snapshot_every=N (the protocol preset keeps them)",
    )
    flags.DEFINE_bool(
        "keep_checkpoints",
        False,
        "keep converged jobs' checkpoints (~0.4 GB each; needed to train them further)",
    )


def main(argv=None):
    """Console entry point (`arm-study`, `python -m study`)."""

    def body():
        if FLAGS.status:
            print(format_status(study_status(FLAGS.study_dir)))
            return
        if FLAGS.report:
            print(report_of(FLAGS.study_dir))
            return
        try:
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
                population_size=FLAGS.population_size,
                extend_to=FLAGS.extend_to,
                results_dir=FLAGS.results_dir or None,
                commit_results=FLAGS.commit_results,
                keep_checkpoints=FLAGS.keep_checkpoints,
                drift=[int(float(d)) for d in FLAGS.drift],
            )
        except KeyboardInterrupt as e:
            # run_study has said "interrupted" and stopped its jobs after their checkpoints; a
            # traceback would only bury that line.
            sys.exit(backends.exit_status(e))
        print(out["report"])
        if out["failures"]:
            print(
                f"{len(out['failures'])} job(s) failed: see {FLAGS.study_dir}/failures.json",
                file=sys.stderr,
            )
            sys.exit(1)

    cli.run(__name__, _define_flags, body, (ValueError,), argv)
