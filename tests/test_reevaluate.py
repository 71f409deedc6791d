"""study.reevaluate: shipped agents re-evaluated with today's code, their metrics replaced
only where the old readings are reproduced.

The job uses study tests' 'tiny' preset with no learner updates (seconds)."""

import json

import pytest

from study import reevaluate, run
from tests.test_study import RUN

CELL = "baseline_pos_id2"


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """A results folder holding one finished job, published by the study runner."""
    root = tmp_path_factory.mktemp("reevaluate")
    results_dir = root / "results"
    run.run_study(root / "study", [CELL], results_dir=results_dir, **RUN)
    return results_dir


def _metrics_path(results_dir):
    return results_dir / CELL / "seed_0" / "evaluation" / "metrics.json"


@pytest.mark.slow
def test_a_reproduced_job_gains_the_new_readings_and_keeps_the_old(shipped):
    path = _metrics_path(shipped)
    before = json.loads(path.read_text())
    # An evaluation made before reach_time existed.
    old = {k: v for k, v in before.items() if k not in ("reach_time", "reach_time_std")}
    path.write_text(json.dumps(old))
    done = reevaluate.reevaluate(str(shipped), write=True, log=lambda _: None)
    assert [(d["job"], d["differences"], d["written"]) for d in done] == [
        (f"{CELL}/seed_0", {}, True)
    ]
    assert all(v <= reevaluate.CHECKED[k] for k, v in done[0]["changes"].items())
    after = json.loads(path.read_text())
    # The untrained agent never reaches the target: its reach time is null, as before.
    assert "reach_time" in after and after["reach_time"] == before["reach_time"]
    assert after["p_line"] == pytest.approx(before["p_line"], abs=reevaluate.CHECKED["p_line"])
    for key in ("u_triphasic", "success_rate", "movement_time"):
        assert after[key] == before[key]
    assert after["evaluation"] == before["evaluation"]  # the job's own settings, replayed


@pytest.mark.slow
def test_a_job_whose_readings_differ_keeps_its_files(shipped):
    path = _metrics_path(shipped)
    tampered = json.loads(path.read_text())
    tampered["p_line"] += 0.05
    del tampered["reach_time"]
    path.write_text(json.dumps(tampered))
    text = path.read_text()
    lines = []
    done = reevaluate.reevaluate(str(shipped), write=True, log=lines.append)
    assert list(done[0]["differences"]) == ["p_line"] and not done[0]["written"]
    assert path.read_text() == text
    assert "differs (p_line" in lines[0] and lines[0].endswith("kept")
    # Without write nothing is written, even where the readings are reproduced.
    tampered["p_line"] -= 0.05
    path.write_text(json.dumps(tampered))
    text = path.read_text()
    done = reevaluate.reevaluate(str(shipped), log=lambda _: None)
    assert done[0]["differences"] == {} and not done[0]["written"]
    assert path.read_text() == text
    # Only the cells asked for are replayed.
    assert reevaluate.reevaluate(str(shipped), ["hybrid_*"], write=True) == []


def test_differences_bound_each_reading_and_count_nan_as_equal():
    old = dict(p_line=0.9, v_bell=float("nan"), u_triphasic=1, movement_time=0.3)
    assert reevaluate.differences(old, dict(old, p_line=0.9 + 1e-4)) == {}
    assert reevaluate.changes(old, dict(old, p_line=0.9 + 1e-4))["p_line"] == pytest.approx(1e-4)
    assert reevaluate.changes(old, dict(old, p_line=float("nan")))["p_line"] == float("inf")
    assert reevaluate.differences(old, dict(old, v_bell=0.5)) == {"v_bell": (old["v_bell"], 0.5)}
    assert reevaluate.differences(old, dict(old, u_triphasic=0)) == {"u_triphasic": (1.0, 0.0)}
    assert set(reevaluate.differences(old, dict(old, movement_time=0.302))) == {"movement_time"}


def test_the_command_names_a_missing_folder(tmp_path, capsys):
    with pytest.raises(SystemExit):
        reevaluate.main(["--study_dir", str(tmp_path / "nowhere")])
    assert "is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        reevaluate.main(["--study_dir", str(tmp_path)])
    assert "no finished job" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        reevaluate.main(["--study_dir", str(tmp_path), "--cells", "baseline_pos_id9"])
    err = capsys.readouterr().err
    assert "match no cell" in err and "baseline_pos_id2" in err  # names the valid cells
