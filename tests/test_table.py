"""Tests of analysis.paper and analysis.table."""

import csv
import math

import numpy as np
import pytest

from analysis import metrics, paper, table


def test_paper_constants_and_values():
    assert paper.MODELS == ("baseline", "execution_noise", "optimality_principles", "hybrid")
    assert paper.REQUIREMENTS == ("pos", "pos_vel", "pos_vel_acc")
    assert paper.IDS == (2, 3, 4, 5)
    assert paper.METRICS == ("p_line", "v_bell", "u_triphasic", "R_F")
    assert paper.paper_value("p_line", "pos", "baseline", 5) == 1.0
    assert paper.paper_value("v_bell", "pos_vel_acc", "hybrid", 5) == 0.97
    assert paper.paper_value("v_bell", "pos", "hybrid", 3) is None
    assert paper.paper_value("u_triphasic", "pos-vel-acc", "baseline", 4) == 0
    assert paper.paper_value("R_F", "pos_vel", "optimality_principles") == 0.998
    assert paper.paper_value("R_F", "pos_vel", "optimality_principles", 3) == 0.998
    assert "two or three" in paper.paper_note("u_triphasic", "pos_vel_acc", "hybrid", 5)
    assert len(paper.paper_table()) == 3 * 16 * 3 + 12
    with pytest.raises(ValueError):
        paper.paper_value("p_line", "pos", "baseline", 6)
    with pytest.raises(ValueError):
        paper.paper_value("jerk", "pos", "baseline", 2)
    with pytest.raises(ValueError):
        paper.paper_value("p_line", "pos", "humans", 2)


def _results():
    ids = (2, 3, 4, 5)
    out = []
    for k in ids:  # hybrid pos_vel_acc: full row with exact Fitts line
        out.append(
            {
                "model": "hybrid",
                "requirement": "pos_vel_acc",
                "index_of_difficulty": k,
                "p_line": 0.981,
                "v_bell": 0.9,
                "u_triphasic": 1,
                "u_triphasic_pairs": 2 if k == 5 else 1,
                "movement_time": 0.3 + 0.1 * k,
                "p_line_std": 0.012,
                "n_seeds": 3,
            }
        )
    out.append(
        {
            "model": "baseline",
            "requirement": "pos",
            "index_of_difficulty": 2,
            "p_line": 0.95,
            "v_bell": float("nan"),
            "u_triphasic": 0,
            "movement_time": 0.4,
        }
    )
    out.append(
        {
            "model": "baseline",
            "requirement": "pos",
            "index_of_difficulty": 4,
            "p_line": 0.96,
            "v_bell": float("nan"),
            "u_triphasic": None,
            "movement_time": 0.5,
        }
    )
    return out


def test_format_cells():
    cells, notes = table.format_cells(_results())
    assert cells[("p_line", "pos_vel_acc", "hybrid", 2)] == "0.98±0.01 (0.95)"
    assert cells[("v_bell", "pos_vel_acc", "hybrid", 5)] == "0.90 (0.97)"
    assert cells[("u_triphasic", "pos_vel_acc", "hybrid", 5)] == "1* (1*)"
    assert cells[("u_triphasic", "pos_vel_acc", "hybrid", 3)] == "1 (1)"
    assert cells[("v_bell", "pos", "baseline", 2)] == "- (-)"
    assert cells[("u_triphasic", "pos", "baseline", 2)] == "0 (0)"
    assert ("u_triphasic", "pos", "baseline", 4) not in cells  # missing -> blank
    assert ("p_line", "pos", "baseline", 3) not in cells  # not run -> blank
    # R_F computed from the movement times: exact line -> 1.000
    r = metrics.fitts_correlation([2, 3, 4, 5], [0.5, 0.6, 0.7, 0.8])
    assert cells[("R_F", "pos_vel_acc", "hybrid", "all")] == f"{r:.3f} (0.929)" == "1.000 (0.929)"
    # baseline pos has only 2 IDs -> no R_F, with a note
    assert ("R_F", "pos", "baseline", "all") not in cells
    assert any("baseline, pos" in n and "need at least 3" in n for n in notes)


def test_build_and_write_table(tmp_path):
    results = _results()
    md, csv_path, long_path = table.write_table(
        results, tmp_path / "t.md", tmp_path / "t.csv", tmp_path / "long.csv"
    )
    text = md.read_text()
    assert "nan" not in text.lower()
    assert "| p_line | pos_vel_acc |" in text
    assert "0.98±0.01 (0.95)" in text and "- (-)" in text
    with csv_path.open() as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:3] == ["metric", "requirement", "baseline ID2"]
    assert len(header) == 2 + 16 and len(body) == 12
    assert [r[0] for r in body] == [m for m in paper.METRICS for _ in range(3)]
    col = header.index("hybrid ID5")
    row = next(r for r in body if r[:2] == ["v_bell", "pos_vel_acc"])
    assert row[col] == "0.90 (0.97)"
    row = next(r for r in body if r[:2] == ["R_F", "pos_vel_acc"])
    assert row[header.index("hybrid ID2")] == "1.000 (0.929)"
    assert row[header.index("hybrid ID3")] == ""
    assert row[header.index("baseline ID2")] == ""  # not run
    row = next(r for r in body if r[:2] == ["p_line", "pos"])
    assert row[header.index("baseline ID3")] == ""
    assert all("nan" not in c.lower() for r in rows for c in r)
    with long_path.open() as f:
        long_rows = list(csv.DictReader(f))
    rf = [r for r in long_rows if r["metric"] == "R_F"]
    assert len(rf) == 1 and float(rf[0]["ours"]) == pytest.approx(1.0)
    vb = next(r for r in long_rows if r["metric"] == "v_bell" and r["model"] == "baseline")
    assert vb["ours"] == "-" and vb["paper"] == "-"


