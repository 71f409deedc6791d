"""analysis.study_figures: the paper's composite figures from a small synthetic study."""

import os

import numpy as np
import pytest

import arm_suite
from analysis import study_figures
from analysis.evaluate import PROFILES_FILE
from tests.test_figures import PNG_MAGIC


def _profile(workdir, rng, peak=0.4):
    t = np.linspace(0, 1, 100)
    start = np.array(arm_suite.START_HAND)[:2]
    target = np.array(arm_suite.EVALUATION_TARGET)[:2]
    path = start + (target - start) * (t * t * (3 - 2 * t))[:, None]
    speed = np.exp(-((t - peak) ** 2) / (2 * 0.15**2))
    act = np.stack([np.exp(-((t - c) ** 2) / 0.01) for c in (0.2, 0.5, 0.3, 0.6, 0.25, 0.55)], 1)
    act[:, 0] += 0.6 * np.exp(-((t - 0.8) ** 2) / 0.01)
    os.makedirs(os.path.join(workdir, "evaluation"), exist_ok=True)
    np.savez(
        os.path.join(workdir, "evaluation", PROFILES_FILE),
        mean_hand_position=path,
        mean_speed=speed,
        mean_activation=act,
        movement_time=0.4 + 0.02 * rng.standard_normal(50),
    )


@pytest.mark.slow
def test_every_figure_from_a_partial_synthetic_study(tmp_path):
    rng = np.random.default_rng(0)
    results = []
    cells = [f"hybrid_{req}_id{i}" for req in ("pos", "pos_vel", "pos_vel_acc") for i in (2, 3, 5)]
    cells += ["baseline_pos_vel_acc_id5"]  # other models at ID 5 are missing
    for cell in cells:
        for seed in (0, 1):
            workdir = tmp_path / cell / f"seed_{seed}"
            _profile(str(workdir), rng)
            index = arm_suite.parse_name(cell)["index_of_difficulty"]
            results.append(
                dict(
                    cell=cell,
                    seed=seed,
                    metrics=dict(
                        movement_time=0.2 + 0.08 * index + 0.01 * seed,
                        movement_time_std=0.02,
                        u_triphasic_third_phase=dict(S=None, B=None, E=0.1 + 0.03 * index),
                    ),
                )
            )
    drawn = study_figures.draw_all(
        str(tmp_path), results, log=lambda m: (_ for _ in ()).throw(AssertionError(m))
    )
    assert [p for p, _ in drawn] == [
        os.path.join("figures", name) for name, _, _ in study_figures.FIGURES
    ]
    for rel, caption in drawn:
        with open(tmp_path / rel, "rb") as f:
            assert f.read(8) == PNG_MAGIC, rel
        assert caption.startswith("Fig.")
    agents = study_figures.Agents(str(tmp_path), results)
    fig = study_figures.fig3_speed_profiles(agents)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert sum("missing" in t for t in texts) == 2  # execution noise, optimality principles
    labels = [
        t.get_text()
        for ax in fig.axes
        for t in (ax.get_legend().get_texts() if ax.get_legend() else [])
    ]
    assert any(label.startswith("Gaussian, R^2") for label in labels)
    fig = study_figures.fig6_fitts(agents)
    hybrid = fig.axes[3]
    legend = [t.get_text() for t in hybrid.get_legend().get_texts()]
    assert any("R_F" in t for t in legend)  # three IDs: the Fitts line and R_F are drawn
    assert hybrid.get_xlabel() == "index of difficulty (bits)"
    assert fig.axes[0].get_ylabel() == "movement time (s)"
