r"""The factorial study: cells x seeds, each trained then evaluated, and one report.

  python -m analysis.study --cells 'baseline_pos_id*' --seeds 1          # 4 cells, quick preset
  python -m analysis.study --cells 'hybrid_*' --seeds 3 --preset paper --backend ray \
      --ray_address auto --study_dir /shared/study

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
    "u_triphasic",
    "u_triphasic_pairs",
    "movement_time",
    "success_rate",
)
LEARNED_SUCCESS = 0.5
"""A job whose evaluation success rate is below this is reported as not having learned."""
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
    """Evaluation written and training finished (summary steps >= the config's total_steps)."""
    summary = _read_json(os.path.join(workdir, "summary.json"))
    config = _read_json(os.path.join(workdir, "config.json"))
    if (
        not summary
        or not config
        or not os.path.exists(os.path.join(workdir, "evaluation", "metrics.json"))
    ):
        return False
    try:
        return summary["steps"] >= config["config"]["total_steps"]
    except (KeyError, TypeError):  # unreadable: the job reruns and agents.train says why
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
    preset="quick",
    overrides=(),
    rollouts=1000,
    video=True,
    backend="local",
    concurrency=None,
    ray_address="",
    ray_num_cpus=1,
    retries=2,
    inject_failures: Optional[Mapping[str, int]] = None,
) -> dict:
    """Runs the selected (cell, seed) jobs not finished yet, then writes the report.

    Args:
      cells: list of names or comma-separated patterns (see select_cells); None = all 48.
      seeds: list of seeds.  preset, overrides: training (agents.train).  rollouts, video:
        evaluation.  backend: 'local' (concurrency processes, default cores // 2) or 'ray'
        (ray_address '' = a local instance; ray_num_cpus per task).  retries: extra attempts of
        a failed job.  inject_failures: test hook {cell pattern: attempts that fail}.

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
        concurrency = max(1, (os.cpu_count() or 2) // 2)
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
                job, outcome = runner.next_done()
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


def aggregate(results: Sequence[Mapping]) -> List[dict]:
    """One dict per cell for analysis.table: mean over seeds of each metric, '<metric>_std'
    (sample std, only with >= 2 values), n_seeds; v_bell averages its valid seeds
    ('v_bell_n_valid'), NaN (invalid) when none is valid."""
    by_cell: Dict[str, List[Mapping]] = {}
    for r in results:
        by_cell.setdefault(r["cell"], []).append(r)
    cells = []
    for cell in [c for c in arm_suite.ALL if c in by_cell]:
        rs = by_cell[cell]
        out = dict(arm_suite.parse_name(cell), cell=cell, n_seeds=len(rs))
        for m in AGG_METRICS:
            present = [r["metrics"][m] for r in rs if m in r["metrics"]]
            if not present:
                continue
            values = np.array([_float(v) for v in present])
            valid = values[np.isfinite(values)]
            out[m] = float(valid.mean()) if valid.size else float("nan")
            out[f"{m}_std"] = float(valid.std(ddof=1)) if valid.size >= 2 else None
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
    "final_eval_success",
    "learned",
    "steps",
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
        "final_eval_success",
        "steps",
        "updates",
        "train_wall_s",
        "eval_s",
        "job_s",
        "resumed_from_step",
    ):
        row[k] = r.get(k)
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
    """figures/fitts_<model>_<requirement>.png per group with >= 2 IDs; relative paths."""
    groups: Dict[tuple, List[tuple]] = {}
    for r in results:
        c = arm_suite.parse_name(r["cell"])
        mt = _float(r["metrics"].get("movement_time"))
        if math.isfinite(mt):
            groups.setdefault((c["model"], c["requirement"]), []).append(
                (c["index_of_difficulty"], mt)
            )
    paths = []
    for (model, req), pts in sorted(groups.items()):
        if len({p[0] for p in pts}) < 2:
            continue
        rel = os.path.join("figures", f"fitts_{model}_{req}.png")
        try:
            figures.plot_fitts(
                [p[0] for p in pts],
                [p[1] for p in pts],
                os.path.join(study_dir, rel),
                title=f"{model}, {req}",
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


def write_report(study_dir, results, failures) -> str:
    """report.md (+ report.csv, table.md, results.csv, figures/); returns report.md's path."""
    study_dir = os.path.abspath(study_dir)
    settings = _read_json(os.path.join(study_dir, STUDY_FILE)) or {}
    cells = aggregate(results)
    table_md = os.path.join(study_dir, "table.md")
    table.write_table(cells, table_md, os.path.join(study_dir, "report.csv"))
    write_results_csv(os.path.join(study_dir, "results.csv"), results, failures)
    fitts = _fitts_figures(study_dir, results)

    not_learned = [r for r in results if learned(r) is False]
    md = [
        "# Arm-reaching study report",
        "",
        f"Study directory `{study_dir}`; preset `{settings.get('preset')}`, overrides "
        f"`{settings.get('overrides')}`, {settings.get('rollouts')} evaluation rollouts per "
        f"agent. {len(results)} finished job(s) over {len(cells)} cell(s), {len(failures)} "
        f"failed in the latest run. Written {time.strftime('%Y-%m-%d %H:%M:%S')}.",
        "",
    ]
    if not_learned:
        md += [
            f"**Warning: {len(not_learned)} of {len(results)} agent(s) did not learn** "
            f"(evaluation success < {LEARNED_SUCCESS:.0%}): "
            + ", ".join(
                f"{r['cell']} seed {r['seed']} ({_num(success_of(r))})" for r in not_learned
            )
            + ". Their metrics describe an agent that does not reach the target.",
            "",
        ]
    md += [
        "## Table I: ours (paper)",
        "",
        "Mean over seeds (± sample std when there are several), the paper's value in "
        "brackets. Same table as CSV: `report.csv`; per cell and seed: `results.csv`.",
        "",
    ]
    with open(table_md, encoding="utf-8") as f:
        md += [f.read()]
    md += ["## The paper's findings, checked on our cells", ""]
    if not_learned:
        # An agent that never reaches the target has paths and profiles, but not of a reach.
        md += [
            "Judged on the agents that learned only (evaluation success >= "
            f"{LEARNED_SUCCESS:.0%}); left out: "
            + ", ".join(f"{r['cell']} seed {r['seed']}" for r in not_learned)
            + ".",
            "",
        ]
    learned_cells = aggregate([r for r in results if learned(r) is not False])
    for item in findings(learned_cells):
        md += [f"- **{item['status']}** {item['claim']}.  ", f"  {item['evidence']}."]
    md += [""]
    if fitts:
        md += ["## Movement time vs ID", ""] + [f"![{p}]({p})" for p in fitts] + [""]

    md += ["## Agents (per cell and seed)", ""]
    rows = []
    for r in results:
        m, s = r["metrics"], success_of(r)
        fig = " ".join(
            f"[{os.path.splitext(os.path.basename(f))[0]}]({r['cell']}/seed_{r['seed']}/{f})"
            for f in r.get("figures", [])
        )
        rows.append(
            [
                r["cell"],
                r["seed"],
                _num(m.get("p_line")),
                _num(m.get("v_bell")),
                f"{_num(m.get('u_triphasic'), 0)} ({_num(m.get('u_triphasic_pairs'), 0)})",
                _num(m.get("movement_time"), 3),
                _num(s),
                {True: "yes", False: "**NOT LEARNED**", None: "n/a"}[learned(r)],
                fig or "-",
                "; ".join(m.get("notes") or []) or "-",
            ]
        )
    md += [
        _md_table(
            (
                "cell",
                "seed",
                "p_line",
                "v_bell",
                "u_triphasic (pairs)",
                "MT (s)",
                "success",
                "learned",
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
        "preset", "quick", "training preset (agents/presets.py): paper, quick, tiny"
    )
    flags.DEFINE_multi_string("set", [], "training config override field=value (agents.train)")
    flags.DEFINE_integer("rollouts", 1000, "evaluation rollouts per agent")
    flags.DEFINE_string("study_dir", "runs/study", "directory of the study (jobs and report)")
    flags.DEFINE_enum("backend", "local", list(backends.BACKENDS), "where jobs run")
    flags.DEFINE_integer("concurrency", None, "local backend: jobs at once (default cores // 2)")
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
