"""The paper's claims (its Results and Discussion), each coded as the paper states it and
judged on the study's agents with their seed uncertainty.

Input: `Samples`, the per-seed values of each cell (`from_results`: the agents that count,
`analysis.report.counts`) or the paper's own Table I (`from_paper_table`, one exact value per
cell).  Each `Claim` is a predicate over cell means; `judge` evaluates it on the point values
and on replicate cell means drawn from the seed spread:

- a continuous metric's cell mean ~ Normal(mean, sd / sqrt(n)), sd the cell's sample SD over
  its n seeds, or, for a cell of one seed, the metric's SD pooled over the cells with two or
  more (no such cell: the spread is unknown and the claim undecided);
- a 0/1 reading (u_triphasic, a pair triphasic, v_bell valid) of k in n seeds ~
  Beta(k + 1/2, n - k + 1/2) (Jeffreys).

Verdict: *holds* when the claim holds in >= 95 % of the replicates, *fails* when in <= 5 %,
*undecided* otherwise (with about how many seeds per cell would decide it at the measured
spread), *not run* when the cells it needs are missing.  The paper's table has no spread:
`judge(..., exact=True)` gives holds or fails from the values alone.

Readings the paper leaves open, chosen here: "majority of IDs" is at least 3 of the 4;
"best" admits ties within `TIE` (half the last digit of Table I); an "increasing trend" over
ID is a positive pooled slope with each model x requirement's own mean removed; a cell is
triphasic when most of its seeds are.
"""

import contextlib
import dataclasses
import math
import warnings
import zlib
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from analysis import paper

MODELS, REQUIREMENTS, IDS = paper.MODELS, paper.REQUIREMENTS, paper.IDS
TIE = 0.005
"""Values within this of the best count as best (Table I gives two decimals)."""
MAJORITY = 3
"""'The majority of difficulty indices': at least this many of the four."""
GOOD = dict(p_line=0.9, v_bell=0.75, R_F=0.9)
"""'Good or excellent' values (D1, D7), our reading: p_line >= 0.9 (the paper calls its
lowest, 0.91, roughly straight), v_bell >= 0.75, R_F >= 0.9 (its own bar in F4)."""
COMPARABLE = dict(p_line=0.03, u_triphasic=0.25, R_F=0.03)
"""'Comparable' (D5): mean absolute pos_vel - pos_vel_acc differences at most these."""
SMALL_RANGE = 0.1
"""'Do not show large differences' (D7): range over the combinations at most this."""
HOLDS, FAILS = 0.95, 0.05
REPLICATES = 1000
SEED_GRID = (3, 4, 5, 6, 8, 10, 15, 20, 30, 50, 100)
"""Seeds per cell tried when estimating how many would decide an undecided claim."""

SAME_MOVEMENT_S = 1e-9
"""A per-rollout movement-time SD (s) below this is read as no spread measured: the rollouts
were one movement repeated; movement times are multiples of the 0.01 s control step."""

BINARY = ("u_triphasic", "tri_S", "tri_B", "tri_E", "v_bell_valid")
CONTINUOUS = (
    "p_line",
    "v_bell",
    "movement_time",
    "movement_time_std",
    "v_bell_misfit_left",
    "v_bell_misfit_right",
    "v_skewness",
    "third_E",
)
PAIR_KEY = {"S": "tri_S", "B": "tri_B", "E": "tri_E"}

Key = Tuple[str, str, int]  # (model, requirement, ID)


class NotRun(Exception):
    """A claim's cells are missing (the message says which)."""


@dataclasses.dataclass
class Samples:
    """Per-seed values: cells[(model, requirement, ID)][metric] -> (n,) array of the seeds
    where the value is defined; n_seeds per cell; r_f given per (model, requirement) where the
    source states it (the paper's table) instead of movement times."""

    cells: Dict[Key, Dict[str, np.ndarray]]
    n_seeds: Dict[Key, int]
    r_f: Dict[Tuple[str, str], float] = dataclasses.field(default_factory=dict)
    exact: bool = False

    def pooled_sd(self, metric) -> Optional[float]:
        parts = [v for v in (c.get(metric) for c in self.cells.values()) if v is not None]
        dof = sum(len(v) - 1 for v in parts if len(v) >= 2)
        if dof == 0:
            return None
        return math.sqrt(sum(((v - v.mean()) ** 2).sum() for v in parts if len(v) >= 2) / dof)


def _metric_values(metrics: Mapping) -> Dict[str, float]:
    def num(key):
        value = metrics.get(key)
        try:
            value = float(value)
        except (TypeError, ValueError):
            return float("nan")
        return value

    out = {k: num(k) for k in CONTINUOUS if k in metrics}
    if out.get("movement_time_std", math.inf) < SAME_MOVEMENT_S:
        # Every kept rollout was the same movement (deterministic actions, no execution
        # noise, one start and target): no spread was measured, and a float-rounding residue
        # (~1e-16 s) must not decide a comparison of spreads.
        out["movement_time_std"] = float("nan")
    out["u_triphasic"] = num("u_triphasic")
    v_bell = num("v_bell")
    out["v_bell_valid"] = float(math.isfinite(v_bell)) if "v_bell" in metrics else float("nan")
    pairs = metrics.get("u_triphasic_per_pair") or {}
    for pair, key in PAIR_KEY.items():
        if pair in pairs:
            out[key] = float(bool(pairs[pair]))
    third = (metrics.get("u_triphasic_third_phase") or {}).get("E")
    out["third_E"] = float("nan") if third is None else float(third)
    return out


