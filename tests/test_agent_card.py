"""The agent card: one agent's evaluation drawn beside the paper's values for its cell."""

import json
import os

import numpy as np
import pytest

import arm_suite
from analysis import agent_card, paper
from analysis.evaluate import write_profiles


class _Rollouts:
    success = np.array([True, True, False])
    movement_time = np.array([0.30, 0.32, 0.0])


def _evaluated_run(root, p_line=0.987):
    P = 100
    s = np.linspace(0.0, 1.0, P)[:, None]
    start = np.asarray(tuple(arm_suite.START_HAND) + (0.0,))[:3]
    target = np.asarray(arm_suite.EVALUATION_TARGET)
    path = start + s * (target - start)
    t = np.linspace(0.0, 1.0, P)
    speed = 2.0 * np.exp(-0.5 * ((t - 0.5) / 0.15) ** 2)
    activation = np.tile(0.1 + 0.5 * t[:, None] * (1 - t[:, None]), (1, 6))
    evaluation = os.path.join(root, "evaluation")
    os.makedirs(evaluation)
    write_profiles(
        os.path.join(evaluation, "profiles.npz"),
        dict(mean_hand_position=path, mean_speed=speed, mean_activation=activation),
        _Rollouts,
    )
    result = dict(
        env="hybrid_pos_vel_id3",
        model="hybrid",
        requirement="pos_vel",
        index_of_difficulty=3,
        p_line=p_line,
        v_bell=0.912,
        u_triphasic=1,
        movement_time=0.31,
        u_triphasic_sequence={"S": "F-E", "B": "F-E", "E": "F-E-F"},
    )
    with open(os.path.join(evaluation, "metrics.json"), "w") as f:
        json.dump(result, f)
    return result


def test_caption_puts_the_agent_beside_table_one():
    result = dict(
        env="hybrid_pos_vel_id3",
        model="hybrid",
        requirement="pos_vel",
        index_of_difficulty=3,
        p_line=0.9871,
        v_bell=None,
        u_triphasic=0,
        movement_time=0.4,
    )
    text = agent_card.caption(result)
    theirs = paper.paper_value("p_line", "pos_vel", "hybrid", 3)
    assert f"p_line 0.987 (paper {theirs:.3f})" in text
    assert "v_bell - (paper" in text  # an invalid metric is a dash, not 'None' or 'nan'
    assert "u_triphasic 0 (paper" in text and "MT 0.40 s" in text


def test_card_is_drawn_from_the_shipped_files(tmp_path):
    _evaluated_run(str(tmp_path))
    out = agent_card.write_card(str(tmp_path), str(tmp_path / "figs" / "card.png"))
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(out) > 20_000  # three drawn panels, not an empty canvas


def test_a_run_without_profiles_says_what_is_missing_and_how_to_make_it(tmp_path):
    _evaluated_run(str(tmp_path))
    os.remove(tmp_path / "evaluation" / "profiles.npz")
    with pytest.raises(ValueError, match=r"profiles\.npz.*analysis\.evaluate --workdir"):
        agent_card.write_card(str(tmp_path), str(tmp_path / "card.png"))


def test_a_second_agent_of_the_same_cell_is_drawn_into_the_same_panels(tmp_path):
    _evaluated_run(str(tmp_path / "a"))
    _evaluated_run(str(tmp_path / "b"), p_line=0.912)
    result, profiles = agent_card.read_evaluation(str(tmp_path / "a"))
    other = agent_card.read_evaluation(str(tmp_path / "b"))
    fig = agent_card.agent_card_figure(
        result, profiles, compare=("paper learner",) + other, label="study learner"
    )
    ax_path, ax_speed, ax_muscle = fig.axes
    # one more line per panel (two per muscle pair); both agents named with their metrics
    assert len(ax_speed.get_lines()) == 3  # both means and the first agent's Gaussian fit
    assert len(ax_muscle.get_lines()) == 12
    title = fig._suptitle.get_text()
    assert (
        "study learner: p_line 0.987" in title and "paper learner (dotted): p_line 0.912" in title
    )
    out = agent_card.write_card(
        str(tmp_path / "a"), str(tmp_path / "pair.png"), compare=str(tmp_path / "b")
    )
    assert os.path.getsize(out) > 20_000


def test_comparing_runs_of_different_cells_is_refused(tmp_path):
    _evaluated_run(str(tmp_path / "a"))
    _evaluated_run(str(tmp_path / "b"))
    metrics_path = tmp_path / "b" / "evaluation" / "metrics.json"
    other = json.loads(metrics_path.read_text())
    metrics_path.write_text(json.dumps(dict(other, env="hybrid_pos_vel_id4")))
    with pytest.raises(ValueError, match="same cell.*hybrid_pos_vel_id3.*hybrid_pos_vel_id4"):
        agent_card.write_card(
            str(tmp_path / "a"), str(tmp_path / "c.png"), compare=str(tmp_path / "b")
        )


def test_a_single_card_names_its_curves_not_its_workdir(tmp_path):
    # write_card passes the workdir as the agent's label; without --compare the legends keep
    # naming the curves.
    _evaluated_run(str(tmp_path))
    result, profiles = agent_card.read_evaluation(str(tmp_path))
    fig = agent_card.agent_card_figure(result, profiles, label=str(tmp_path))
    ax_path, ax_speed, _ = fig.axes
    assert ax_path.get_legend_handles_labels()[1][0] == "mean hand path"
    assert ax_speed.get_legend_handles_labels()[1][0] == "mean hand speed"
    assert str(tmp_path) not in fig._suptitle.get_text()
