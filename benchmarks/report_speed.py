"""The report of a full study (48 cells x 3 seeds) from its files: how long it takes.

  python benchmarks/report_speed.py [--seeds 3] [--replicates 1000]

Builds a synthetic study directory of finished jobs (config.json, summary.json,
evaluation/metrics.json and profiles.npz per job, with seed-to-seed spread), then times
`study.jobs.scan_results` (reading the jobs) and `analysis.report.write_report` (Table I, the
claims with their replicate studies, the rankings and the composite figures) in this process.
Target: under 60 s for 144 jobs.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import arm_suite  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402
from agents.files import write_json_atomic  # noqa: E402
from agents.presets import get_preset  # noqa: E402
from analysis import claims, report  # noqa: E402
from analysis.evaluate import PROFILES_FILE  # noqa: E402
from study import jobs  # noqa: E402

TARGET_S = 60.0


def synthetic_job(workdir, cell, seed, rng):
    c = arm_suite.parse_name(cell)
    index = c["index_of_difficulty"]
    os.makedirs(os.path.join(workdir, "evaluation"), exist_ok=True)
    config = get_preset("protocol").to_dict()
    workdir_lib.write_config(
        workdir,
        dict(env=cell, seed=seed, preset="protocol", overrides=[], config=config),
    )
    steps = 2_000_000 + 400_000 * index
    workdir_lib.write_summary(
        workdir,
        dict(
            env=cell,
            seed=seed,
            preset="protocol",
            steps=steps,
            total_steps=config["total_steps"],
            converged=True,
            converged_step=steps - 1_600_000,
            stopped_early=True,
            cpu_s=1800.0 + 300 * index,
        ),
    )
    t = np.linspace(0, 1, 100)
    valid = c["requirement"] != "pos"
    metrics = dict(
        env=cell,
        **c,
        policy_steps=steps,
        p_line=0.95 + 0.02 * rng.standard_normal(),
        v_bell=0.85 + 0.05 * rng.standard_normal() if valid else None,
        u_triphasic=int(rng.random() < 0.7),
        u_triphasic_per_pair=dict(S=bool(rng.random() < 0.3), B=False, E=bool(rng.random() < 0.6)),
        u_triphasic_third_phase=dict(S=None, B=None, E=0.1 + 0.03 * index),
        movement_time=0.25 + 0.08 * index + 0.02 * rng.standard_normal(),
        movement_time_std=0.03,
        v_bell_misfit_left=0.05,
        v_bell_misfit_right=0.03,
        v_skewness=0.05 * index,
        hand_speed_peak_max=2.5,
        hand_acceleration_peak_max=35.0,
        success_rate=1.0,
        num_rollouts=1000,
        evaluation=dict(deterministic=True, greedy_action="executed_mean"),
    )
    write_json_atomic(os.path.join(workdir, "evaluation", "metrics.json"), metrics)
    np.savez(
        os.path.join(workdir, "evaluation", PROFILES_FILE),
        mean_hand_position=np.stack([0.5 + 0.3 * t, -0.5 + 0.56 * t, 0 * t], 1),
        mean_speed=np.exp(-((t - 0.45) ** 2) / 0.03),
        mean_activation=np.abs(rng.standard_normal((100, 6))) * 0.1,
        movement_time=0.4 + 0.03 * rng.standard_normal(1000),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--replicates", type=int, default=claims.REPLICATES)
    args = parser.parse_args()
    claims.REPLICATES = args.replicates
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as root:
        for cell in arm_suite.ALL:
            for seed in range(args.seeds):
                synthetic_job(jobs.job_dir(root, cell, seed), cell, seed, rng)
        t0 = time.perf_counter()
        results = jobs.scan_results(root)
        t1 = time.perf_counter()
        report.write_report(root, results, [], log=lambda m: None)
        t2 = time.perf_counter()
    total = t2 - t0
    print(
        f"{len(results)} jobs: read {t1 - t0:.1f} s, report {t2 - t1:.1f} s, total {total:.1f} s "
        f"(target < {TARGET_S:.0f} s: {'met' if total < TARGET_S else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
