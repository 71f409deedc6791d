"""Settling after convergence and the sampled-action results, read from drift.csv."""

import math
import os

from analysis import settling
from analysis.drift import write_drift


def _job(study_dir, cell, seed, points):
    workdir = os.path.join(study_dir, cell, f"seed_{seed}")
    os.makedirs(workdir)
    rows = []
    for offset, det, sam in points:
        for action, values in (("deterministic", det), ("sampled", sam)):
            rows.append(
                dict(
                    step=1_400_000 + offset,
                    steps_after_convergence=offset,
                    action=action,
                    success_rate=1.0,
                    num_rollouts=1000,
                    num_kept=1000,
                    **values,
                )
            )
    write_drift(workdir, rows)
    return dict(cell=cell, seed=seed, metrics=dict(p_line=0.5, v_bell=0.5, evaluation={}))


def _m(p, v, mt, u):
    return dict(p_line=p, v_bell=v, movement_time=mt, u_triphasic=u, movement_time_std=0.01)


def test_a_flip_between_the_last_two_points_is_moving_and_small_changes_are_settled(tmp_path):
    r = _job(
        str(tmp_path),
        "baseline_pos_vel_id2",
        0,
        [
            (0, _m(0.975, 0.80, 0.31, 0), _m(0.98, 0.82, 0.35, 0)),
            (800_000, _m(0.994, 0.85, 0.29, 0), _m(0.99, 0.86, 0.33, 0)),
            (1_600_000, _m(0.988, 0.86, 0.28, 1), _m(0.99, 0.87, 0.32, 1)),
        ],
    )
    s = settling.settling(settling.job_rows(str(tmp_path), r, "deterministic"))
    assert s["points"] == [0, 800_000, 1_600_000]
    assert s["moving"] == ["u_triphasic"]  # p_line -0.006, v_bell +0.01, MT -0.01 s settle
    assert math.isclose(s["change"]["p_line"], -0.006, abs_tol=1e-9)
    md = "\n".join(settling.settling_section(str(tmp_path), [r]))
    assert "0.975 → 0.994 → 0.988" in md
    assert "moving: u_triphasic" in md and "0 of 1 job(s) settled" in md


def test_each_reading_moves_only_beyond_its_own_bound():
    for metric in ("p_line", "v_bell", "movement_time"):
        for factor, moving in ((0.5, []), (1.5, [metric])):
            rows = [
                dict(steps_after_convergence=0, **_m(0.9, 0.8, 0.4, 1)),
                dict(steps_after_convergence=800_000, **_m(0.9, 0.8, 0.4, 1)),
            ]
            rows[1][metric] -= factor * settling.SETTLED[metric]
            assert settling.settling(rows)["moving"] == moving, (metric, factor)


def test_an_invalid_reading_turning_valid_moves_but_invalid_throughout_settles(tmp_path):
    nan = float("nan")
    rows = [
        dict(steps_after_convergence=0, **_m(0.9, nan, 0.3, 0)),
        dict(steps_after_convergence=800_000, **_m(0.9, 0.9, 0.3, 0)),
    ]
    assert settling.settling(rows)["moving"] == ["v_bell"]
    rows[1]["v_bell"] = ""
    assert settling.settling(rows)["moving"] == []
    assert settling.settling(rows[:1]) is None  # one point says nothing about settling


def test_sampled_result_takes_the_last_drift_points_sampled_evaluation(tmp_path):
    r = _job(
        str(tmp_path),
        "hybrid_pos_id3",
        1,
        [
            (0, _m(0.9, 0.8, 0.3, 0), _m(0.91, 0.81, 0.36, 1)),
            (1_600_000, _m(0.95, 0.9, 0.28, 0), _m(0.96, 0.92, 0.33, 1)),
        ],
    )
    out = settling.sampled_result(str(tmp_path), r)
    assert out["metrics"]["p_line"] == 0.96 and out["metrics"]["movement_time"] == 0.33
    assert out["metrics"]["u_triphasic"] == 1 and out["metrics"]["policy_steps"] == 3_000_000
    assert out["metrics"]["evaluation"]["action"] == "sampled"
    assert r["metrics"]["p_line"] == 0.5  # the deterministic result is not changed
    assert settling.sampled_result(str(tmp_path), dict(cell="hybrid_pos_id4", seed=0)) is None
