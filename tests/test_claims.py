"""analysis.claims: the paper's claims on its own Table I, and verdicts with seed uncertainty
on hand-made studies whose answers are known."""

import numpy as np
import pytest

from analysis import claims

# On the paper's own Table I, under the readings of analysis.claims.  Three claims of its text
# are contradicted by its table:
# - R1: hybrid x pos_vel_acc has the worst R_F of all 12 combinations (0.929) and a middling
#   p_line; its mean rank over the four metrics is 7.25, execution_noise x pos_vel's 3.25.
# - P1: for execution noise, pos_vel_acc has the best p_line at IDs 4 and 5 only (2 of 4):
#   0.98 against 0.99 at ID 2, 0.99 against 1.00 at ID 3.
# - P3: at ID 5 the mean p_line over models is 0.983 (pos), 0.975 (pos_vel), 0.990
#   (pos_vel_acc): straighter with pos_vel_acc, but not progressively.
# The table lacks what V3, T2, T3, F3, D3 and D4 need (figure data): not run.
PAPER_TABLE_VERDICTS = dict(
    R1="fails",
    R2="holds",
    R3="holds",
    R4="holds",
    P1="fails",
    P2="holds",
    P3="fails",
    P4="holds",
    V1="holds",
    V2="holds",
    V3="not run",
    T1="holds",
    T2="not run",
    T3="not run",
    F1="holds",
    F2="holds",
    F3="not run",
    F4="holds",
    D1="holds",
    D2="holds",
    D3="not run",
    D4="not run",
    D5="holds",
    D6="holds",
    D7="holds",
)


def test_every_claim_on_the_papers_own_table():
    verdicts = {v.claim.id: v.status for v in claims.judge_all(claims.from_paper_table())}
    assert verdicts == PAPER_TABLE_VERDICTS
    assert [c.id for c in claims.CLAIMS] == list(PAPER_TABLE_VERDICTS)


def _agent(cell, seed, **metrics):
    return dict(cell=cell, seed=seed, metrics=metrics)


def _study(values, cell="baseline_pos_vel_id2", metric="p_line"):
    return claims.from_results([_agent(cell, s, **{metric: v}) for s, v in enumerate(values)])


def _verdict(claim_id, samples):
    (claim,) = [c for c in claims.CLAIMS if c.id == claim_id]
    return claims.judge(claim, samples, replicates=400)


def test_holds_fails_undecided_and_not_run_with_the_seed_spread():
    clear = _verdict("P4", _study([0.97, 0.98, 0.96]))
    assert clear.status == "holds" and clear.support >= 0.95
    assert (clear.cells, clear.seeds) == (1, 3)
    assert _verdict("P4", _study([0.80, 0.82, 0.81])).status == "fails"
    close = _verdict("P4", _study([0.88, 0.93, 0.91]))  # mean 0.907, sd 0.025: too close
    assert close.status == "undecided" and 0.05 < close.support < 0.95
    assert close.seeds_needed.startswith("about") or close.seeds_needed.startswith(">")
    # The margin is 0.0067 and the seed SD 0.025: ~ (1.645 * 0.025 / 0.0067)^2 = 38 seeds.
    needed = int(close.seeds_needed.split()[-1])
    assert 20 <= needed <= 100
    assert _verdict("P4", claims.from_results([])).status == "not run"


def test_a_verdict_counts_the_cells_and_agents_its_claim_read():
    # Two pos_vel seeds and one pos seed: R4 reads only pos cells, P4 every cell.
    samples = claims.from_results(
        [
            _agent("baseline_pos_vel_id2", 0, p_line=0.95, v_bell=0.9),
            _agent("baseline_pos_vel_id2", 1, p_line=0.96, v_bell=0.9),
            _agent("baseline_pos_id2", 0, p_line=0.97, v_bell=float("nan")),
        ]
    )
    r4, p4 = _verdict("R4", samples), _verdict("P4", samples)
    assert (r4.cells, r4.seeds) == (1, 1)
    assert (p4.cells, p4.seeds) == (2, 3)
    assert "needs" in _verdict("V2", _study([0.97, 0.98, 0.96])).evidence


