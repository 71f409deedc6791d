"""A study's finished jobs as a small folder that outlives the machine that trained them.

`publish(workdir, results_dir)` copies what a user of a finished job needs (its settings,
logs, summary, evaluation and policy: `RESULT_FILES`, ~100 KB) to
`<results_dir>/<cell>/seed_<s>/`, the layout of the study directory itself, so the folder is
a study directory of its own: `python -m study --study_dir results --report` writes its report,
`agents.load_policy` and `python -m analysis.evaluate --workdir results/<cell>/seed_<s>`
replay any agent from it.  `restore(results_dir, study_dir)` puts the published jobs back into
a study directory whose machine was lost, so the runner treats them as finished.
`commit(paths, message)` records published files in the enclosing git repository.

Nothing here imports JAX; only the file layout of agents.workdir and study.jobs is read.
"""

import os
import shutil
import subprocess
import time
from typing import List, Optional

from agents import workdir as workdir_lib
from agents.files import replace_durably, temp_path
from study.layout import SETTINGS_FILE

# Seconds to wait before each retry of a git command that found the index locked.
LOCK_WAITS_S = (0.5, 1.0, 2.0, 4.0, 8.0)

RESULT_FILES = (
    workdir_lib.CONFIG_FILE,
    workdir_lib.LOG_FILE,
    workdir_lib.SUMMARY_FILE,
    "job.json",
    workdir_lib.POLICY_FILE,
    os.path.join("evaluation", "metrics.json"),
    os.path.join("evaluation", "profiles.npz"),
    "drift.csv",
)
"""A finished job's files that a results folder keeps (relative to the job's workdir); job.json
(absent for runs trained outside the study) and drift.csv (analysis.drift's snapshot
evaluations, when made) are skipped when missing."""

REQUIRED_FILES = (
    workdir_lib.CONFIG_FILE,
    workdir_lib.SUMMARY_FILE,
    workdir_lib.POLICY_FILE,
    os.path.join("evaluation", "metrics.json"),
)


class ResultsError(ValueError):
    """A job cannot be published or restored (what is missing is in the message)."""


def job_relpath(cell, seed):
    return os.path.join(cell, f"seed_{int(seed)}")


def copy_atomically(source, target):
    """Copies `source` to `target` (folders made), replacing it atomically and durably."""
    os.makedirs(os.path.dirname(target), exist_ok=True)
    tmp = temp_path(target)
    shutil.copyfile(source, tmp)
    replace_durably(tmp, target)


def _job_identity(workdir):
    config = workdir_lib.read_config(workdir)
    try:
        return config["env"], int(config["seed"])
    except (TypeError, KeyError, ValueError):
        raise ResultsError(f"{workdir} holds no readable config.json (not a training run)")


def _target_dir(workdir, results_dir) -> Optional[str]:
    """The folder of `results_dir` that publishes the job in `workdir`, or None when that
    is `workdir` itself (the study directory is the results folder).  Raises ResultsError
    when `workdir` is not a training run."""
    cell, seed = _job_identity(workdir)
    target_dir = os.path.join(results_dir, job_relpath(cell, seed))
    if os.path.abspath(target_dir) == os.path.abspath(workdir):
        return None
    return target_dir


def publish(workdir, results_dir, names=RESULT_FILES) -> List[str]:
    """Copies a finished job's `RESULT_FILES` (or those of them in `names`) into
    `<results_dir>/<cell>/seed_<s>/` (each file replaced atomically); returns the paths
    written.  Raises ResultsError when the job is not finished and evaluated (the required
    files are named)."""
    missing = [n for n in REQUIRED_FILES if not os.path.exists(os.path.join(workdir, n))]
    if missing:
        raise ResultsError(
            f"{workdir} is not a finished, evaluated job: it lacks {', '.join(missing)}"
        )
    target_dir = _target_dir(workdir, results_dir)
    if target_dir is None:
        return []
    written = []
    for name in (n for n in RESULT_FILES if n in names):
        source = os.path.join(workdir, name)
        if os.path.exists(source):
            target = os.path.join(target_dir, name)
            copy_atomically(source, target)
            written.append(target)
    return written


def unpublished(workdir, results_dir) -> List[str]:
    """The `RESULT_FILES` of the finished job in `workdir` that `results_dir` lacks (relative
    names; all of them for a job never published).  A file present in both counts as
    published even when they differ: the results folder's copy may have been amended since
    (a field added to an old summary), and is the one kept."""
    try:
        target_dir = _target_dir(workdir, results_dir)
    except ResultsError:
        return []
    if target_dir is None:
        return []
    return [
        name
        for name in RESULT_FILES
        if os.path.exists(os.path.join(workdir, name))
        and not os.path.exists(os.path.join(target_dir, name))
    ]


