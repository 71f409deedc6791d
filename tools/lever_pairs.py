r"""A lever's effect on movement over paired seeds: arm A against arm B at one drift point.

  python tools/lever_pairs.py --after 1600000 \
      --a results/baseline_pos_vel_id2/seed_0 results/baseline_pos_vel_id2/seed_1 \
      --b experiments/relabelling_and_drift_2026-12/hindsight_0/baseline_pos_vel_id2/seed_0 \
          experiments/relabelling_and_drift_2026-12/hindsight_0/baseline_pos_vel_id2/seed_1

The i-th run of `--a` and of `--b` are one seed's pair (the same DEP warm-up, `agents.fork`);
each run holds a drift.csv (`python -m analysis.drift`). For every metric, at `--after` env
steps past each run's own convergence: both arms' values seed by seed, the paired difference
A - B per seed, its mean with the t-based 95 % interval over the pairs, and each arm's seed
SD (the spread the difference is read against). A difference is marked *beyond the seed
spread* when its interval excludes 0 and its mean exceeds both arms' seed SDs; with fewer
than 3 pairs nothing is marked (one or two seeds are never a result). u_triphasic (0/1) is
given as the count of seeds reading 1 per arm and the number of pairs that disagree.

The same runs at two drift points measure how far the movement moves after the stop: `--a
RUNS --b RUNS --after 3200000 --after_b 1600000` (A: each run at +3.2M, B: the same run at
+1.6M). Two learners at their own stops, read with the same deterministic action: `--a
results/baseline_pos_vel_id2/seed_0 --after 1600000 --b PAPER_RUN --after_b 400000
--action_b executed_mean` (the `paper` preset's own deterministic action is the mean).
"""

import argparse
import math
import os
import sys

import numpy as np
from scipy import stats

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import drift as drift_lib  # noqa: E402

CONTINUOUS = (("p_line", 3), ("v_bell", 3), ("movement_time", 3), ("movement_time_std", 3))
MIN_PAIRS = 3


def point(run, after, action):
    """The drift row of `run` at `after` steps past convergence for `action`, as floats."""
    rows = drift_lib.read_drift_or_exit(run)
    have = sorted({int(r["steps_after_convergence"]) for r in rows if r["action"] == action})
    for r in rows:
        if r["action"] == action and int(r["steps_after_convergence"]) == after:
            return r
    raise SystemExit(f"{run} has no {action} drift point at +{after} steps; it has {have}")


def _float(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _sd(values):
    """Sample SD of the finite values (NaN with fewer than two)."""
    finite = values[np.isfinite(values)]
    return float(np.std(finite, ddof=1)) if len(finite) >= 2 else float("nan")


def compare(a_rows, b_rows):
    """Per metric: dict(a, b, diff: (n,) arrays; mean, ci (half-width), sd_a, sd_b, beyond)."""
    out = {}
    n = len(a_rows)
    for key, _ in CONTINUOUS:
        a = np.array([_float(r.get(key)) for r in a_rows])
        b = np.array([_float(r.get(key)) for r in b_rows])
        diff = a - b
        ok = np.isfinite(diff)
        d = diff[ok]
        mean = float(d.mean()) if len(d) else float("nan")
        ci = float("nan")
        if len(d) >= 2:
            ci = float(stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d)))
        sd_a, sd_b = (_sd(x) for x in (a, b))
        beyond = len(d) >= MIN_PAIRS and abs(mean) > ci and abs(mean) > max(sd_a, sd_b)
        out[key] = dict(a=a, b=b, diff=diff, mean=mean, ci=ci, sd_a=sd_a, sd_b=sd_b, beyond=beyond)
    tri_a = [int(_float(r.get("u_triphasic")) == 1) for r in a_rows]
    tri_b = [int(_float(r.get("u_triphasic")) == 1) for r in b_rows]
    out["u_triphasic"] = dict(
        a=sum(tri_a), b=sum(tri_b), disagree=sum(x != y for x, y in zip(tri_a, tri_b)), n=n
    )
    return out


def _fmt(x, digits):
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def table(result):
    tri = result["u_triphasic"]
    lines = [
        "| metric | A per seed | B per seed | A - B per seed | mean A - B (95 % CI) "
        "| seed SD A / B | beyond the seed spread |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, digits in CONTINUOUS:
        r = result[key]
        seq = lambda v: ", ".join(_fmt(x, digits) for x in v)  # noqa: E731
        verdict = (
            "yes"
            if r["beyond"]
            else ("no" if tri["n"] >= MIN_PAIRS else f"- (fewer than {MIN_PAIRS} pairs)")
        )
        lines.append(
            f"| {key} | {seq(r['a'])} | {seq(r['b'])} | {seq(r['diff'])} "
            f"| {_fmt(r['mean'], digits)} ± {_fmt(r['ci'], digits)} "
            f"| {_fmt(r['sd_a'], digits)} / {_fmt(r['sd_b'], digits)} | {verdict} |"
        )
    lines.append(
        f"| u_triphasic | {tri['a']} of {tri['n']} | {tri['b']} of {tri['n']} "
        f"| {tri['disagree']} of {tri['n']} pairs disagree | | | |"
    )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--a", nargs="+", required=True, help="arm A's runs, one per seed")
    parser.add_argument("--b", nargs="+", required=True, help="arm B's runs, in A's seed order")
    parser.add_argument("--after", type=int, default=1600000, help="env steps past convergence")
    parser.add_argument(
        "--after_b", type=int, default=None, help="arm B's drift point (default: --after)"
    )
    parser.add_argument("--action", default="deterministic", choices=drift_lib.ACTIONS)
    parser.add_argument(
        "--action_b",
        default=None,
        choices=drift_lib.ACTIONS,
        help="arm B's evaluation action (default: --action), e.g. executed_mean for a run "
        "whose own deterministic action differs from arm A's",
    )
    args = parser.parse_args(argv)
    if len(args.a) != len(args.b):
        parser.error(f"--a has {len(args.a)} runs and --b {len(args.b)}: give one pair per seed")
    a = [point(r, args.after, args.action) for r in args.a]
    after_b = args.after if args.after_b is None else args.after_b
    b = [point(r, after_b, args.action_b or args.action) for r in args.b]
    print(table(compare(a, b)))


if __name__ == "__main__":
    main()