def test_one_seed_per_cell_is_never_a_result():
    one = _verdict("P4", _study([0.97]))
    assert one.status == "undecided" and "one seed per cell" in one.evidence
    # ... unless another cell measures the spread: it is pooled.
    samples = claims.from_results(
        [_agent("baseline_pos_vel_id2", 0, p_line=0.97)]
        + [_agent("hybrid_pos_vel_id2", s, p_line=v) for s, v in enumerate([0.96, 0.97, 0.98])]
    )
    assert _verdict("P4", samples).status == "holds"


def test_binary_readings_use_the_seed_counts():
    def study(tri_vel, tri_acc):
        agents = [_agent("hybrid_pos_vel_id3", s, u_triphasic=v) for s, v in enumerate(tri_vel)]
        agents += [
            _agent("hybrid_pos_vel_acc_id3", s, u_triphasic=v) for s, v in enumerate(tri_acc)
        ]
        return claims.from_results(agents)

    # "Can emerge" is a counting claim: one triphasic agent per requirement shows it.
    assert _verdict("D6", study([0, 0, 1], [1, 0, 0])).status == "holds"
    assert _verdict("D6", study([0, 0, 0], [1, 1, 1])).status == "fails"
    # Elsewhere a cell's share of triphasic seeds is resampled from its count (Jeffreys).
    view, unknown = claims.replicate_view(
        study([1, 1, 1], [0, 0, 0]), np.random.default_rng(0), 20000
    )
    assert unknown == []
    every, none = (
        view.v("u_triphasic", "hybrid", "pos_vel", 3),
        view.v("u_triphasic", "hybrid", "pos_vel_acc", 3),
    )
    assert every.mean() == pytest.approx(3.5 / 4, abs=0.01)
    assert none.mean() == pytest.approx(0.5 / 4, abs=0.01) and none.min() > 0


def test_a_cells_replicates_do_not_depend_on_the_other_cells():
    one = [_agent("baseline_pos_vel_id2", s, p_line=v) for s, v in enumerate((0.97, 0.95, 0.99))]
    other = [_agent("hybrid_pos_vel_acc_id5", 0, v_bell=0.9)]

    def draws(agents):
        view, _ = claims.replicate_view(claims.from_results(agents), np.random.default_rng(0), 500)
        return view.v("p_line", "baseline", "pos_vel", 2)

    alone = draws(one)
    assert alone.std() > 0
    np.testing.assert_array_equal(alone, draws(one + other))
    np.testing.assert_array_equal(alone, draws(other + one))


def test_r_f_from_movement_times_with_their_spread():
    agents = []
    for i, mt in zip((2, 3, 4, 5), (0.40, 0.45, 0.50, 0.56)):
        for s, noise in enumerate((-0.005, 0.0, 0.005)):
            agents.append(_agent(f"hybrid_pos_vel_id{i}", s, movement_time=mt + noise))
    view = claims.point_view(claims.from_results(agents))
    assert view.r_f("hybrid", "pos_vel")[0] == pytest.approx(
        np.corrcoef([2, 3, 4, 5], [0.40, 0.45, 0.50, 0.56])[0, 1]
    )
    assert _verdict("F4", claims.from_results(agents)).status == "holds"
    assert np.isnan(view.r_f("hybrid", "pos")[0])


