"""Has each agent's movement stopped changing? And what do the agents do when they sample?

A study job keeps its policy snapshots at steps after convergence and evaluates them,
deterministic and sampled, into its `drift.csv` (analysis.drift). From those rows this module
reads, per job:

- **settling**: the deterministic readings at each drift point and the change between the
  last two; a reading has settled when that change is within `SETTLED` (p_line 0.03,
  v_bell 0.02, movement time 0.04 s, u_triphasic unchanged): what one snapshot differs
  from the next on a plateau. A trend over ID or a verdict
  made on agents whose readings still move would depend on where training stopped.
- **sampled-action results**: the job's result with its metrics replaced by the sampled
  evaluation at its last drift point (the policy it shipped when the study's stop is that
  point), so Table I can be read with the actions the policy actually samples: noise-free
  models give identical deterministic rollouts, and the paper's averaging over rollouts,
  its outlier rule and its movement-time variance need rollouts that vary.

Jobs are found as `<study_dir>/<cell>/seed_<s>/` (the layout a study directory and a results
folder share).
"""

import math
import os
from typing import Dict, List, Mapping, Optional, Sequence

from analysis.drift import read_drift

SETTLED = {"p_line": 0.03, "v_bell": 0.02, "movement_time": 0.04, "u_triphasic": 0.0}
"""The largest change between the last two drift points that still counts as settled
(p_line and v_bell: R^2 units; movement_time: s; u_triphasic: 0/1, so any flip moves).

The continuous bounds are the 90th percentile of the change between consecutive snapshots
0.8e6 steps apart on a plateau: protocol jobs trained from their stop (+1.6e6 steps after
convergence) to +3.2e6 (`docs/decisions.md`, Drift after convergence). Tighter bounds would
call half of those plateau steps moving (their medians are p_line 0.01, MT 0.02 s)."""

METRICS = ("p_line", "v_bell", "movement_time", "u_triphasic")


def _float(value) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return float("nan")
    return out


def job_rows(study_dir, result: Mapping, action: str) -> List[Dict]:
    """The job's drift rows of one action ('deterministic' or 'sampled'), by step."""
    workdir = os.path.join(study_dir, result["cell"], f"seed_{result['seed']}")
    rows = [r for r in read_drift(workdir) if r.get("action") == action]
    return sorted(rows, key=lambda r: int(float(r["step"])))


def settling(rows: Sequence[Mapping]) -> Optional[Dict]:
    """For one job's deterministic drift rows (sorted by step): {'points': offsets after
    convergence (steps), '<metric>': readings per point, 'change': {metric: last - previous},
    'moving': metrics whose change exceeds SETTLED}; None with fewer than two points.

    An invalid reading (NaN v_bell) that becomes valid, or the reverse, counts as moving;
    invalid at both points counts as settled."""
    if len(rows) < 2:
        return None
    out = {"points": [int(float(r["steps_after_convergence"] or 0)) for r in rows]}
    change, moving = {}, []
    for m in METRICS:
        values = [_float(r.get(m)) for r in rows]
        out[m] = values
        a, b = values[-2], values[-1]
        if math.isnan(a) and math.isnan(b):
            change[m] = 0.0
        elif math.isnan(a) or math.isnan(b):
            change[m] = float("nan")
            moving.append(m)
            continue
        else:
            change[m] = b - a
        if abs(change[m]) > SETTLED[m]:
            moving.append(m)
    out["change"], out["moving"] = change, moving
    return out


def drift_result(study_dir, result: Mapping, action: str, index: int = -1) -> Optional[Dict]:
    """A copy of `result` whose metrics are its `action` ('deterministic' or 'sampled')
    evaluation at drift point `index` (by step; -1: the last), or None when it has no such
    point. `metrics.evaluation.action` names the action, `metrics.policy_steps` the
    snapshot's step and `metrics.steps_after_convergence` its offset (steps)."""
    rows = job_rows(study_dir, result, action)
    if not -len(rows) <= index < len(rows):
        return None
    row = rows[index]
    metrics = dict(result.get("metrics") or {})
    for key in ("p_line", "v_bell", "u_triphasic", "movement_time", "movement_time_std"):
        metrics[key] = _float(row.get(key))
    metrics["success_rate"] = _float(row.get("success_rate"))
    metrics["u_triphasic_pairs"] = _float(row.get("u_triphasic_pairs"))
    metrics["u_triphasic_rollout_fraction"] = _float(row.get("u_triphasic_rollout_fraction"))
    metrics["policy_steps"] = int(float(row["step"]))
    metrics["steps_after_convergence"] = int(float(row.get("steps_after_convergence") or 0))
    metrics["evaluation"] = dict(metrics.get("evaluation") or {}, action=action)
    return dict(result, metrics=metrics)


def sampled_result(study_dir, result: Mapping) -> Optional[Dict]:
    """A copy of `result` whose metrics are its sampled evaluation at its last drift point,
    or None when it has none. `metrics.evaluation.action` says 'sampled'."""
    return drift_result(study_dir, result, "sampled")


def _fmt(values, digits):
    return " → ".join("-" if math.isnan(v) else f"{v:.{digits}f}" for v in values)


def settling_section(study_dir, results: Sequence[Mapping]) -> List[str]:
    """Markdown lines: each job's deterministic readings over its drift points, and whether
    they settled between the last two."""
    rows, unsettled, checked = [], [], 0
    for r in results:
        s = settling(job_rows(study_dir, r, "deterministic"))
        if s is None:
            continue
        checked += 1
        if s["moving"]:
            unsettled.append(f"{r['cell']} seed {r['seed']} ({', '.join(s['moving'])})")
        rows.append(
            "| "
            + " | ".join(
                [
                    r["cell"],
                    str(r["seed"]),
                    " / ".join(f"+{p / 1e6:g}M" for p in s["points"]),
                    _fmt(s["p_line"], 3),
                    _fmt(s["v_bell"], 3),
                    _fmt(s["movement_time"], 2),
                    _fmt(s["u_triphasic"], 0),
                    "settled" if not s["moving"] else "moving: " + ", ".join(s["moving"]),
                ]
            )
            + " |"
        )
    md = [
        "## Did the movement settle? (drift after convergence)",
        "",
        "Each job's snapshots evaluated deterministically at steps after its convergence "
        "(`drift.csv`); a reading has settled when it changed by at most "
        + ", ".join(f"{k} {v:g}" for k, v in SETTLED.items())
        + " (movement time in s; u_triphasic: no flip) between the last two points.",
        "",
    ]
    if not rows:
        return md + ["(no job has drift evaluations: run the study with `--drift`)", ""]
    md += [
        "| cell | seed | after convergence | p_line | v_bell | MT (s) | u_triphasic | verdict |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"{checked - len(unsettled)} of {checked} job(s) settled"
        + (f"; still moving: {'; '.join(unsettled)}." if unsettled else "."),
        "",
    ]
    return md
