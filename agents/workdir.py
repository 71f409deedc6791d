"""One training run's directory (its workdir): the layout, and the formats of config.json,
log.csv and summary.json, which no other module reads or writes on its own.

  config.json   the run's full configuration: env, seed, preset, overrides (the "field=value"
                strings it was created or extended with), config (`TrainConfig.to_dict()`,
                every setting resolved) and, for a fork, forked_from (agents.fork)
  log.csv       one row per evaluation, `LOG_COLUMNS`; appended as training goes
  checkpoints/  the training state (agents.checkpoint's format)
  policy.npz    the latest actor, rewritten with every checkpoint (agents.policy's format)
  snapshots/    policies kept along the run (agents.policy.snapshot_path)
  summary.json  written once training has finished (agents.training.TrainingRun.finish)

Here too: how a new run's configuration is resolved and an existing one extended
(`resolve`), the convergence criterion read from a log (`convergence`), when training is
finished (`training_finished`) and when a run must hold a checkpoint (`expected_checkpoint`).

Nothing here imports JAX: the study's driver and status views read runs with this module.
"""

import csv
import dataclasses
import io
import json
import os

from agents import environments
from agents import files
from agents.checkpoint import CheckpointError
from agents.config import TrainConfig, apply_overrides
from agents.presets import get_preset

CONFIG_FILE = "config.json"
LOG_FILE = "log.csv"
SUMMARY_FILE = "summary.json"
POLICY_FILE = "policy.npz"
CHECKPOINT_DIR = "checkpoints"

# --------------------------------------------------------------------------- config.json

# Settings that may change when a finished run is extended (`--workdir W --set total_steps=N`).
EXTENDABLE = ("total_steps",)

# env_seed(seed, i) = seed * 10007 + offset + i must stay a uint32 for numpy's RandomState,
# including the evaluation environments' seed + 7919 (agents.loop): 400,000 leaves room.
SEED_RANGE = (0, 400_000)


def check_seed(seed):
    """`seed` as an int; ValueError stating the valid range otherwise."""
    lo, hi = SEED_RANGE
    if isinstance(seed, bool) or int(seed) != seed or not lo <= int(seed) <= hi:
        raise ValueError(f"seed must be an integer in [{lo}, {hi}], got {seed!r}")
    return int(seed)


def load_config(workdir):
    """config.json's content as saved (a dict, see the module docstring). OSError when it
    cannot be opened, ValueError (json.JSONDecodeError, UnicodeDecodeError) when it is not
    JSON."""
    with open(os.path.join(workdir, CONFIG_FILE)) as f:
        return json.load(f)


def read_config(workdir):
    """config.json's content, or None when the run has none or it cannot be read (for readers
    that can do without it; training itself refuses an unreadable one, see `resolve`)."""
    return files.read_json(os.path.join(workdir, CONFIG_FILE))


def read_train_config(workdir):
    """The TrainConfig that config.json records, or None when there is none or it cannot be
    read as one."""
    saved = read_config(workdir)
    try:
        return TrainConfig.from_dict(saved["config"])
    except (KeyError, TypeError, ValueError):
        return None


def write_config(workdir, content):
    """Writes `content` (the dict of the module docstring) as config.json, atomically."""
    files.write_json_atomic(os.path.join(workdir, CONFIG_FILE), content)


def resolve_run(workdir, env=None, seed=None, preset=None, overrides=()):
    """The run's (env, seed, preset, overrides, TrainConfig): new from the arguments, or read
    from `workdir/config.json` when resuming (arguments must then agree with it).

    Writes config.json for a new (or extended) run; training instead writes it only once the
    run has been built (see `resolve`).
    """
    run, pending = resolve(workdir, env, seed, preset, overrides)
    if pending is not None:
        os.makedirs(workdir, exist_ok=True)
        write_config(workdir, pending)
    return run


def resolve(workdir, env=None, seed=None, preset=None, overrides=()):
    """`resolve_run` without writing: -> (run tuple, the config.json content to write or None).

    Every argument is validated here, so a bad flag fails before anything is written.
    ValueError for arguments that clash with the saved run, or a new run without `env`;
    CheckpointError for a config.json that cannot be read.
    """
    path = os.path.join(workdir, CONFIG_FILE)
    if os.path.exists(path):
        try:
            saved = load_config(workdir)
            config = TrainConfig.from_dict(saved["config"])
            check_seed(saved["seed"])
        except (ValueError, KeyError, TypeError) as e:
            raise CheckpointError(f"{path} is unreadable or from an incompatible version: {e}")
        given = dict(env=env, seed=seed, preset=preset)
        clash = {k: (v, saved[k]) for k, v in given.items() if v is not None and v != saved[k]}
        if overrides and list(overrides) != saved["overrides"]:
            extended = extend(config, overrides)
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


def extend(config, overrides):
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


# ------------------------------------------------------------------------------- log.csv