def test_rankings_on_a_hand_made_table():
    agents = []
    for req, values in (
        ("pos", (0.90, 0.99)),
        ("pos_vel", (0.95, 0.95)),
        ("pos_vel_acc", (0.99, 0.96)),
    ):
        for i, v in zip((2, 3), values):
            agents.append(_agent(f"baseline_{req}_id{i}", 0, p_line=v))
    ours = claims.rankings(claims.from_results(agents))
    assert ours["best_requirement"][("p_line", "baseline", 2)] == ("pos_vel_acc",)
    assert ours["best_requirement"][("p_line", "baseline", 3)] == ("pos",)
    assert ours["best_id"][("p_line", "baseline", "pos")] == (3,)
    assert ours["best_id"][("p_line", "baseline", "pos_vel")] == (2, 3)  # a tie
    theirs = claims.rankings(claims.from_paper_table())
    # Table I: baseline ID 2 best pos_vel_acc (1.00), ID 3 pos_vel_acc (0.98).
    assert theirs["best_requirement"][("p_line", "baseline", 2)] == ("pos_vel_acc",)
    agree, compared, differ = claims.compare_rankings(ours, theirs)["best_requirement"]
    assert (agree, compared) == (1, 2) and differ == [
        "p_line baseline 3: ours pos, paper pos_vel_acc"
    ]


def test_tolerances_from_the_pos_agents():
    agents = [
        _agent("baseline_pos_id2", 0, hand_speed_peak_max=2.4, hand_acceleration_peak_max=30.0),
        _agent("hybrid_pos_id5", 1, hand_speed_peak_max=3.0, hand_acceleration_peak_max=25.0),
        _agent("hybrid_pos_vel_id5", 1, hand_speed_peak_max=9.0, hand_acceleration_peak_max=90.0),
    ]
    out = claims.tolerances(agents)
    assert out["agents"] == 2
    assert out["v_tol"] == pytest.approx(0.30) and out["a_tol"] == pytest.approx(3.0)
    assert claims.tolerances(agents[2:]) is None


def _table_with(changes):
    """The paper's Table I as exact samples with some cell values replaced:
    {(metric, model, requirement, ID): value}."""
    samples = claims.from_paper_table()
    for (metric, model, req, index), value in changes.items():
        samples.cells[(model, req, index)][metric] = np.array([value], float)
    return samples


@pytest.mark.parametrize(
    "claim_id, changes",
    [
        # The headline: hybrid pos_vel_acc no longer leads at ID 4.
        ("V2", {("v_bell", "baseline", "pos_vel_acc", 4): 0.99}),
        # A crooked path somewhere.
        ("P4", {("p_line", "hybrid", "pos", 3): 0.85}),
        # v_bell falling with ID in every group.
        (
            "R2",
            {
                ("v_bell", m, q, i): 1.0 - 0.05 * i
                for m in claims.MODELS
                for q in ("pos_vel", "pos_vel_acc")
                for i in claims.IDS
            },
        ),
        # pos wins the triphasic pattern for the hybrid model at three IDs.
        (
            "T1",
            {
                k: v
                for i in (2, 3, 4)
                for k, v in (
                    (("u_triphasic", "hybrid", "pos", i), 1),
                    (("u_triphasic", "hybrid", "pos_vel", i), 0),
                    (("u_triphasic", "hybrid", "pos_vel_acc", i), 0),
                )
            },
        ),
        # No triphasic pos_vel cell anywhere.
        (
            "D6",
            {("u_triphasic", m, "pos_vel", i): 0 for m in claims.MODELS for i in claims.IDS},
        ),
        # One hybrid pos_vel v_bell too low: hybrid is no longer best at 3 of 4 IDs there.
        ("D2", {("v_bell", "hybrid", "pos_vel", 2): 0.5}),
    ],
)
def test_a_claim_that_holds_on_table_i_fails_when_its_cells_say_otherwise(claim_id, changes):
    (claim,) = [c for c in claims.CLAIMS if c.id == claim_id]
    assert claims.judge(claim, claims.from_paper_table()).status == "holds"
    assert claims.judge(claim, _table_with(changes)).status == "fails"


def test_the_r_f_claims_follow_the_tables_r_f():
    samples = claims.from_paper_table()
    samples.r_f[("hybrid", "pos_vel")] = 0.85  # below F4's 0.9, and no longer hybrid's best
    verdicts = {v.claim.id: v.status for v in claims.judge_all(samples)}
    assert verdicts["F4"] == "fails" and verdicts["F1"] == "fails"
    assert verdicts["F2"] == "holds"  # optimality principles still leads on average