def from_results(results: Sequence[Mapping]) -> Samples:
    """Samples of finished jobs' result dicts (study.jobs.load_result), one per seed; the
    caller passes the agents that count."""
    import arm_suite

    per: Dict[Key, Dict[str, List[float]]] = {}
    n: Dict[Key, int] = {}
    for r in results:
        c = arm_suite.parse_name(r["cell"])
        key = (c["model"], c["requirement"], int(c["index_of_difficulty"]))
        n[key] = n.get(key, 0) + 1
        cell = per.setdefault(key, {})
        for metric, value in _metric_values(r.get("metrics") or {}).items():
            values = cell.setdefault(metric, [])  # a metric undefined in every seed: empty
            if math.isfinite(value):
                values.append(value)
    cells = {k: {m: np.asarray(v, float) for m, v in ms.items()} for k, ms in per.items()}
    return Samples(cells, n)


def from_paper_table() -> Samples:
    """The paper's Table I as exact samples (one value per cell; R_F as the table gives it)."""
    cells: Dict[Key, Dict[str, np.ndarray]] = {}
    n: Dict[Key, int] = {}
    for model in MODELS:
        for req in REQUIREMENTS:
            for i in IDS:
                values = {}
                p_line = paper.paper_value("p_line", req, model, i)
                values["p_line"] = np.array([p_line], float)
                v_bell = paper.paper_value("v_bell", req, model, i)
                values["v_bell"] = np.array([] if v_bell is None else [v_bell], float)
                values["v_bell_valid"] = np.array([float(v_bell is not None)])
                values["u_triphasic"] = np.array([paper.paper_value("u_triphasic", req, model, i)])
                cells[(model, req, i)], n[(model, req, i)] = values, 1
    r_f = {(m, q): paper.paper_value("R_F", q, m) for m in MODELS for q in REQUIREMENTS}
    return Samples(cells, n, r_f, exact=True)


