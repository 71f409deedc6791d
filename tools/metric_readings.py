"""How the candidate readings of p_line and u_triphasic score constructed reference cases.

  python tools/metric_readings.py

p_line: reference hand paths from the start hand to the paper's evaluation target (D = 0.63 m),
100 time-normalised points with minimum-jerk timing: straight; circular arcs whose sagitta is
5 / 10 / 20 % of D; an orbit (straight to 5 cm before the target, then 1.5 turns of 5 cm
radius around it); a stop-short path (straight to 2 cm outside the ID-2 tolerance, then at
rest), scored by each reading of `metrics.straight_line_r2` and, for comparison, the R^2 of
a regression of y on x in the model frame.

u_triphasic: constructed activation patterns (biphasic, triphasic, a biphasic pattern with a
small late agonist wiggle, saturated co-contraction, a saturated oscillation) under per-sample
noise of 0.2 % of the peak (20 seeds), moving-average smoothing over 1 / 3 / 5 samples and
dead bands of 2 / 5 / 10 %; prints the phase labels each reading gives.  No timing: the
numbers are deterministic.
"""

import collections
import os
import sys

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from analysis import metrics  # noqa: E402

START = np.array([0.5, 0.5])
TARGET = np.array([-0.057, 0.795])
TOLERANCE_ID2 = 0.105  # m, arm_suite.tolerance_for_index(2)


def min_jerk(n=100):
    tau = np.linspace(0.0, 1.0, n)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def straight(s=None, end=TARGET, n=100):
    s = min_jerk(n) if s is None else s
    return START + s[:, None] * (end - START)[None, :]


def arc(fraction, n=100):
    """Circular arc from START to TARGET with sagitta fraction * D, min-jerk along the arc."""
    chord = TARGET - START
    d = np.linalg.norm(chord)
    h = fraction * d
    radius = (d**2 / 4 + h**2) / (2 * h)
    half = np.arcsin(d / (2 * radius))
    u = chord / d
    normal = np.array([-u[1], u[0]])
    centre = START + chord / 2 - normal * (radius - h)
    angles = -half + 2 * half * min_jerk(n)
    # Angle 0 points from the centre through the chord's midpoint (along the normal).
    return centre + radius * (
        np.cos(angles)[:, None] * normal[None, :] + np.sin(angles)[:, None] * u[None, :]
    )


def orbit(radius=0.05, approach=0.3, turns=1.5, n=100):
    u = (TARGET - START) / np.linalg.norm(TARGET - START)
    k = int(round(approach * n))
    head = straight(min_jerk(k), TARGET - radius * u, k)
    phase = np.linspace(0.0, 2 * np.pi * turns, n - k + 1)[1:]
    a0 = np.arctan2(-u[1], -u[0])
    tail = TARGET + radius * np.c_[np.cos(a0 + phase), np.sin(a0 + phase)]
    return np.vstack([head, tail])


def stop_short(gap=0.02, approach=0.4, n=100):
    u = (TARGET - START) / np.linalg.norm(TARGET - START)
    end = TARGET - (TOLERANCE_ID2 + gap) * u
    k = int(round(approach * n))
    return np.vstack([straight(min_jerk(k), end, k), np.repeat(end[None], n - k, axis=0)])


def regression_r2(path):
    return float(np.corrcoef(path[:, 0], path[:, 1])[0, 1] ** 2)


def p_line_table():
    paths = {
        "straight": straight(),
        "arc 5 % of D": arc(0.05),
        "arc 10 % of D": arc(0.10),
        "arc 20 % of D": arc(0.20),
        "orbit (r 5 cm, 1.5 turns)": orbit(),
        "stop short (2 cm outside ID-2 tolerance)": stop_short(),
        "straight into the ID-2 tolerance (ends on its edge)": straight(
            end=TARGET - TOLERANCE_ID2 * (TARGET - START) / np.linalg.norm(TARGET - START)
        ),
    }
    readings = ("line", "segment", "two_way", "arc_length")
    print(
        "| path | "
        + " | ".join(readings)
        + " | arc_length, disc of the ID-2 tolerance (default reading) | y-on-x regression |"
    )
    print("|---|" + "---|" * (len(readings) + 2))
    for name, p in paths.items():
        cols = [metrics.straight_line_r2(p, START, TARGET, reading=r) for r in readings]
        cols.append(metrics.straight_line_r2(p, START, TARGET, target_radius=TOLERANCE_ID2))
        cols.append(regression_r2(p))
        print(f"| {name} | " + " | ".join(f"{c:.3f}" for c in cols) + " |")


T = np.linspace(0.0, 1.0, 100)


def burst(centre, width=0.08, height=0.5):
    return height * np.exp(-((T - centre) ** 2) / (2 * width**2))


def patterns():
    ramp = np.clip(T / 0.1, 0, 1)
    square = (np.sin(2 * np.pi * 4.5 * T) > 0).astype(float)
    return {
        "biphasic": (burst(0.25), burst(0.6)),
        "triphasic": (burst(0.2) + 0.6 * burst(0.75), burst(0.45)),
        "biphasic + 4 % late wiggle": (burst(0.25) + 0.02 * burst(0.8, 0.03), burst(0.55)),
        "saturated co-contraction": (ramp, ramp),
        "saturated oscillation": (square, 1.0 - square),
    }


def u_triphasic_table(seeds=20):
    print("| pattern | reading | setting | labels over 20 noise seeds (0.2 % of peak) |")
    print("|---|---|---|---|")
    for name, (a, b) in patterns().items():
        peak = max(a.max(), b.max())
        settings = [("smooth", s, dict(smooth=s)) for s in (1, 3, 5)]
        settings += [("dead band", d, dict(direction_tolerance=d)) for d in (0.02, 0.05, 0.10)]
        for method in metrics.PHASE_METHODS:
            for kind, value, kwargs in settings:
                if method == "bursts" and kind == "dead band" and value != 0.05:
                    continue  # the burst reading has no dead band
                counts = collections.Counter()
                for seed in range(seeds):
                    rng = np.random.default_rng(seed)
                    na = a + 0.002 * peak * rng.standard_normal(a.shape)
                    nb = b + 0.002 * peak * rng.standard_normal(b.shape)
                    import warnings

                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", metrics.MetricWarning)
                        label = metrics.phase_changes(na, nb, method=method, **kwargs).label
                    counts[label] += 1
                clean = metrics.phase_changes(a, b, method=method, **kwargs).label
                text = ", ".join(f"{k} x{v}" for k, v in counts.most_common())
                print(f"| {name} | {method} | {kind} {value:g} | noise-free {clean}; {text} |")


if __name__ == "__main__":
    p_line_table()
    print()
    u_triphasic_table()