def test_the_most_realistic_combination_is_only_ranked_among_all_twelve():
    # hybrid pos_vel_acc beside one other whole group: ranking among the two would answer
    # another question than the paper's "of the 12", so the claim waits for all of them.
    agents = []
    for model, req in (("hybrid", "pos_vel_acc"), ("baseline", "pos_vel")):
        for k in (2, 3, 4, 5):
            for s in range(3):
                agents.append(
                    _agent(f"{model}_{req}_id{k}", s, p_line=0.95, v_bell=0.9, u_triphasic=1)
                )
    verdict = _verdict("R1", claims.from_results(agents))
    assert verdict.status == "not run"
    assert "all 12 model x requirement combinations at all 4 IDs (has 2)" in verdict.evidence


def test_a_claim_about_every_id_needs_the_majority_of_ids():
    def at_ids(ids, hybrid, other):
        return claims.from_results(
            [
                _agent(f"{m}_pos_vel_acc_id{i}", s, v_bell=v)
                for i in ids
                for m, values in (("hybrid", hybrid), ("optimality_principles", other))
                for s, v in enumerate(values)
            ]
        )

    # One ID, level or clearly behind: "across all difficulty indices" is not judged yet.
    for hybrid, other in (([0.970, 0.953, 0.953], [0.948, 0.972, 0.946]), ([0.8] * 3, [0.95] * 3)):
        one = _verdict("V2", at_ids([5], hybrid, other))
        assert one.status == "not run" and "has 1" in one.evidence
    # Three IDs: judged on them.
    behind = _verdict("V2", at_ids([3, 4, 5], [0.80, 0.81, 0.79], [0.95, 0.96, 0.94]))
    assert behind.status == "fails" and "only 3 of 4 IDs" in behind.evidence
    ahead = _verdict("V2", at_ids([3, 4, 5], [0.95, 0.96, 0.94], [0.80, 0.81, 0.79]))
    assert ahead.status == "holds"


def test_movement_time_spread_of_repeated_identical_rollouts_decides_nothing():
    # Deterministic rollouts of a noiseless model are one movement repeated: their MT SD is a
    # float-rounding residue (1e-16 s), ordered by chance; F3 must not be judged on it.
    def study(sd_by_req):
        return claims.from_results(
            [
                _agent(f"optimality_principles_{q}_id{i}", s, movement_time_std=sd * (1 + 0.1 * s))
                for q, sd in sd_by_req.items()
                for i in (2, 3)
                for s in range(3)
            ]
        )

    residue = _verdict("F3", study(dict(pos=5.5e-17, pos_vel=1.1e-16, pos_vel_acc=2.2e-16)))
    assert residue.status == "not run" and "same movement" in residue.evidence
    measured = study(dict(pos=0.01, pos_vel=0.03, pos_vel_acc=0.06))
    assert _verdict("F3", measured).status == "holds"
    reversed_ = study(dict(pos=0.06, pos_vel=0.03, pos_vel_acc=0.01))
    assert _verdict("F3", reversed_).status == "fails"


def test_t2_names_the_requirements_without_a_triphasic_pair():
    def pairs(s, b, e):
        return dict(S=s, B=b, E=e)

    samples = claims.from_results(
        [
            _agent("hybrid_pos_id5", 0, u_triphasic_per_pair=pairs(False, False, False)),
            _agent("hybrid_pos_vel_id5", 0, u_triphasic_per_pair=pairs(False, False, True)),
            _agent("hybrid_pos_vel_acc_id5", 0, u_triphasic_per_pair=pairs(True, False, True)),
        ]
    )
    verdict = _verdict("T2", samples)
    assert "pos: none; pos_vel: E; pos_vel_acc: S, E" in verdict.evidence