def publish_settings(settings_path, results_dir) -> List[str]:
    """Copies the study's settings file (study.json) into results_dir, so that it can be
    restored as the study directory of a new machine; returns the path written."""
    if not os.path.exists(settings_path):
        return []
    target = os.path.join(results_dir, os.path.basename(settings_path))
    copy_atomically(settings_path, target)
    return [target]


def published_jobs(results_dir, cell=None) -> List[str]:
    """The job folders (`<cell>/seed_<s>`, relative) under `results_dir` (of `cell` only, if
    given) holding every required file, sorted."""
    found = []
    if not os.path.isdir(results_dir):
        return found
    for cell in [cell] if cell else sorted(os.listdir(results_dir)):
        root = os.path.join(results_dir, cell)
        if not os.path.isdir(root):
            continue
        for name in sorted(os.listdir(root)):
            job = os.path.join(cell, name)
            if name.startswith("seed_") and all(
                os.path.exists(os.path.join(results_dir, job, n)) for n in REQUIRED_FILES
            ):
                found.append(job)
    return found


def restore_job(results_dir, study_dir, job) -> bool:
    """Copies the published job `job` (`<cell>/seed_<s>`) of `results_dir` into `study_dir`
    where the study directory has no summary.json for it yet; returns whether it did.  A job
    folder with training in progress (a checkpoint or log but no summary) is left alone: its
    own files are newer."""
    if job not in published_jobs(results_dir, job.split(os.sep)[0]):
        return False
    workdir = os.path.join(study_dir, job)
    if os.path.exists(os.path.join(workdir, workdir_lib.SUMMARY_FILE)):
        return False
    if os.path.isdir(os.path.join(workdir, workdir_lib.CHECKPOINT_DIR)):
        return False
    if os.path.abspath(workdir) == os.path.abspath(os.path.join(results_dir, job)):
        return False
    for name in RESULT_FILES:
        source = os.path.join(results_dir, job, name)
        if os.path.exists(source):
            copy_atomically(source, os.path.join(workdir, name))
    return True


def restore(results_dir, study_dir) -> List[str]:
    """Copies every published job of `results_dir` into `study_dir` where the study directory
    has no summary.json for it yet (a job the lost machine had finished, or never reached);
    returns the jobs restored (relative names).  See `restore_job`."""
    settings = os.path.join(results_dir, SETTINGS_FILE)
    if os.path.exists(settings) and not os.path.exists(os.path.join(study_dir, SETTINGS_FILE)):
        copy_atomically(settings, os.path.join(study_dir, SETTINGS_FILE))
    return [job for job in published_jobs(results_dir) if restore_job(results_dir, study_dir, job)]


def git_toplevel(path) -> Optional[str]:
    """The git work tree that holds `path`, or None."""
    try:
        out = subprocess.run(
            ["git", "-C", os.path.abspath(path), "rev-parse", "--show-toplevel"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip() or None


def commit(paths, message) -> bool:
    """Commits `paths` (files in one git work tree) with `message`, and nothing else that is
    staged; returns False when there was nothing to commit.  Raises ResultsError when the
    files are in no git work tree or git fails (its message)."""
    if not paths:
        return False
    top = git_toplevel(os.path.dirname(os.path.abspath(paths[0])))
    if top is None:
        raise ResultsError(f"{paths[0]} is not inside a git work tree: cannot commit it")
    relative = [os.path.relpath(os.path.abspath(p), top) for p in paths]

    def git(*args):
        # Another writer of the same work tree (a second study driver, a person committing)
        # holds git's index lock for well under a second; waiting it out keeps a finished
        # job from staying uncommitted.
        for wait_s in LOCK_WAITS_S + (None,):
            done = subprocess.run(["git", "-C", top, *args], capture_output=True, text=True)
            if wait_s is None or not (done.returncode and "index.lock" in done.stderr):
                return done
            time.sleep(wait_s)

    added = git("add", "--", *relative)
    if added.returncode:
        raise ResultsError(f"git add failed: {added.stderr.strip()}")
    if not git("diff", "--cached", "--quiet", "--", *relative).returncode:
        return False  # identical to what is committed
    done = git("commit", "-q", "-m", message, "--", *relative)
    if done.returncode:
        raise ResultsError(f"git commit failed: {done.stderr.strip() or done.stdout.strip()}")
    return True
