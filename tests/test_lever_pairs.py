"""tools/lever_pairs.py: a lever's paired-seed effect on movement against the seed spread."""

import importlib.util
import os

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "lever_pairs", os.path.join(os.path.dirname(__file__), "..", "tools", "lever_pairs.py")
)
lever_pairs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(lever_pairs)

HEADER = "step,steps_after_convergence,action,p_line,v_bell,u_triphasic,movement_time\n"


def _run(root, name, v_bell, u_triphasic, mt=0.33):
    os.makedirs(root / name)
    rows = [
        f"3000000,1600000,deterministic,0.98,{v_bell},{u_triphasic},{mt}",
        f"3000000,1600000,sampled,0.97,0.5,0,{mt}",
        f"1400000,0,deterministic,0.9,0.9,1,0.4",
    ]
    (root / name / "drift.csv").write_text(HEADER + "".join(r + "\n" for r in rows))
    return str(root / name)


def test_a_paired_difference_is_read_against_the_seed_spread(tmp_path, capsys):
    # v_bell: A 0.83, 0.84, 0.82 against B 0.90, 0.89, 0.91: paired differences -0.07, -0.05,
    # -0.09 (mean -0.07, SD 0.02, CI 4.303 * 0.02 / sqrt(3) = 0.0497); seed SDs 0.01 / 0.01.
    a = [
        _run(tmp_path, f"a{s}", v, t) for s, (v, t) in enumerate([(0.83, 1), (0.84, 1), (0.82, 0)])
    ]
    b = [
        _run(tmp_path, f"b{s}", v, t) for s, (v, t) in enumerate([(0.90, 1), (0.89, 0), (0.91, 0)])
    ]
    result = lever_pairs.compare(
        [lever_pairs.point(r, 1600000, "deterministic") for r in a],
        [lever_pairs.point(r, 1600000, "deterministic") for r in b],
    )
    v = result["v_bell"]
    assert v["mean"] == pytest.approx(-0.07)
    assert v["ci"] == pytest.approx(4.3027 * 0.02 / 3**0.5, rel=1e-3)
    assert v["sd_a"] == pytest.approx(0.01) and v["beyond"]
    # p_line and MT are equal in every pair: no difference.
    assert result["p_line"]["mean"] == 0 and not result["p_line"]["beyond"]
    assert result["u_triphasic"] == dict(a=2, b=1, disagree=1, n=3)
    lever_pairs.main(["--a", *a, "--b", *b])
    out = capsys.readouterr().out
    assert "| v_bell | 0.830, 0.840, 0.820 | 0.900, 0.890, 0.910 |" in out
    assert "-0.070 ± 0.050 | 0.010 / 0.010 | yes |" in out
    assert "| u_triphasic | 2 of 3 | 1 of 3 | 1 of 3 pairs disagree |" in out


def test_two_pairs_mark_nothing_and_a_missing_point_is_named(tmp_path, capsys):
    a = [_run(tmp_path, f"a{s}", 0.8 + s / 100, 1) for s in range(2)]
    b = [_run(tmp_path, f"b{s}", 0.9 + s / 100, 1) for s in range(2)]
    lever_pairs.main(["--a", *a, "--b", *b])
    assert "- (fewer than 3 pairs)" in capsys.readouterr().out
    with pytest.raises(
        SystemExit, match=r"no deterministic drift point at \+800000 steps; it has \[0, 1600000\]"
    ):
        lever_pairs.main(["--a", a[0], "--b", b[0], "--after", "800000"])
    with pytest.raises(SystemExit):
        lever_pairs.main(["--a", *a, "--b", b[0]])


def test_the_same_runs_at_two_drift_points_give_the_drift_after_the_stop(tmp_path, capsys):
    # Each run's v_bell at +1.6M against its own reading at convergence (+0): 0.83 - 0.9,
    # 0.84 - 0.9, 0.85 - 0.9, so the drift is -0.06 on average.
    runs = [_run(tmp_path, f"r{s}", 0.83 + s / 100, 1) for s in range(3)]
    lever_pairs.main(["--a", *runs, "--b", *runs, "--after", "1600000", "--after_b", "0"])
    out = capsys.readouterr().out
    assert "| v_bell | 0.830, 0.840, 0.850 | 0.900, 0.900, 0.900 | -0.070, -0.060, -0.050 |" in out
    assert "| u_triphasic | 3 of 3 | 3 of 3 | 0 of 3 pairs disagree |" in out


def test_arm_b_can_be_read_with_another_action(tmp_path, capsys):
    # B's runs carry an executed_mean row (another learner read with A's deterministic
    # action); --action_b picks it, while A keeps its own deterministic rows.
    a = [_run(tmp_path, f"a{s}", 0.83, 1) for s in range(3)]
    b = []
    for s in range(3):
        run = _run(tmp_path, f"b{s}", 0.70, 0)
        with open(os.path.join(run, "drift.csv"), "a") as f:
            f.write(f"1800000,400000,executed_mean,0.99,{0.80 + s / 100},1,0.32\n")
        b.append(run)
    lever_pairs.main(
        ["--a", *a, "--b", *b, "--after", "1600000", "--after_b", "400000"]
        + ["--action_b", "executed_mean"]
    )
    out = capsys.readouterr().out
    assert "| v_bell | 0.830, 0.830, 0.830 | 0.800, 0.810, 0.820 |" in out
    assert "| u_triphasic | 3 of 3 | 3 of 3 | 0 of 3 pairs disagree |" in out
    with pytest.raises(SystemExit, match="no sampled drift point at \\+400000"):
        lever_pairs.main(
            ["--a", *a, "--b", *b, "--after", "1600000", "--after_b", "400000"]
            + ["--action_b", "sampled"]
        )
