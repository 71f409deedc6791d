"""tools/drift_pairs.py: two runs' drift points side by side."""

import importlib.util
import os

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "drift_pairs", os.path.join(os.path.dirname(__file__), "..", "tools", "drift_pairs.py")
)
drift_pairs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(drift_pairs)

HEADER = "step,steps_after_convergence,action,p_line,v_bell,u_triphasic,u_triphasic_sequence,movement_time\n"


def _drift(root, name, rows):
    os.makedirs(root / name)
    (root / name / "drift.csv").write_text(HEADER + "".join(r + "\n" for r in rows))
    return str(root / name)


def test_points_of_either_run_are_joined_on_steps_after_convergence(tmp_path, capsys):
    a = _drift(
        tmp_path,
        "a",
        [
            "1400000,0,deterministic,0.9751,,0,S F / B F / E F-E,0.349",
            "1400000,0,sampled,0.5,,1,S F,0.9",
            "3000000,1600000,deterministic,0.993,0.8,1,S F / B F-E / E F-E-F,0.28",
        ],
    )
    b = _drift(tmp_path, "b", ["1500000,0,deterministic,0.899,,1,S F / B F-E-F / E F-E,0.3"])
    drift_pairs.main([a, b])
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == (
        "| +0M | 0.975 / 0.899 | - / - | 0.35 / 0.30 "
        "| 0 (S F / B F / E F-E) / 1 (S F / B F-E-F / E F-E) |"
    )
    assert (
        lines[3] == "| +1.6M | 0.993 / - | 0.800 / - | 0.28 / - | 1 (S F / B F-E / E F-E-F) / - |"
    )
    assert len(lines) == 4


def test_a_run_without_drift_is_named(tmp_path):
    with pytest.raises(SystemExit, match="has no drift.csv"):
        drift_pairs.main([str(tmp_path), str(tmp_path)])
