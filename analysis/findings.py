"""The paper's qualitative findings, checked on the study's per-cell aggregates
(analysis.report.aggregate of the agents that count)."""

import math
from typing import Dict, List, Mapping, Sequence

import numpy as np

from analysis import paper, table
from analysis.report import as_float, fmt_num


def _valid(value):
    return value is not None and math.isfinite(as_float(value))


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
                    f"{c['cell']} ({fmt_num(c['v_bell'])}, {c['v_bell_n_valid']}/{c['n_seeds']} seeds)"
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
            f"{model} {req}: Spearman {fmt_num(rho)}, Pearson {fmt_num(r)} over IDs {[p[0] for p in pts]}"
        )
    add(
        "(c) v_bell grows with ID (positive Spearman and Pearson of v_bell vs ID)",
        "NOT RUN" if not parts else ("PASS" if ok else "FAIL"),
        "; ".join(parts)
        or f"no model x requirement has a valid v_bell at >= {table.MIN_IDS_FOR_RF} IDs",
    )

    r_fs = table.r_f_values(cells)
    add(
        "(d) movement time follows Fitts's law (R_F > 0.9)",
        "NOT RUN"
        if not r_fs
        else ("PASS" if all(_valid(v) and v > 0.9 for v in r_fs.values()) else "FAIL"),
        "; ".join(
            f"{m} {q}: R_F {fmt_num(v, 3)} (paper {fmt_num(paper.paper_value('R_F', q, m), 3)})"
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
            + (f", min {fmt_num(min(as_float(c['p_line']) for c in lines))}" if lines else "")
            + (
                "; below: " + ", ".join(f"{c['cell']} ({fmt_num(c['p_line'])})" for c in low)
                if low
                else ""
            )
        ),
    )
    return out