def test_table_rejects_bad_results():
    with pytest.raises(ValueError, match="two results"):
        table.build_table(_results() + [_results()[0]])
    with pytest.raises(ValueError, match="model"):
        table.build_table([{"model": "x", "requirement": "pos", "index_of_difficulty": 2}])
    with pytest.raises(ValueError, match="index_of_difficulty"):
        table.build_table([{"model": "hybrid", "requirement": "pos"}])


def test_r_f_constant_movement_time_is_dash():
    results = [
        {
            "model": "baseline",
            "requirement": "pos_vel",
            "index_of_difficulty": k,
            "movement_time": 0.5,
        }
        for k in (2, 3, 4)
    ]
    cells, notes = table.format_cells(results)
    assert cells[("R_F", "pos_vel", "baseline", "all")] == "- (0.956)"
    assert any("undefined" in n for n in notes)
    results[0]["movement_time"] = math.nan
    cells, notes = table.format_cells(results)
    assert ("R_F", "pos_vel", "baseline", "all") not in cells
    assert np.all([("need at least 3" in n) for n in notes if "baseline, pos_vel" in n])


def test_not_converged_cells_show_no_value_and_leave_r_f():
    results = [
        {
            "model": "baseline",
            "requirement": "pos_vel",
            "index_of_difficulty": k,
            "p_line": 0.84,
            "v_bell": 0.7,
            "u_triphasic": 1,
            "u_triphasic_pairs": 2,
            "movement_time": 0.3 + 0.1 * k,
            "n_seeds": 3,
            "n_converged": n,
        }
        for k, n in ((2, 0), (3, 3), (4, 2), (5, 3))
    ]
    cells, notes = table.format_cells(results)
    paper_p = paper.paper_value("p_line", "pos_vel", "baseline", 2)
    assert cells[("p_line", "pos_vel", "baseline", 2)] == f"n/c ({paper_p:.2f})"
    assert cells[("u_triphasic", "pos_vel", "baseline", 2)].startswith("n/c (")
    assert cells[("p_line", "pos_vel", "baseline", 3)].startswith("0.84 (")
    assert cells[("p_line", "pos_vel", "baseline", 4)].startswith("0.84 [2/3] (")
    assert cells[("u_triphasic", "pos_vel", "baseline", 4)].startswith("1* [2/3] (")
    # R_F over the converged IDs 3, 4, 5 only (an exact line), with a note naming ID 2
    assert cells[("R_F", "pos_vel", "baseline", "all")].startswith("1.000 (")
    assert any("over IDs [3, 4, 5] only (not converged: IDs [2])." in n for n in notes)
    text = table.to_markdown(table.build_table(results))
    assert text.split("| p_line | pos_vel |")[1].split("|")[0].strip().startswith("n/c (")
    assert "n/c: no seed" in text


def test_compact_layout_fits_a_terminal():
    worst = []
    for model in paper.MODELS:
        for requirement in paper.REQUIREMENTS:
            for k in paper.IDS:
                worst.append(
                    {
                        "model": model,
                        "requirement": requirement,
                        "index_of_difficulty": k,
                        "p_line": -0.1234,
                        "v_bell": -0.5678,
                        "u_triphasic": 0.6667,
                        "u_triphasic_pairs": 2,
                        "movement_time": 0.3 + 0.1 * k + 0.01 * (k % 2),
                        "p_line_std": 0.11,
                        "n_seeds": 3,
                        "n_converged": 2,
                    }
                )
    full = table.to_markdown(table.build_table(worst))
    assert max(len(line) for line in full.splitlines()) > 400  # the paper's layout
    compact = table.to_compact_markdown(worst)
    lines = compact.splitlines()
    assert max(len(line) for line in lines) < table.COMPACT_WIDTH
    assert [line for line in lines if line.startswith("### ")] == [f"### {m}" for m in paper.MODELS]
    rows = [line for line in lines if line.startswith("| pos_vel_acc | v_bell")]
    assert len(rows) == 4 and "-0.57 [2/3] (" in rows[0] and "±" not in compact
    # every table line of one model has the same width (aligned columns)
    block = compact.split("### hybrid")[1].split("\n\n")[1].splitlines()
    assert len({len(line) for line in block}) == 1 and len(block) == 2 + 3 * 4