class View:
    """Cell means as (R,) arrays: the point values (R = 1) or R replicates."""

    def __init__(self, means: Dict[Key, Dict[str, np.ndarray]], r_f_given, size):
        self._means, self._r_f_given, self.size = means, r_f_given, size
        self.read = set()  # the cells whose values a claim's check has read: its evidence

    def has(self, metric, model, req, i) -> bool:
        return metric in self._means.get((model, req, i), {})

    def v(self, metric, model, req, i) -> np.ndarray:
        """(R,) cell means of `metric` (NaN: the cell is missing or the metric undefined)."""
        value = self._means.get((model, req, i), {}).get(metric)
        if value is None:
            return np.full(self.size, np.nan)
        self.read.add((model, req, i))
        return value

    def ids(self, metric, model, req) -> List[int]:
        return [i for i in IDS if np.isfinite(self.v(metric, model, req, i)[0])]

    def r_f(self, model, req) -> np.ndarray:
        """(R,) R_F: as given, else the correlation of per-ID mean movement time with ID over
        >= 3 IDs (NaN when fewer)."""
        if (model, req) in self._r_f_given:
            self.read.update(k for k in self._means if k[:2] == (model, req))
            value = self._r_f_given[(model, req)]
            return np.full(self.size, np.nan if value is None else value)
        ids = self.ids("movement_time", model, req)
        if len(ids) < 3:
            return np.full(self.size, np.nan)
        x = np.asarray(ids, float)
        y = np.stack([self.v("movement_time", model, req, i) for i in ids], axis=1)  # (R, k)
        xc, yc = x - x.mean(), y - y.mean(axis=1, keepdims=True)
        denom = np.sqrt((xc**2).sum() * (yc**2).sum(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(denom > 0, (yc * xc).sum(axis=1) / denom, np.nan)


def point_view(samples: Samples) -> View:
    means = {
        key: {m: np.array([v.mean()]) for m, v in ms.items() if len(v)}
        for key, ms in samples.cells.items()
    }
    return View(means, samples.r_f, 1)


def replicate_view(samples: Samples, rng, size, seeds=None) -> Tuple[View, List[str]]:
    """R = size replicate cell means; `seeds` replaces every cell's seed count (to ask how a
    larger study would look at the same spread).  Also returns the metrics whose spread is
    unknown (every cell has one seed).

    Each cell's draws come from their own stream, keyed by cell and metric under one base
    seed from `rng`, so adding or removing other cells does not redraw a cell's replicates:
    a verdict moves only when the cells it reads (or the pooled spread) change."""
    pooled, unknown, means = {}, set(), {}
    base = int(rng.integers(2**63))
    for key, ms in samples.cells.items():
        means[key] = {}
        for metric, values in ms.items():
            if not len(values):
                continue
            cell_rng = np.random.default_rng([base, zlib.crc32(repr((key, metric)).encode())])
            n = int(seeds or len(values))
            mean = values.mean()
            if metric in BINARY:
                k = mean * n
                means[key][metric] = cell_rng.beta(k + 0.5, n - k + 0.5, size)
                continue
            if len(values) >= 2:
                sd = values.std(ddof=1)
            else:
                if metric not in pooled:
                    pooled[metric] = samples.pooled_sd(metric)
                sd = pooled[metric]
                if sd is None:
                    unknown.add(metric)
                    sd = 0.0
            means[key][metric] = cell_rng.normal(mean, sd / math.sqrt(n), size)
    return View(means, samples.r_f, size), sorted(unknown)


# ------------------------------------------------------------------------------- helpers
def _best(values: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    """{name: (R,) bool} whether each option is best (within TIE) where defined."""
    stacked = np.stack(list(values.values()))  # (K, R)
    top = np.max(np.where(np.isfinite(stacked), stacked, -np.inf), axis=0)
    return {k: np.isfinite(v) & (v >= top - TIE) for k, v in values.items()}


@contextlib.contextmanager
def _quiet():
    """numpy's RuntimeWarnings off (the mean of a metric undefined at every ID is NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _need_ids(view, metric, model, reqs, at_least=MAJORITY) -> List[int]:
    ids = [i for i in IDS if all(np.isfinite(view.v(metric, model, q, i)[0]) for q in reqs)]
    if len(ids) < at_least:
        raise NotRun(
            f"{metric} of {model} with {', '.join(reqs)} at >= {at_least} IDs (has "
            f"{len(ids)}: {ids})"
        )
    return ids


def _f(x, digits=2):
    x = float(np.asarray(x).ravel()[0])
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _pooled_slope(view, metric, groups) -> Tuple[np.ndarray, int, str]:
    """(R,) least-squares slope of `metric` on ID with each group's mean removed, over the
    groups with >= 2 IDs; NotRun when none."""
    num = np.zeros(view.size)
    den = 0.0
    used, parts = 0, []
    for model, req in groups:
        ids = view.ids(metric, model, req)
        if len(ids) < 2:
            continue
        x = np.asarray(ids, float)
        y = np.stack([view.v(metric, model, req, i) for i in ids], axis=1)
        xc = x - x.mean()
        num = num + (y * xc).sum(axis=1)
        den += (xc**2).sum()
        used += 1
        parts.append(f"{model} {req}: " + ", ".join(_f(y[:1, j]) for j in range(len(ids))))
    if not used:
        raise NotRun(f"a model x requirement with {metric} at 2 or more IDs")
    return num / den, used, "; ".join(parts)


def _groups(reqs=REQUIREMENTS, models=MODELS):
    return [(m, q) for m in models for q in reqs]


# --------------------------------------------------------------------------------- claims
@dataclasses.dataclass(frozen=True)
class Claim:
    id: str
    quote: str
    reading: str
    check: Callable[[View], Tuple[np.ndarray, str]]
    needs: str = "p_line, v_bell, u_triphasic, R_F"  # what metrics.json must hold
    # A claim about whether agents exist that show something ("can emerge", "never"): judged
    # on the agents' own readings, counted, with no spread to resample.
    counting: bool = False


def _r1(view):
    # "The most realistic" is a rank among all 12 combinations, each averaged over its four
    # IDs: a rank among the combinations trained so far, or over some of their IDs (metrics
    # move with ID), would answer another question.
    groups = _groups()
    whole = [g for g in groups if all(np.isfinite(view.v("p_line", *g, i)[0]) for i in IDS)]
    if len(whole) < len(groups):
        raise NotRun(
            f"all {len(groups)} model x requirement combinations at all {len(IDS)} IDs "
            f"(has {len(whole)})"
        )
    scores = {}
    for model, req in groups:
        per_metric = []
        for metric in ("p_line", "v_bell", "u_triphasic"):
            values = np.stack([view.v(metric, model, req, i) for i in IDS])
            with _quiet():
                per_metric.append(np.nanmean(values, axis=0))  # NaN: undefined at every ID
        scores[(model, req)] = per_metric + [view.r_f(model, req)]
    # Per metric, rank the combinations (1 = best; undefined = last), then average the ranks.
    mean_rank = {g: np.zeros(view.size) for g in groups}
    for k in range(4):
        col = np.stack([np.where(np.isfinite(scores[g][k]), scores[g][k], -np.inf) for g in groups])
        order = (-col).argsort(axis=0, kind="stable").argsort(axis=0) + 1
        for j, g in enumerate(groups):
            mean_rank[g] = mean_rank[g] + order[j] / 4
    target = ("hybrid", "pos_vel_acc")
    holds = np.all(
        np.stack([mean_rank[target] <= mean_rank[g] for g in groups if g != target]), axis=0
    )
    top = sorted(groups, key=lambda g: mean_rank[g][0])[:3]
    evidence = "mean rank over p_line, v_bell, u_triphasic (each averaged over IDs) and R_F: "
    evidence += ", ".join(f"{m} {q} {mean_rank[(m, q)][0]:.2f}" for m, q in top)
    return holds, evidence + f"; hybrid pos_vel_acc {mean_rank[target][0]:.2f}"


def _any(values):
    return any(np.isfinite(v[0]) for v in values)


def _trend(metric):
    def check(view):
        groups = _groups(("pos_vel", "pos_vel_acc") if metric == "v_bell" else REQUIREMENTS)
        slope, used, parts = _pooled_slope(view, metric, groups)
        return slope > 0, f"pooled slope {_f(slope, 3)} per ID over {used} groups ({parts})"

    return check


def _r4(view):
    keys = [(m, "pos", i) for m in MODELS for i in IDS if view.has("v_bell_valid", m, "pos", i)]
    if not keys:
        raise NotRun("a pos cell")
    valid = np.stack([view.v("v_bell_valid", *k) for k in keys])  # (K, R) fraction of seeds
    holds = np.all(valid == 0, axis=0)
    shown = [f"{k[0]} ID{k[2]} ({_f(valid[j], 2)})" for j, k in enumerate(keys) if valid[j, 0] > 0]
    return holds, (
        f"{len(keys)} pos cells; fraction of seeds with a valid v_bell > 0 in: "
        + (", ".join(shown) if shown else "none")
    )


def _best_requirement(metric, models, wanted, among=REQUIREMENTS):
    def check(view):
        holds, parts = np.ones(view.size, bool), []
        for model in models:
            ids = _need_ids(view, metric, model, among)
            count = np.zeros(view.size, int)
            for i in ids:
                best = _best({q: view.v(metric, model, q, i) for q in among})
                count = count + np.any(np.stack([best[q] for q in wanted]), axis=0)
            holds &= count >= MAJORITY
            parts.append(f"{model}: {count[0]}/{len(ids)} IDs")
        return holds, f"{' or '.join(wanted)} best {metric} (ties within {TIE}) at " + "; ".join(
            parts
        )

    return check


def _p2(view):
    ids = _need_ids(view, "p_line", "hybrid", REQUIREMENTS, at_least=len(IDS))
    in_pos = in_vel = np.zeros(view.size, bool)
    outside = np.zeros(view.size, bool)
    parts = []
    for i in ids:
        best = _best({q: view.v("p_line", "hybrid", q, i) for q in REQUIREMENTS})
        in_pos = in_pos | best["pos"]
        in_vel = in_vel | best["pos_vel"]
        outside |= best["pos_vel_acc"] & ~best["pos"] & ~best["pos_vel"]
        parts.append(f"ID{i}: " + "/".join(q for q in REQUIREMENTS if best[q][0]))
    return in_pos & in_vel & ~outside, "hybrid's best p_line: " + ", ".join(parts)


def _p3(view):
    means = {}
    for q in REQUIREMENTS:
        values = [view.v("p_line", m, q, 5) for m in MODELS]
        if not all(np.isfinite(v[0]) for v in values):
            raise NotRun(f"p_line at ID 5 for every model with {q}")
        means[q] = np.mean(np.stack(values), axis=0)
    holds = (means["pos"] <= means["pos_vel"]) & (means["pos_vel"] <= means["pos_vel_acc"])
    return holds, "mean p_line over models at ID 5: " + ", ".join(
        f"{q} {_f(means[q], 3)}" for q in REQUIREMENTS
    )


def _min_over_cells(metric, bar):
    def check(view):
        values = [
            view.v(metric, m, q, i)
            for m in MODELS
            for q in REQUIREMENTS
            for i in IDS
            if np.isfinite(view.v(metric, m, q, i)[0])
        ]
        if not values:
            raise NotRun(f"a cell with {metric}")
        low = np.min(np.stack(values), axis=0)
        return low >= bar, f"min {metric} {_f(low)} over {len(values)} cells (bar {bar})"

    return check


def _v2(view):
    holds, parts = np.ones(view.size, bool), []
    target = ("hybrid", "pos_vel_acc")
    ran = 0
    for i in IDS:
        options = {
            (m, q): view.v("v_bell", m, q, i)
            for m, q in _groups(("pos_vel", "pos_vel_acc"))
            if np.isfinite(view.v("v_bell", m, q, i)[0])
        }
        if target not in options or len(options) < 2:
            continue
        ran += 1
        best = _best(options)
        holds &= best[target]
        other = max((g for g in options if g != target), key=lambda g: options[g][0])
        gap = options[target][0] - options[other][0]
        order = "tie" if abs(gap) <= TIE else ("hybrid ahead" if gap > 0 else "behind")
        parts.append(
            f"ID{i}: hybrid pos_vel_acc {_f(options[target])}, best other {' '.join(other)} "
            f"{_f(options[other])} ({order})"
        )
    if ran < MAJORITY:
        # Like every claim over IDs, judged on the majority of them at least: one ID can
        # neither show nor refute "across all difficulty indices" on replicates.
        raise NotRun(
            f"hybrid pos_vel_acc beside another valid v_bell cell at >= {MAJORITY} IDs (has "
            f"{ran}: {'; '.join(parts)})"
        )
    if ran < len(IDS):
        parts.append(f"only {ran} of {len(IDS)} IDs")
    return holds, "; ".join(parts)


def _v3(view):
    keys = [
        (m, "pos_vel_acc", 5)
        for m in MODELS
        if np.isfinite(view.v("v_bell_misfit_left", m, "pos_vel_acc", 5)[0])
    ]
    if not keys:
        raise NotRun("the Gaussian-fit misfits of the pos_vel_acc ID 5 cells (metrics.json)")
    holds, parts = np.ones(view.size, bool), []
    for k in keys:
        left, right = view.v("v_bell_misfit_left", *k), view.v("v_bell_misfit_right", *k)
        holds &= left > right
        parts.append(f"{k[0]}: left {_f(left, 3)}, right {_f(right, 3)} m/s")
    return holds, "RMS misfit of the fitted Gaussian: " + "; ".join(parts)


def _t2(view):
    cells = {q: ("hybrid", q, 5) for q in REQUIREMENTS}
    if not all(view.has("tri_E", *c) for c in cells.values()):
        raise NotRun("per-pair phase readings of hybrid ID 5 in all three requirements")

    def pairs(q):
        return {p: view.v(PAIR_KEY[p], *cells[q]) >= 0.5 for p in PAIR_KEY}

    pos, vel, acc = pairs("pos"), pairs("pos_vel"), pairs("pos_vel_acc")
    holds = ~pos["S"] & ~pos["B"] & ~pos["E"] & vel["E"] & acc["E"]
    holds &= (acc["S"].astype(int) + acc["B"] + acc["E"]) >= 2
    text = "; ".join(
        f"{q}: " + (", ".join(p for p in PAIR_KEY if v[p][0]) or "none")
        for q, v in (("pos", pos), ("pos_vel", vel), ("pos_vel_acc", acc))
    )
    return holds, "triphasic pairs (most seeds) - " + text


def _t3(view):
    ids = view.ids("third_E", "hybrid", "pos_vel_acc")
    if len(ids) < 3:
        raise NotRun(
            f"the elbow pair's third phase of hybrid pos_vel_acc at >= 3 IDs (has {len(ids)})"
        )
    slope, _, parts = _pooled_slope(view, "third_E", [("hybrid", "pos_vel_acc")])
    return slope > 0, f"third-phase duration (fraction of the movement) {parts}"


def _f1(view):
    holds, parts = np.ones(view.size, bool), []
    for model in MODELS:
        values = {q: view.r_f(model, q) for q in REQUIREMENTS}
        if not all(np.isfinite(v[0]) for v in values.values()):
            raise NotRun(f"R_F of {model} in all three requirements")
        best = _best(values)
        wanted = "pos" if model == "baseline" else "pos_vel"
        holds &= best[wanted]
        parts.append(f"{model}: " + ", ".join(f"{q} {_f(values[q], 3)}" for q in REQUIREMENTS))
    return holds, "; ".join(parts)


def _f2(view):
    means = {}
    for model in MODELS:
        values = [view.r_f(model, q) for q in REQUIREMENTS]
        if not all(np.isfinite(v[0]) for v in values):
            raise NotRun(f"R_F of {model} in all three requirements")
        means[model] = np.mean(np.stack(values), axis=0)
    best = _best(means)
    return best["optimality_principles"], "mean R_F over requirements: " + ", ".join(
        f"{m} {_f(means[m], 3)}" for m in MODELS
    )


def _f3(view):
    values = {}
    for q in REQUIREMENTS:
        ids = view.ids("movement_time_std", "optimality_principles", q)
        if len(ids) < 2:
            raise NotRun(
                f"per-rollout movement-time spread of optimality_principles {q} at >= 2 IDs "
                f"(has {len(ids)}; none where every rollout is the same movement, as with "
                "deterministic actions and no execution noise)"
            )
        values[q] = np.mean(
            np.stack([view.v("movement_time_std", "optimality_principles", q, i) for i in ids]),
            axis=0,
        )
    holds = (values["pos"] < values["pos_vel"]) & (values["pos_vel"] < values["pos_vel_acc"])
    return holds, "optimality_principles: mean per-rollout MT SD over IDs " + ", ".join(
        f"{q} {_f(values[q], 3)} s" for q in REQUIREMENTS
    )


def _f4(view):
    values = [view.r_f(m, q) for m, q in _groups() if np.isfinite(view.r_f(m, q)[0])]
    if not values:
        raise NotRun("a model x requirement with movement times at >= 3 IDs")
    low = np.min(np.stack(values), axis=0)
    return low > 0.9, f"min R_F {_f(low, 3)} over {len(values)} of 12 groups"


def _d1(view):
    holds, parts = np.ones(view.size, bool), []
    for model in MODELS:
        ids = _need_ids(view, "p_line", model, ("pos_vel_acc",), at_least=len(IDS))
        good = np.zeros(view.size, int)
        for i in ids:
            ok = view.v("p_line", model, "pos_vel_acc", i) >= GOOD["p_line"]
            v_bell = view.v("v_bell", model, "pos_vel_acc", i)
            ok &= np.isfinite(v_bell) & (v_bell >= GOOD["v_bell"])
            ok &= view.v("u_triphasic", model, "pos_vel_acc", i) >= 0.5
            good = good + ok
        r_f = view.r_f(model, "pos_vel_acc")
        holds &= (good >= MAJORITY) & (np.isnan(r_f) | (r_f >= GOOD["R_F"]))
        parts.append(f"{model}: {good[0]}/{len(ids)} IDs, R_F {_f(r_f, 3)}")
    return holds, f"pos_vel_acc cells good in all metrics ({GOOD}): " + "; ".join(parts)


def _d2(view):
    holds, parts = np.ones(view.size, bool), []
    for req in ("pos_vel", "pos_vel_acc"):
        count, ran = np.zeros(view.size, int), 0
        for i in IDS:
            values = {m: view.v("v_bell", m, req, i) for m in MODELS}
            if not all(np.isfinite(v[0]) for v in values.values()):
                continue
            ran += 1
            count = count + _best(values)["hybrid"]
        if ran < MAJORITY:
            raise NotRun(f"v_bell of all four models with {req} at >= 3 IDs (has {ran})")
        holds &= count >= MAJORITY
        parts.append(f"{req}: hybrid best at {count[0]}/{ran} IDs")
    return holds, "; ".join(parts)


def _d5(view):
    diffs = {k: [] for k in ("p_line", "v_bell", "u_triphasic")}
    for m in MODELS:
        for i in IDS:
            for k in diffs:
                a, b = view.v(k, m, "pos_vel", i), view.v(k, m, "pos_vel_acc", i)
                if np.isfinite(a[0]) and np.isfinite(b[0]):
                    diffs[k].append(b - a)
    if not all(len(v) >= MAJORITY for v in diffs.values()):
        raise NotRun("pos_vel beside pos_vel_acc in >= 3 (model, ID) pairs")
    r_f = [
        view.r_f(m, "pos_vel_acc") - view.r_f(m, "pos_vel")
        for m in MODELS
        if np.isfinite(view.r_f(m, "pos_vel_acc")[0]) and np.isfinite(view.r_f(m, "pos_vel")[0])
    ]
    gap = {k: np.mean(np.stack(v), axis=0) for k, v in diffs.items()}
    absolute = {k: np.mean(np.abs(np.stack(v)), axis=0) for k, v in diffs.items()}
    holds = gap["v_bell"] > 0
    holds &= absolute["p_line"] <= COMPARABLE["p_line"]
    holds &= absolute["u_triphasic"] <= COMPARABLE["u_triphasic"]
    text = (
        f"pos_vel_acc - pos_vel: v_bell {_f(gap['v_bell'], 3)} (mean), |p_line| "
        f"{_f(absolute['p_line'], 3)}, |u_triphasic| {_f(absolute['u_triphasic'], 2)}"
    )
    if r_f:
        r_abs = np.mean(np.abs(np.stack(r_f)), axis=0)
        holds &= r_abs <= COMPARABLE["R_F"]
        text += f", |R_F| {_f(r_abs, 3)}"
    return holds, text + f" (comparable: {COMPARABLE})"


def _d6(view):
    holds, parts = np.ones(view.size, bool), []
    for req in ("pos_vel", "pos_vel_acc"):
        values = [
            view.v("u_triphasic", m, req, i)
            for m in MODELS
            for i in IDS
            if np.isfinite(view.v("u_triphasic", m, req, i)[0])
        ]
        if not values:
            raise NotRun(f"a {req} cell")
        count = np.sum(np.stack(values) > 0, axis=0)
        holds &= count >= 1
        parts.append(f"{req}: triphasic agents in {count[0]}/{len(values)} cells")
    return holds, "; ".join(parts)


def _d7(view):
    holds, parts = np.ones(view.size, bool), []
    p_line = [
        np.nanmean(np.stack([view.v("p_line", m, q, i) for i in IDS]), axis=0)
        for m, q in _groups()
        if _any([view.v("p_line", m, q, i) for i in IDS])
    ]
    r_f = [view.r_f(m, q) for m, q in _groups() if np.isfinite(view.r_f(m, q)[0])]
    if len(p_line) < 2:
        raise NotRun("two or more model x requirement combinations")
    for name, values in (("p_line", p_line), ("R_F", r_f)):
        if len(values) < 2:
            continue
        stacked = np.stack(values)
        spread = stacked.max(axis=0) - stacked.min(axis=0)
        holds &= spread <= SMALL_RANGE
        parts.append(f"{name} range {_f(spread, 3)} over {len(values)} combinations")
    return holds, "; ".join(parts) + f" (small: <= {SMALL_RANGE}; u_triphasic not ranged: 0/1)"


def _d4(view):
    groups = _groups(("pos_vel", "pos_vel_acc"))
    slope, used, parts = _pooled_slope(view, "v_skewness", groups)
    return (
        slope > 0,
        f"pooled slope of the speed profile's skewness {_f(slope, 3)} per ID ({parts})",
    )


def _d3(view):
    a, ta = _trend("v_bell")(view)
    b, tb = _t3(view)
    return a & b, f"v_bell: {ta}; third phase: {tb}"


CLAIMS: Tuple[Claim, ...] = (
    Claim(
        "R1",
        "incorporating velocity and acceleration requirements (pos-vel-acc), employing reward "
        "terms that minimize mechanical work, hand jerk, and control effort, along with the "
        "inclusion of noise during movement, leads to the most realistic arm movement "
        "according to the four proposed metrics",
        "hybrid x pos_vel_acc has the best mean rank of the 12 combinations over the four "
        "metrics (p_line, v_bell, u_triphasic each averaged over IDs; R_F)",
        _r1,
    ),
    Claim(
        "R2",
        "a increasing trend of v_bell values with increasing index of difficulty",
        "positive pooled slope of v_bell on ID (each model x requirement's mean removed)",
        _trend("v_bell"),
        "v_bell",
    ),
    Claim(
        "R3",
        "[increasing ID yields] the emergence of the third phase in the muscle activation pattern",
        "positive pooled slope of u_triphasic on ID",
        _trend("u_triphasic"),
        "u_triphasic",
    ),
    Claim(
        "R4",
        "the velocity profiles obtained with only position task requirement (pos), do not "
        "reach the lower threshold of 10% of the peak velocity",
        "v_bell invalid in every pos agent",
        _r4,
        "v_bell",
        counting=True,
    ),
    Claim(
        "P1",
        "[best p_line] across the majority of difficulty indices [for baseline, execution "
        "noise and optimality principles is pos-vel-acc]",
        "pos_vel_acc best p_line at >= 3 of 4 IDs for each of the three models",
        _best_requirement(
            "p_line", ("baseline", "execution_noise", "optimality_principles"), ("pos_vel_acc",)
        ),
        "p_line",
    ),
    Claim(
        "P2",
        "the best performances of the hybrid model are distributed across pos and pos-vel",
        "hybrid's best p_line requirement is pos or pos_vel at every ID, and each of the two "
        "at one ID at least",
        _p2,
        "p_line",
    ),
    Claim(
        "P3",
        "progressive straightening of hand trajectories as more kinematic requirements are "
        "incorporated (Fig. 2, ID 5)",
        "mean p_line over models at ID 5: pos <= pos_vel <= pos_vel_acc",
        _p3,
        "p_line",
    ),
    Claim(
        "P4",
        "even the worst p_line values (0.91, 0.92, ...) still represent lines that we would "
        "consider roughly straight",
        "p_line >= 0.9 in every cell",
        _min_over_cells("p_line", 0.9),
        "p_line",
    ),
    Claim(
        "V1",
        "[best v_bell] across the majority of difficulty indices [for all four models is "
        "pos-vel-acc]",
        "pos_vel_acc best v_bell (against pos_vel; pos is invalid) at >= 3 of 4 IDs, every model",
        _best_requirement("v_bell", MODELS, ("pos_vel_acc",), ("pos_vel", "pos_vel_acc")),
        "v_bell",
    ),
    Claim(
        "V2",
        "The hybrid model combined with pos-vel-acc task requirement, consistently exhibits "
        "the highest v_bell values ... across all difficulty indices",
        "hybrid pos_vel_acc has the highest v_bell of every valid cell (ties within "
        f"{TIE}) at every ID",
        _v2,
        "v_bell",
    ),
    Claim(
        "V3",
        "all models align well with the right side of the Gaussian model, and fitting "
        "errors arise from the left side (Fig. 3: pos-vel-acc, ID 5)",
        "RMS misfit of the fitted Gaussian larger before the peak than after it, every model",
        _v3,
        "v_bell_misfit_left/right",
    ),
    Claim(
        "T1",
        "[best u_triphasic] across the majority of difficulty indices [for all models is] "
        "pos-vel and pos-vel-acc",
        "pos_vel or pos_vel_acc among the best u_triphasic at >= 3 of 4 IDs, every model",
        _best_requirement("u_triphasic", MODELS, ("pos_vel", "pos_vel_acc")),
        "u_triphasic",
    ),
    Claim(
        "T2",
        "[hybrid, ID 5] pos-vel and pos-vel-acc give rise to a triphasic muscle pattern in "
        "the elbow muscle pair, whereas only position ... results in a biphasic pattern in "
        "the three muscle pairs; pos-vel-acc shows two triphasic muscle patterns (Fig. 4)",
        "hybrid ID 5: no triphasic pair with pos; the elbow pair triphasic with pos_vel and "
        "pos_vel_acc; >= 2 triphasic pairs with pos_vel_acc (each pair by most seeds)",
        _t2,
        "u_triphasic_per_pair",
    ),
    Claim(
        "T3",
        "duration of the third muscle phase increases with larger index of difficulty "
        "(Fig. 5: elbow pair, hybrid, pos-vel-acc)",
        "positive slope over ID of the elbow pair's third-phase duration (fraction of the "
        "movement), hybrid pos_vel_acc",
        _t3,
        "u_triphasic_third_phase",
    ),
    Claim(
        "F1",
        "[execution noise, optimality principles and hybrid] obtain their highest R_F [with] "
        "pos-vel; [baseline with] pos",
        f"per model, the named requirement has the best R_F (ties within {TIE})",
        _f1,
        "movement_time",
    ),
    Claim(
        "F2",
        "The optimality principles model demonstrate slightly superior performance in R_F",
        "optimality_principles has the best R_F averaged over the three requirements",
        _f2,
        "movement_time",
    ),
    Claim(
        "F3",
        "the increase in movement time variance as more kinematic requirements are "
        "incorporated (Fig. 6, optimality principles)",
        "optimality_principles: per-rollout MT SD (mean over IDs) pos < pos_vel < pos_vel_acc",
        _f3,
        "movement_time_std",
    ),
    Claim(
        "F4",
        "all combinations generate a robust linear relationship, with correlation "
        "coefficients R_F > 0.9",
        "R_F > 0.9 in every model x requirement with movement times at >= 3 IDs",
        _f4,
        "movement_time",
    ),
    Claim(
        "D1",
        "[pos-vel-acc] results in good or excellent values across all metrics and in the "
        "majority of difficulty indices, regardless of the model",
        f"per model, pos_vel_acc cells with p_line >= {GOOD['p_line']}, v_bell >= "
        f"{GOOD['v_bell']} and u_triphasic = 1 at >= 3 of 4 IDs, and R_F >= {GOOD['R_F']}",
        _d1,
    ),
    Claim(
        "D2",
        "[noise with the optimality terms] results in the most bell-shaped velocity profile "
        "across the majority of difficulty indexes (except for the position-only task "
        "requirement)",
        "hybrid has the best v_bell of the four models at >= 3 of 4 IDs, with pos_vel and "
        "with pos_vel_acc",
        _d2,
        "v_bell",
    ),
    Claim(
        "D3",
        "a larger index of difficulty (ID), leads to a longer duration of the third muscle "
        "phase and velocity profiles with a better-defined bell shape",
        "R2 and T3 together",
        _d3,
        "v_bell, u_triphasic_third_phase",
    ),
    Claim(
        "D4",
        "larger values [of ID] will cause the velocity profile to become more positively "
        "asymmetric",
        "positive pooled slope over ID of the mean speed profile's skewness (pos_vel, pos_vel_acc)",
        _d4,
        "v_skewness",
    ),
    Claim(
        "D5",
        "including the velocity requirement (pos-vel) can yield comparable results to ... "
        "(pos-vel-acc). The primary distinction lies in slightly lower values of ... v_bell",
        "pos_vel_acc - pos_vel: v_bell higher on average; p_line, u_triphasic and R_F "
        f"differences within {COMPARABLE}",
        _d5,
    ),
    Claim(
        "D6",
        "the triphasic muscle pattern can emerge when incorporating requirements of either "
        "velocity (pos-vel) or velocity and acceleration (pos-vel-acc)",
        "at least one triphasic pos_vel agent and one triphasic pos_vel_acc agent",
        _d6,
        "u_triphasic",
        counting=True,
    ),
    Claim(
        "D7",
        "the metrics p_line, u_triphasic and R_F do not show large differences across all "
        "combinations",
        f"range over the 12 combinations of p_line (mean over IDs) and of R_F <= {SMALL_RANGE}",
        _d7,
    ),
)


# ------------------------------------------------------------------------------ verdicts
@dataclasses.dataclass
class Verdict:
    claim: Claim
    status: str  # 'holds' | 'fails' | 'undecided' | 'not run'
    evidence: str
    support: Optional[float] = None  # fraction of replicates in which the claim holds
    cells: int = 0
    seeds: int = 0
    seeds_needed: Optional[str] = None  # for undecided claims


def _fraction(claim, samples, rng, size, seeds=None) -> Tuple[float, List[str]]:
    view, unknown = replicate_view(samples, rng, size, seeds)
    holds, _ = claim.check(view)
    return float(np.mean(holds)), unknown


def judge(claim: Claim, samples: Samples, replicates=REPLICATES, seed=0) -> Verdict:
    """The claim's verdict on `samples` (see the module docstring)."""
    view = point_view(samples)
    try:
        point, evidence = claim.check(view)
    except NotRun as e:
        return Verdict(claim, "not run", f"needs {e}")
    # The cells and agents behind this verdict: those the claim read, not the whole study.
    cells = len(view.read)
    seeds = sum(samples.n_seeds[k] for k in view.read)
    if samples.exact or claim.counting:
        return Verdict(claim, "holds" if point[0] else "fails", evidence, None, cells, seeds)
    rng = np.random.default_rng(seed)
    support, unknown = _fraction(claim, samples, rng, replicates)
    if unknown:
        return Verdict(
            claim,
            "undecided",
            evidence + f"; no seed spread of {', '.join(unknown)} (one seed per cell)",
            None,
            cells,
            seeds,
            "a second seed per cell to measure the spread",
        )
    if support >= HOLDS:
        status = "holds"
    elif support <= FAILS:
        status = "fails"
    else:
        status = "undecided"
    needed = None
    if status == "undecided":
        needed = f"> {SEED_GRID[-1]}"
        for n in SEED_GRID:
            if n <= max(samples.n_seeds.values()):
                continue
            p, _ = _fraction(claim, samples, rng, replicates // 4, seeds=n)
            if p >= HOLDS or p <= FAILS:
                needed = f"about {n}"
                break
    return Verdict(claim, status, evidence, support, cells, seeds, needed)


def judge_all(samples: Samples, replicates=None) -> List[Verdict]:
    """Every claim's verdict (replicates: default REPLICATES)."""
    return [judge(c, samples, replicates or REPLICATES) for c in CLAIMS]


# ------------------------------------------------------------------------------ rankings
def rankings(samples: Samples) -> Dict[str, Dict]:
    """Table I's colour coding from cell means: 'best_requirement'[(metric, model, ID)] =
    the best requirement(s) (ties within TIE; green in the paper), 'best_id'[(metric, model,
    requirement)] = the best ID(s) (bold)."""
    view = point_view(samples)
    by_req, by_id = {}, {}
    for metric in ("p_line", "v_bell", "u_triphasic"):
        for m in MODELS:
            for i in IDS:
                values = {q: view.v(metric, m, q, i) for q in REQUIREMENTS}
                if sum(np.isfinite(v[0]) for v in values.values()) >= 2:
                    best = _best(values)
                    by_req[(metric, m, i)] = tuple(q for q in REQUIREMENTS if best[q][0])
            for q in REQUIREMENTS:
                values = {i: view.v(metric, m, q, i) for i in IDS}
                if sum(np.isfinite(v[0]) for v in values.values()) >= 2:
                    best = _best(values)
                    by_id[(metric, m, q)] = tuple(i for i in IDS if best[i][0])
    return dict(best_requirement=by_req, best_id=by_id)


def compare_rankings(ours: Dict, theirs: Dict) -> Dict[str, Tuple[int, int, List[str]]]:
    """Per kind of ranking: (agreeing, compared, disagreements as text).  Two rankings agree
    when their sets of best options share one."""
    out = {}
    for kind in ("best_requirement", "best_id"):
        agree, compared, differ = 0, 0, []
        for key, best in sorted(ours[kind].items(), key=str):
            if key not in theirs[kind]:
                continue
            compared += 1
            if set(best) & set(theirs[kind][key]):
                agree += 1
            else:
                name = " ".join(str(k) for k in key)
                ours_text = "/".join(map(str, best))
                differ.append(
                    f"{name}: ours {ours_text}, paper {'/'.join(map(str, theirs[kind][key]))}"
                )
        out[kind] = (agree, compared, differ)
    return out


def tolerances(results: Sequence[Mapping]) -> Optional[Dict[str, float]]:
    """The paper's rule for the velocity and acceleration tolerances (10 % of the largest
    hand speed and acceleration of the pos agents), from the pos agents' evaluations: the
    maximum over agents of each agent's largest rollout peak (m/s, m/s^2), and 10 % of it."""
    import arm_suite

    speeds, accels = [], []
    for r in results:
        if arm_suite.parse_name(r["cell"])["requirement"] != "pos":
            continue
        m = r.get("metrics") or {}
        for key, out in (("hand_speed_peak_max", speeds), ("hand_acceleration_peak_max", accels)):
            value = m.get(key)
            if value is not None and math.isfinite(float(value)):
                out.append(float(value))
    if not speeds:
        return None
    return dict(
        agents=len(speeds),
        peak_speed=max(speeds),
        peak_acceleration=max(accels) if accels else float("nan"),
        v_tol=0.1 * max(speeds),
        a_tol=0.1 * max(accels) if accels else float("nan"),
    )