# The learner's metrics of its latest update round (agents.loop.Trainer.metrics), logged with
# every row; empty before the first update.
METRIC_KEYS = (
    "critic_loss",
    "actor_loss",
    "temperature",
    "alpha_mean",
    "alpha_std",
    "policy_std",
    "q_mean",
)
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
"""log.csv's columns. step, updates, episodes: counters at the row (env steps over all
environments, gradient steps, finished training episodes); wall_s, cpu_s: s of training over
all resumes; train_*: the training episodes finished since the previous row; eval_*: greedy
episodes on random training targets, target_success on the fixed evaluation target (empty
before the first update, and target columns empty for environments without a fixed target);
converged: 0/1 (`convergence`); *_share: fractions of the loop's busy time."""


def read_log(workdir):
    """The rows of the run's log.csv (dicts of strings), [] if it does not exist; ValueError
    naming the file if it cannot be parsed. A last line without its newline (a kill
    mid-append) is dropped."""
    path = os.path.join(workdir, LOG_FILE)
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


def log_rows_until(workdir, step):
    """The rows of the run's log.csv up to and including env step `step` (see `read_log`)."""
    return [r for r in read_log(workdir) if int(float(r["step"])) <= step]


def write_log(workdir, rows):
    """Writes `rows` (dicts; missing columns empty) as the run's log.csv, atomically."""
    path = os.path.join(workdir, LOG_FILE)
    tmp = files.temp_path(path)
    with open(tmp, "x", newline="") as f:
        writer = csv.DictWriter(f, LOG_COLUMNS)
        writer.writeheader()
        writer.writerows({k: r.get(k, "") for k in LOG_COLUMNS} for r in rows)
        f.flush()
        os.fsync(f.fileno())
    files.replace_durably(tmp, path)


class CsvLog:
    """The log.csv of a run in training: opened at the step of the restored checkpoint
    (`resume_step`, env steps), whose later rows are dropped; `rows` holds what it contains."""

    def __init__(self, workdir, resume_step):
        self.path = os.path.join(workdir, LOG_FILE)
        self.rows = log_rows_until(workdir, resume_step)
        write_log(workdir, self.rows)

    def write(self, row):
        """Appends one row (a dict; missing columns empty) and fsyncs it."""
        row = {k: row.get(k, "") for k in LOG_COLUMNS}
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, LOG_COLUMNS).writerow(row)
            f.flush()
            os.fsync(f.fileno())  # a row on disk before the checkpoint that follows it
        self.rows.append(row)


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


def converged_row(workdir, rows=None):
    """The log row at which the run in `workdir` converged by its own criterion (`convergence`
    with its config.json's converge_success and converge_consecutive; the defaults where
    config.json lacks them or cannot be read), or None.

    rows: the run's log rows in step order, if already read (default: `read_log`).
    """
    saved = read_config(workdir)
    config = saved.get("config") if isinstance(saved, dict) else None
    config = config if isinstance(config, dict) else {}
    return convergence(
        read_log(workdir) if rows is None else rows,
        config.get("converge_success", 0.95),
        config.get("converge_consecutive", 2),
    )


# -------------------------------------------------------------------------- summary.json


def read_summary(workdir):
    """summary.json's content (a dict), or None when the run has none (training not finished)
    or it cannot be read (for readers that can do without it: training finishes again and
    rewrites it)."""
    summary = files.read_json(os.path.join(workdir, SUMMARY_FILE))
    return summary if isinstance(summary, dict) else None


def load_summary(workdir):
    """summary.json's content (a dict), None when there is none; CheckpointError when it
    exists but cannot be read (training must not finish over it unnoticed)."""
    path = os.path.join(workdir, SUMMARY_FILE)
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            summary = json.load(f)
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise CheckpointError(
            f"{path} is unreadable ({e}); delete it to let the run finish again from its checkpoint"
        ) from None
    return summary


def write_summary(workdir, summary):
    """Writes `summary` (a JSON-able dict, agents.training.TrainingRun.finish) atomically."""
    files.write_json_atomic(os.path.join(workdir, SUMMARY_FILE), summary)


def training_finished(summary, config):
    """Whether a run's summary.json content says its training is complete under `config` (a
    TrainConfig): the step budget reached, or stopped after convergence."""
    if not summary:
        return False
    return summary.get("steps", 0) >= config.total_steps or bool(summary.get("stopped_early"))


# --------------------------------------------------------------------------- checkpoints


def expected_checkpoint(workdir, config, summary):
    """Why this workdir must have a checkpoint (a reason string), or None if a fresh start
    loses nothing (a run killed before its first checkpoint).

    config: the run's TrainConfig; summary: summary.json's content or None.
    """
    if summary is not None:
        return f"{SUMMARY_FILE} exists"
    if os.path.exists(os.path.join(workdir, POLICY_FILE)):
        return f"{POLICY_FILE} (written with every checkpoint) exists"
    logged = [int(float(r["step"])) for r in read_log(workdir)]
    if logged and max(logged) >= config.checkpoint_every:
        return f"{LOG_FILE} reaches step {max(logged)}, past the first checkpoint"
    return None
