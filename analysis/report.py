"""The study's report: per-cell aggregates over seeds, results.csv, the Fitts figures and
report.md (with Table I, the seed spread, the paper's claims judged with their uncertainty,
Table I's rankings and each agent's budget).

Input: the finished jobs' result dicts (study.jobs.load_result: the training summary's fields,
`metrics` = the evaluation's metrics.json).  Nothing here schedules or runs anything.
"""

import csv
import math
import os
from typing import Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np
from scipy import stats

import arm_suite
from analysis import settling, figures, study_figures, table
from analysis.evaluate import NUMERIC_KEYS

# The numeric metrics of one agent (analysis.evaluate), averaged over seeds. An agent's own
# movement_time_std and reach_time_std are left out: "<metric>_std" here names the spread over
# seeds, and the seed spread of movement_time / reach_time would otherwise overwrite them.
AGG_METRICS = tuple(k for k in NUMERIC_KEYS if k not in ("movement_time_std", "reach_time_std"))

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
    "cpu_kind",
    "resumes",
    "resumes_exact",
)
"""summary.json fields (agents.workdir) every result carries (study.jobs.load_result): the
agent's budget and convergence, and how often its training was resumed from a checkpoint and
whether every resume was exact (the same run as an uninterrupted one)."""


def as_float(value):
    """Metric value -> float; None (an invalid value written as null) -> NaN."""
    try:
        return float("nan") if value is None else float(value)
    except (TypeError, ValueError):
        return float("nan")


def fmt_num(value, digits=2):
    if value is None:
        return "n/a"
    v = as_float(value)
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def success_of(result) -> Optional[float]:
    """Evaluation success rate (fixed target), else the last training evaluation's."""
    for value in (result["metrics"].get("success_rate"), result.get("final_eval_success")):
        if value is not None and math.isfinite(as_float(value)):
            return as_float(value)
    return None


def learned(result) -> Optional[bool]:
    s = success_of(result)
    return None if s is None else s >= LEARNED_SUCCESS


def converged(result) -> Optional[bool]:
    """The training's convergence flag (summary.json); None for runs that predate it."""
    value = result.get("converged")
    return None if value is None else bool(value)


