"""tools/pattern_checks.py: every reading of u_triphasic per seed and drift point."""

import importlib.util
import os

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "pattern_checks", os.path.join(os.path.dirname(__file__), "..", "tools", "pattern_checks.py")
)
pattern_checks = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(pattern_checks)

HEADER = (
    "step,steps_after_convergence,action,p_line,v_bell,u_triphasic,u_triphasic_sequence,"
    "u_triphasic_slopes,u_triphasic_rollout_fraction,movement_time\n"
)


def _drift(root, name, rows):
    os.makedirs(root / name)
    (root / name / "drift.csv").write_text(HEADER + "".join(r + "\n" for r in rows))
    return str(root / name)


def test_each_reading_per_point_and_the_stop_per_seed(tmp_path, capsys):
    a = _drift(
        tmp_path,
        "seed_0",
        [
            "3000000,0,deterministic,0.9,0.8,1,S F-E-F / B F-E-F / E F-E,1,0.95,0.6",
            "3000000,0,sampled,0.9,0.8,0,S F,0,0.5,0.7",
            "4600000,1600000,deterministic,0.986,0.9701,0,S F-E / B F-E / E E-F,0,0.991,0.58",
            "4600000,1600000,sampled,0.99,0.96,1,S F-E-F / B F-E-F / E F,0,0.723,0.61",
        ],
    )
    b = _drift(
        tmp_path,
        "seed_1",
        [
            "3500000,0,deterministic,0.9,0.8,0,S F,0,0.1,0.7",
            "3500000,0,sampled,0.9,0.8,0,S F,0,0.2,0.7",
        ],
    )
    pattern_checks.main([a, b])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| reading | seed_0 | seed_1 |"
    # The stop is each run's own last point: seed_1 was read at convergence only.
    assert lines[2] == (
        "| mean activation, deterministic, at +0 / +1.6 M "
        "| 1 / 0 (S F-E / B F-E / E E-F) | 0 (S F) |"
    )
    assert lines[3] == (
        "| mean activation, sampled, at +0 / +1.6 M | 0 / 1 (S F-E-F / B F-E-F / E F) | 0 (S F) |"
    )
    assert lines[4] == "| slope reading, deterministic, same points | 1 / 0 | 0 |"
    assert lines[6] == (
        "| share of rollouts triphasic one by one, deterministic, at the stop | 0.99 | 0.10 |"
    )
    assert lines[7] == (
        "| share of rollouts triphasic one by one, sampled, at the stop | 0.72 | 0.20 |"
    )
    assert lines[8] == (
        "| p_line / v_bell / MT (s) at the stop, deterministic | 0.986 / 0.970 / 0.58 "
        "| 0.900 / 0.800 / 0.70 |"
    )


def test_runs_without_both_actions_are_named(tmp_path):
    with pytest.raises(SystemExit, match="has no drift.csv"):
        pattern_checks.main([str(tmp_path)])
    only = _drift(tmp_path, "s", ["1,0,deterministic,0.9,0.8,0,S F,0,0.1,0.7"])
    with pytest.raises(SystemExit, match="no sampled rows"):
        pattern_checks.main([only])
