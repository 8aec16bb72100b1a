"""The sweep ranking protocol's scoring (``benchmarks/sweep_model_ranking.py``): the pick, the
AUC, the rank of the first success and the n/a rule, with the heuristic (candidate 0) left out."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from benchmarks.sweep_model_ranking import (
    auc_or_reason,
    ensemble_costs,
    first_success_rank,
    model_pick,
    real_particles,
    roc_auc,
    score_seed,
    summarise,
)


def test_the_pick_is_the_lowest_cost_with_the_heuristic_left_out():
    # The heuristic (candidate 0) is predicted best; the pick is the best of the others.
    assert model_pick(np.array([0.0, 3.0, 1.0, 2.0]), np.random.default_rng(0)) == 2


def test_cost_ties_are_broken_at_random_and_reproducibly():
    costs = np.array([0.0, 1.0, 1.0, 1.0, 5.0])
    picks = {model_pick(costs, np.random.default_rng(seed)) for seed in range(40)}
    assert picks == {1, 2, 3}  # every tied candidate wins for some seed; never 0 or 4
    assert model_pick(costs, np.random.default_rng(7)) == model_pick(costs, np.random.default_rng(7))


def test_a_nan_cost_is_never_picked_before_a_number():
    assert model_pick(np.array([0.0, np.nan, 2.0]), np.random.default_rng(0)) == 2


def test_the_auc_matches_a_hand_count_of_pairs():
    # Successes cost 1, 2, 4, 7; failures 3, 5, 6. Pairs where the success costs less:
    # 3 (for 1) + 3 (for 2) + 2 (for 4) + 0 (for 7) = 8 of 4 x 3 = 12.
    costs = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    success = np.array([True, True, False, True, False, False, True])
    assert roc_auc(costs, success) == pytest.approx(8 / 12)
    # A tie counts half: successes 1, 5, failures 5, 6: 1 + 1 + 0.5 + 1 = 3.5 of 4.
    assert roc_auc(np.array([1.0, 5.0, 5.0, 6.0]), np.array([True, True, False, False])) == pytest.approx(
        0.875
    )


def test_the_auc_is_the_pairwise_probability_on_random_costs():
    rng = np.random.default_rng(3)
    costs = rng.integers(0, 6, 30).astype(float)  # many ties
    success = rng.random(30) < 0.4
    pairs = [
        1.0 if s < f else 0.5 if s == f else 0.0
        for s, f in itertools.product(costs[success], costs[~success])
    ]
    assert roc_auc(costs, success) == pytest.approx(np.mean(pairs))


def test_the_auc_leaves_the_heuristic_out_and_needs_three_of_each_class():
    success = np.array([True, True, True, True, False, False, False])
    costs = np.array([9.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    # Without the heuristic (a success predicted worst), the ranking is perfect.
    assert auc_or_reason(costs, success) == pytest.approx(1.0)
    # The heuristic's success does not count towards the three.
    assert auc_or_reason(costs[:6], success[:6]) == "n/a (3 successes)"  # 2 failures
    two = np.array([True, True, True, False, False, False, False])
    assert auc_or_reason(costs, two) == "n/a (2 successes)"


def test_the_rank_of_the_first_success_by_real_cost():
    real = np.array([0.0, 4.0, 1.0, 3.0, 2.0])
    # Without the heuristic: 2 (1.0), 4 (2.0), 3 (3.0), 1 (4.0): the success is 4th.
    assert (
        first_success_rank(real, np.array([True, True, False, False, False]), np.random.default_rng(0)) == 4
    )
    assert (
        first_success_rank(real, np.array([False, False, True, False, False]), np.random.default_rng(0)) == 1
    )
    # The heuristic's own success does not count.
    assert (
        first_success_rank(real, np.array([True, False, False, False, False]), np.random.default_rng(0))
        is None
    )


def test_an_ensemble_costs_its_mean_plus_the_weighted_spread():
    members = np.array([[1.0, 2.0], [3.0, 2.0]])
    assert ensemble_costs(members, 0.5) == pytest.approx([2.0 + 0.5 * 1.0, 2.0])
    assert ensemble_costs(members[:1], 1.0) == pytest.approx([1.0, 2.0])


def test_a_seed_verdict_and_the_summary_per_group_of_seeds():
    predicted = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    success = np.array([False, True, True, True, False, False, False, False])
    row = score_seed(4, predicted, predicted, success)
    assert row["pick"] == 1 and row["pick_success"] and row["successes"] == 3 and row["candidates"] == 7
    assert row["auc"] == pytest.approx(1.0) and row["first_success_rank_by_real_cost"] == 1
    assert score_seed(4, predicted, predicted, success) == row  # the same ties for the same seed
    failing = dict(row, seed=7, pick_success=False, successes=0, auc="n/a (0 successes)")
    failing["first_success_rank_by_real_cost"] = None
    first, second = summarise([row, failing])
    assert first["group"] == [0, 5] and first["picks_succeed"] == 1 and first["auc_by_seed"] == {4: 1.0}
    assert second["seeds"] == [7] and second["seeds_with_success"] == 0
    assert second["auc_not_applicable"] == {7: "n/a (0 successes)"}


def test_the_real_particles_are_the_local_particles_at_the_stored_final_pose():
    local_m = np.array([[[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]])  # one object, two particles
    quarter_turn_about_z = [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]
    record = {
        "objects": [
            {
                "name": "box",
                "position_in_world_m": [1.0, 0.0, 0.5],
                "quaternion_wxyz_in_world": quarter_turn_about_z,
            }
        ]
    }
    particles = real_particles([record], ["box"], local_m)
    assert particles.shape == (1, 1, 2, 3)
    assert particles[0, 0] == pytest.approx(np.array([[1.0, 0.1, 0.5], [0.8, 0.0, 0.5]]))