def counts(result) -> bool:
    """Whether an agent enters Table I and the claims: it learned (evaluation success >=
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
            values = np.array([as_float(v) for v in present])
            valid = values[np.isfinite(values)]
            out[m] = float(valid.mean()) if valid.size else float("nan")
            out[f"{m}_std"] = float(valid.std(ddof=1)) if valid.size >= 2 else None
            # Half-width of the t-based 95 % interval of the cell mean over its seeds.
            out[f"{m}_ci"] = (
                float(stats.t.ppf(0.975, valid.size - 1) * out[f"{m}_std"] / np.sqrt(valid.size))
                if valid.size >= 2
                else None
            )
            out[f"{m}_min"] = float(valid.min()) if valid.size else float("nan")
            out[f"{m}_max"] = float(valid.max()) if valid.size else float("nan")
            if m == "v_bell":
                out["v_bell_n_valid"] = int(valid.size)
        cells.append(out)
    return cells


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
    "cpu_kind",
    "updates",
    "train_wall_s",
    "eval_s",
    "job_s",
    "resumed_from_step",
    "resumes",
    "resumes_exact",
    "attempts",
    "figures",
    "error",
)


CPU_KIND_UNRECORDED = "CPU kind not recorded"
"""The cost group of jobs whose summary.json predates its cpu_kind field."""


def cost_by_cpu_kind(results):
    """{cpu kind: [training CPU-s of each job]} over `results` (study.jobs.load_result dicts)
    with a finite cpu_s, in first-seen order; jobs without a cpu_kind go under
    CPU_KIND_UNRECORDED. A cost is only comparable within one CPU kind (agents.machine)."""
    groups = {}
    for r in results:
        cpu_s = as_float(r.get("cpu_s"))
        if math.isfinite(cpu_s):
            groups.setdefault(r.get("cpu_kind") or CPU_KIND_UNRECORDED, []).append(cpu_s)
    return groups


def cost_paragraphs(results, cells=None, seeds=3):
    """Markdown lines: the measured training cost, one paragraph per CPU kind, each with its
    extrapolation to the full study (`cells` x `seeds` jobs; arm_suite.ALL by default) on 2
    cores, 16 cores and a Ray cluster with a core per job."""
    n_jobs = len(arm_suite.ALL if cells is None else cells) * seeds
    groups = cost_by_cpu_kind(results)
    if not groups:
        return []
    total = sum(sum(v) for v in groups.values())
    n = sum(len(v) for v in groups.values())
    md = [
        f"Measured: {total / 3600:.1f} core-hours of training for {n} job(s). CPU time per "
        "step differs severalfold between CPU kinds, so the cost and its extrapolation are "
        "given per kind (the `cpu_kind` of each job's summary.json):",
        "",
    ]
    for kind, values in groups.items():
        per_job = float(np.mean(values)) / 3600
        full = per_job * n_jobs
        md += [
            f"- {kind}: {len(values)} job(s), {sum(values) / 3600:.1f} core-hours, "
            f"{per_job * 60:.1f} CPU-min per job (range {min(values) / 60:.1f}-"
            f"{max(values) / 60:.1f}). At that mean the full study ({n_jobs} jobs) is "
            f"{full:.0f} core-hours: {full / 2:.0f} h on 2 cores, {full / 16:.1f} h on 16 "
            f"cores, and on a Ray cluster with a core per job about the slowest job "
            f"({max(values) / 3600:.1f} h here)."
        ]
    md += [
        "",
        "These are extrapolations from the jobs finished so far: a partial study over-weights "
        "the cells it holds (harder cells train longer).",
        "",
    ]
    return md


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


def _fitts_figures(study_dir, results, log) -> List[str]:
    """figures/fitts_<model>_<requirement>.png (MT against ID, one point per agent, the per-ID
    means, the Fitts line and R_F) per model x requirement with >= table.MIN_IDS_FOR_RF IDs
    whose agents count (`counts`); paths relative to the study directory."""
    groups: Dict[tuple, List[tuple]] = {}
    for r in results:
        if not counts(r):
            continue
        c = arm_suite.parse_name(r["cell"])
        mt = as_float(r["metrics"].get("movement_time"))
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
            log(f"warning: Fitts figure for {model} {req} failed: {e}")
    return paths


def _md_table(header, rows):
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _spread(c, metric, digits=2):
    """'mean±std [min, max] CI ±h' over a cell's counted seeds (h: the half-width of the
    t-based 95 % interval of the mean); '-' when undefined."""
    mean = c.get(metric)
    if mean is None:
        return "n/a"
    text = fmt_num(mean, digits)
    if c.get(f"{metric}_std") is not None:
        text += f"±{fmt_num(c[f'{metric}_std'], digits)}"
        text += f" [{fmt_num(c.get(f'{metric}_min'), digits)}, {fmt_num(c.get(f'{metric}_max'), digits)}]"
        if c.get(f"{metric}_ci") is not None:
            text += f" CI ±{fmt_num(c[f'{metric}_ci'], digits)}"
    return text


def third_phases(metrics: Mapping) -> str:
    """' [E 6 %]': the third phase of each triphasic pair as a share (%) of the movement
    (metrics.json's u_triphasic_third_phase); '' when no pair has one."""
    phases = metrics.get("u_triphasic_third_phase") or {}
    parts = [
        f"{pair} {100 * float(share):.0f} %"
        for pair, share in phases.items()
        if share is not None and math.isfinite(float(share))
    ]
    return f" [{', '.join(parts)}]" if parts else ""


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


def claims_section(results: Sequence[Mapping]) -> List[str]:
    """Markdown lines: every claim of the paper (analysis.claims) judged on `results` (the
    agents that count) beside its verdict on the paper's own Table I, then Table I's rankings
    compared, then the paper's tolerance rule applied to our pos agents."""
    from analysis import claims as claims_lib

    ours = claims_lib.judge_all(claims_lib.from_results(results))
    theirs = {v.claim.id: v for v in claims_lib.judge_all(claims_lib.from_paper_table())}
    tally = {}
    for v in ours:
        tally[v.status] = tally.get(v.status, 0) + 1
    md = [
        "Each claim as the paper states it, our reading of it, and its verdict on our agents: "
        "*holds* / *fails* when it holds in >= 95 % / <= 5 % of replicate studies drawn from "
        "the seed spread of each cell (support: that fraction), *undecided* otherwise, *not "
        "run* without the cells it needs; counting claims (whether such agents exist) are "
        "judged on the agents' own readings. Beside it, the verdict of the same reading on "
        "the paper's own Table I. " + ", ".join(f"{n} {k}" for k, n in sorted(tally.items())) + ".",
        "",
    ]
    for v in ours:
        paper_v = theirs[v.claim.id]
        behind = f"{v.cells} cells, {v.seeds} agents" if v.status != "not run" else ""
        support = "" if v.support is None else f", support {v.support:.2f}"
        md += [
            f"- **{v.claim.id} {v.status}**"
            + (f" ({behind}{support})" if behind else "")
            + f' - *"{v.claim.quote}"*  ',
            f"  Reading: {v.claim.reading}. Evidence: {v.evidence}."
            + (f" Would need {v.seeds_needed} seeds per cell." if v.seeds_needed else "")
            + f" On the paper's Table I: **{paper_v.status}**"
            + (f" ({paper_v.evidence})." if paper_v.status == "fails" else "."),
        ]
    md += ["", "### Table I's rankings, ours beside the paper's", ""]
    ranks = claims_lib.compare_rankings(
        claims_lib.rankings(claims_lib.from_results(results)),
        claims_lib.rankings(claims_lib.from_paper_table()),
    )
    for kind, title in (
        ("best_requirement", "best requirement per metric, model and ID (the paper's green)"),
        ("best_id", "best ID per metric, model and requirement (the paper's bold)"),
    ):
        agree, compared, differ = ranks[kind]
        md.append(
            f"- {title}: ours agree with the paper's in {agree} of {compared} comparable "
            "rankings (ties count as agreement when they share an option)"
            + (": differ in " + "; ".join(differ) if differ else "")
            + "."
        )
    tol = claims_lib.tolerances(results)
    md += ["", "### The velocity and acceleration tolerances, re-derived", ""]
    if tol is None:
        md.append(
            "The paper sets v_tol and a_tol to 10 % of the largest hand speed and acceleration "
            "of the pos agents; no pos agent with peak readings has been evaluated yet."
        )
    else:
        md.append(
            f"The paper sets them to 10 % of the largest values its pos agents reach. Ours "
            f"({tol['agents']} pos agents): peak hand speed {tol['peak_speed']:.2f} m/s, peak "
            f"acceleration {tol['peak_acceleration']:.1f} m/s^2, so 10 % is "
            f"{tol['v_tol']:.2f} m/s and {tol['a_tol']:.1f} m/s^2, against the "
            f"{arm_suite.VELOCITY_TOLERANCE} m/s and {arm_suite.ACCELERATION_TOLERANCE} m/s^2 "
            "the tasks use."
        )
    return md + [""]


def _changed_verdicts(results, other, label, other_label) -> List[str]:
    """The claims whose verdict on `other` (the same jobs read another way: another action,
    another drift point) differs from theirs on the matching jobs of `results`, each as
    'ID (<status> <label>, <status> <other_label>)'."""
    from analysis import claims as claims_lib

    kept = {(r["cell"], r["seed"]) for r in other}
    same_jobs = [r for r in results if (r["cell"], r["seed"]) in kept]
    ours = {v.claim.id: v for v in claims_lib.judge_all(claims_lib.from_results(same_jobs))}
    return [
        f"{v.claim.id} ({ours[v.claim.id].status} {label}, {v.status} {other_label})"
        for v in claims_lib.judge_all(claims_lib.from_results(other))
        if v.status != ours[v.claim.id].status
    ]


def sampled_section(study_dir, results: Sequence[Mapping]) -> List[str]:
    """Markdown lines: Table I read with sampled actions (each job's sampled evaluation at its
    last drift point, analysis.settling) and the claims whose verdict changes with the
    evaluation action; [] when no job has a sampled evaluation."""
    sampled = [x for x in (settling.sampled_result(study_dir, r) for r in results) if x]
    if not sampled:
        return []
    cells = aggregate(sampled)
    changed = _changed_verdicts(results, sampled, "deterministic", "sampled")
    within = {}  # an agent's own movement-time spread over its rollouts, per cell
    for r in sampled:
        within.setdefault(r["cell"], []).append(as_float(r["metrics"].get("movement_time_std")))
    rows = [
        [
            c["cell"],
            str(c["n_seeds"]),
            _spread(c, "p_line"),
            _spread(c, "v_bell"),
            _spread(c, "u_triphasic"),
            _spread(c, "movement_time", 3),
            fmt_num(float(np.nanmean(within[c["cell"]])), 3)
            if np.isfinite(within[c["cell"]]).any()
            else "-",
            _spread(c, "success_rate"),
        ]
        for c in cells
    ]
    return [
        "## Table I with sampled actions",
        "",
        f"The same {len(sampled)} agent(s) evaluated with actions sampled from the policy "
        "(each job's sampled drift evaluation at its last drift point, `drift.csv`): the "
        "deterministic action gives identical rollouts for the noise-free models, while the "
        "paper's averaging over rollouts, its outlier rule and its movement-time variance "
        "need rollouts that vary. MT std: the spread of movement time over one agent's "
        "rollouts (mean over the cell's agents).",
        "",
        _md_table(
            ("cell", "seeds", "p_line", "v_bell", "u_triphasic", "MT (s)", "MT std (s)", "success"),
            rows,
        ),
        "",
        table.to_compact_markdown(cells),
        "Claims judged on the same agents whose verdict depends on the evaluation action: "
        + ("; ".join(changed) if changed else "none")
        + ".",
        "",
    ]


def reach_time_section(results: Sequence[Mapping]) -> List[str]:
    """Markdown lines: Fitts's law read on the time the hand takes to reach the target
    (each agent's `reach_time`, when its hand last enters the tolerance disc) beside its
    movement time, per model and requirement, and the claims whose verdict changes when
    movement time is read so; [] when no job has a reach time.

    A pos_vel or pos_vel_acc movement ends when the hand has also stopped inside the disc
    (|v| and |a| under their tolerances), and how long stopping takes depends on how fast the
    hand enters a wide disc: the two times can follow ID differently."""
    reached = [r for r in results if math.isfinite(as_float(r["metrics"].get("reach_time")))]
    if not reached:
        return []
    as_reach = [
        dict(r, metrics=dict(r["metrics"], movement_time=r["metrics"]["reach_time"]))
        for r in reached
    ]
    by_mt, by_reach = aggregate(reached), aggregate(as_reach)
    rf_mt, rf_reach = table.r_f_values(by_mt), table.r_f_values(by_reach)

    def per_id(cells, model, requirement):
        values = {
            c["index_of_difficulty"]: c["movement_time"]
            for c in cells
            if c["model"] == model and c["requirement"] == requirement
        }
        return " / ".join(fmt_num(values[i]) if i in values else "." for i in table.IDS)

    rows = []
    for model in table.MODELS:
        for requirement in table.REQUIREMENTS:
            if not any(c["model"] == model and c["requirement"] == requirement for c in by_mt):
                continue
            rows.append(
                [
                    model,
                    requirement,
                    per_id(by_mt, model, requirement),
                    per_id(by_reach, model, requirement),
                    fmt_num(rf_mt.get((model, requirement)), 3),
                    fmt_num(rf_reach.get((model, requirement)), 3),
                ]
            )
    changed = _changed_verdicts(results, as_reach, "on movement time", "on reach time")
    return [
        "## Fitts's law on the time to reach the target",
        "",
        f"Movement time (MT) ends when the task's whole requirement holds; reach time when the "
        "hand last enters the target's tolerance disc, so MT minus reach time is spent "
        "stopping inside it (pos_vel: |v| <= "
        f"{arm_suite.VELOCITY_TOLERANCE:g} m/s; pos_vel_acc: also |a| <= "
        f"{arm_suite.ACCELERATION_TOLERANCE:g} m/s^2), which Fitts's law says nothing "
        f"about. Mean over each cell's seeds at ID {', '.join(str(i) for i in table.IDS)} "
        f"('.' = not run), {len(reached)} agent(s); R_F as in Table I.",
        "",
        _md_table(
            ("model", "requirement", "MT (s)", "reach time (s)", "R_F on MT", "R_F on reach"),
            rows,
        ),
        "",
        "Claims judged on the same agents whose verdict changes when reach time stands for "
        "movement time: " + ("; ".join(changed) if changed else "none") + ".",
        "",
    ]


def earlier_stop_section(study_dir, results: Sequence[Mapping]) -> List[str]:
    """Markdown lines: the claims judged on each job read at its second-to-last drift point
    (deterministic), beside the verdicts at the stop; [] when no job has two drift points.

    Jobs stop at a fixed distance past their own convergence, so the harder cells train
    longer; a verdict that holds at both points does not depend on where training stopped."""
    earlier = [
        x for x in (settling.drift_result(study_dir, r, "deterministic", -2) for r in results) if x
    ]
    if not earlier:
        return []
    offsets = sorted({r["metrics"]["steps_after_convergence"] for r in earlier})
    changed = _changed_verdicts(results, earlier, "at the stop", "earlier")
    return [
        "Claims judged on the same "
        f"{len(earlier)} agent(s) read at their previous drift point ("
        + ", ".join(f"+{o / 1e6:g}M" for o in offsets)
        + " after convergence) instead of at the stop, whose verdict changes: "
        + ("; ".join(changed) if changed else "none")
        + ".",
        "",
    ]


def write_report(
    study_dir,
    results,
    failures,
    log: Callable[[str], None] = print,
    settings: Optional[Mapping] = None,
) -> str:
    """report.md (+ report.csv, table.md, results.csv, figures/) in `study_dir`; returns
    report.md's path. `log` gets the warnings of figures that could not be drawn; `settings`
    are the study's (preset, overrides, rollouts: named in the report's first paragraph, None
    where not given)."""
    study_dir = os.path.abspath(study_dir)
    settings = settings or {}
    cells = aggregate(results)
    table_md = os.path.join(study_dir, "table.md")
    table.write_table(cells, table_md, os.path.join(study_dir, "report.csv"))
    write_results_csv(os.path.join(study_dir, "results.csv"), results, failures)
    fitts = _fitts_figures(study_dir, results, log)

    left_out = [r for r in results if not counts(r)]
    presets = sorted({str(r.get("preset")) for r in results if r.get("preset")})
    # Runs evaluated before the setting existed acted with the Gaussian mean.
    actions = sorted(
        {
            str((r["metrics"].get("evaluation") or {}).get("greedy_action") or "mean")
            for r in results
        }
    )
    md = [
        "# Arm-reaching study report",
        "",
        f"Study directory `{os.path.basename(study_dir)}`; preset `{settings.get('preset')}`, overrides "
        f"`{settings.get('overrides')}`, {settings.get('rollouts')} evaluation rollouts per "
        f"agent. {len(results)} finished job(s) over {len(cells)} cell(s), {len(failures)} "
        f"failed in the latest run."
        + (f" Agents trained with preset(s) {', '.join(presets)}." if presets else "")
        + (
            " Only the `paper` preset is the paper's learner; the others depart from it"
            " (hindsight relabelling, smaller networks, fewer updates per step: the"
            " project's BUILD_NOTES.md lists each departure and what it was measured to do"
            " to the movement)."
            if any(p != "paper" for p in presets)
            else ""
        )
        + (
            f" Evaluation rollouts act with the deterministic action(s) {', '.join(actions)}"
            " (mean: the Gaussian mean; executed_mean: the mean of the executed, clipped"
            " action)."
            if results
            else ""
        ),
        "",
    ]
    if left_out:
        md += [
            f"**Warning: {len(left_out)} of {len(results)} agent(s) did not converge or did "
            f"not learn** (training not converged, or evaluation success < "
            f"{LEARNED_SUCCESS:.0%}): "
            + ", ".join(
                f"{r['cell']} seed {r['seed']} (success {fmt_num(success_of(r))}"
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
        "Mean ± sample std [min, max] and the t-based 95 % interval of the mean (CI ± its "
        "half-width) over the seeds that count (over all seeds for a cell "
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
        "## The paper's claims, checked on our agents",
        "",
    ]
    counted = [r for r in results if counts(r)]
    if left_out:
        # An agent that never reaches the target has paths and profiles, but not of a reach.
        md += [
            "Judged on the agents that converged and learned only (evaluation success >= "
            f"{LEARNED_SUCCESS:.0%}); left out: "
            + ", ".join(f"{r['cell']} seed {r['seed']}" for r in left_out)
            + ".",
            "",
        ]
    md += claims_section(counted)
    md += sampled_section(study_dir, counted)
    md += reach_time_section(counted)
    md += settling.settling_section(study_dir, results)
    md += earlier_stop_section(study_dir, counted)
    composites = study_figures.draw_all(study_dir, counted, log=log)
    if composites:
        md += [
            "## The paper's figures, from our agents",
            "",
            "Drawn from the agents that count; a panel without agents says what is missing.",
            "",
        ]
        for rel, caption in composites:
            md += [f"**{caption}**", "", f"![{caption}]({rel})", ""]
    if fitts:
        md += ["## Movement time vs ID, per model and requirement", ""]
        md += [f"![{p}]({p})" for p in fitts] + [""]

    md += [
        "## Agents (per cell and seed)",
        "",
        "Training: preset, steps trained / budget, step at convergence. Success: evaluation "
        "rollouts reaching the fixed target; target: the training's last greedy success on "
        "it. u_triphasic: score (triphasic pairs) and each pair's phase sequence S / B / E; "
        "in brackets, each triphasic pair's third phase as a share of the movement (a closing "
        "rise of a few per cent is read as a phase like a burst of a third of it).",
        "",
    ]
    rows = []
    for r in results:
        m, s = r["metrics"], success_of(r)
        fig = " ".join(
            f"[{os.path.splitext(os.path.basename(f))[0]}]({r['cell']}/seed_{r['seed']}/{f})"
            for f in r.get("figures", [])
            # A results folder ships no figures: link only what this directory holds.
            if os.path.exists(os.path.join(study_dir, r["cell"], f"seed_{r['seed']}", f))
        )
        sequence = m.get("u_triphasic_sequence") or {}
        rows.append(
            [
                r["cell"],
                r["seed"],
                _budget(r),
                fmt_num(m.get("p_line")),
                fmt_num(m.get("v_bell")),
                fmt_num(m.get("v_bell_margin"), 3),
                f"{fmt_num(m.get('u_triphasic'), 0)} ({fmt_num(m.get('u_triphasic_pairs'), 0)}) "
                + " / ".join(sequence.get(k, "?") for k in ("S", "B", "E"))
                + third_phases(m),
                fmt_num(m.get("movement_time"), 3),
                fmt_num(s),
                fmt_num(r.get("final_target_success")),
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
        "Summed over seeds: training CPU time (the training process's, over all resumes; "
        "summary.json), training wall-clock, environment steps, gradient updates, the median "
        "step of convergence, evaluation wall-clock, and job wall-clock (the last job process "
        "from its first import: setup, JAX compilation, training and evaluation; n/a for "
        "jobs run outside the study).",
        "",
    ]
    keys = ("cpu_s", "train_wall_s", "steps", "updates", "eval_s", "job_s")
    rows, totals = [], np.zeros(len(keys))
    for c in cells:
        rs = [r for r in results if r["cell"] == c["cell"]]
        vals = [sum(as_float(r.get(k)) for r in rs) for k in keys]
        totals += np.nan_to_num(vals)
        steps = [r["converged_step"] for r in rs if r.get("converged_step") is not None]
        row = [c["cell"], len(rs), fmt_num(vals[0] / 60, 1)] + [fmt_num(v, 0) for v in vals[1:4]]
        row += [f"{int(np.median(steps)):,}" if steps else "-"]
        rows.append(row + [fmt_num(v, 0) for v in vals[4:]])
    if rows:
        rows.append(
            ["**total**", len(results), fmt_num(totals[0] / 60, 1)]
            + [fmt_num(v, 0) for v in totals[1:4]]
            + [""]
            + [fmt_num(v, 0) for v in totals[4:]]
        )
    header = ("cell", "seeds", "training CPU-min", "training s", "env steps", "updates")
    header += ("converged at (median)", "evaluation s", "job s")
    md += [_md_table(header, rows) if rows else "(none finished)", ""]
    md += cost_paragraphs(results)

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
