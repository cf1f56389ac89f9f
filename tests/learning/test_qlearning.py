import numpy as np
import pytest

from learning.qlearning import (
    batched_update,
    epsilon_greedy,
    greedy,
    lambda_returns,
    q_target,
)


def test_single_update_matches_hand_computation():
    q = np.zeros((3, 2))
    q[1] = [0.5, 0.2]
    q[2] = [0.4, 1.0]
    t = q_target(np.array([-0.3]), q[[2]].max(-1), np.array([False]), gamma=0.9)
    batched_update(q, np.array([1]), np.array([0]), t, alpha=0.1)
    # 0.9 * 0.5 + 0.1 * (-0.3 + 0.9 * 1.0) = 0.51
    assert q[1, 0] == pytest.approx(0.51)
    assert q[1, 1] == 0.2


def test_duplicate_updates_equal_sequential_ones_for_equal_targets():
    q = np.full((2, 2), 0.3)
    batched_update(q, np.array([0, 0, 0]), np.array([1, 1, 1]), np.array([1.0, 1.0, 1.0]), 0.5)
    seq = 0.3
    for _ in range(3):
        seq = 0.5 * seq + 0.5 * 1.0
    assert q[0, 1] == pytest.approx(seq)


def test_duplicate_updates_never_overshoot_the_targets():
    q = np.zeros((1, 1))
    batched_update(q, np.zeros(1000, int), np.zeros(1000, int), np.ones(1000), alpha=0.9)
    assert 0.0 < q[0, 0] <= 1.0


def test_terminal_target_is_reward_only():
    assert q_target([1.0], [5.0], [True]).tolist() == [1.0]


def test_greedy_breaks_ties_at_random_and_epsilon_explores():
    rng = np.random.default_rng(0)
    picks = greedy(np.zeros((700, 7)), rng)
    assert len(np.unique(picks)) == 7
    rows = np.tile([0, 0, 1.0, 0, 0, 0, 0], (2000, 1))
    acts = epsilon_greedy(rows, rng, 0.1)
    assert 0.85 < np.mean(acts == 2) < 0.95


def test_bad_learning_rate_is_rejected():
    with pytest.raises(ValueError, match="alpha"):
        batched_update(np.zeros((1, 1)), [0], [0], [1.0], alpha=0.0)


def test_lambda_returns_match_hand_computation_and_limits():
    r = np.array([[0.0, -0.3, 1.0], [0.5, 0.0, 0.0]])
    v = np.array([[0.2, 0.4, 9.0], [7.0, 0.0, 0.0]])   # v at the last transition is ignored
    lengths = np.array([3, 1])
    g = lambda_returns(r, v, lengths, gamma=0.9, lam=0.5)
    g2 = 1.0
    g1 = -0.3 + 0.9 * (0.5 * 0.4 + 0.5 * g2)
    g0 = 0.0 + 0.9 * (0.5 * 0.2 + 0.5 * g1)
    assert g[0] == pytest.approx([g0, g1, g2])
    assert g[1] == pytest.approx([0.5, 0.0, 0.0])
    mc = lambda_returns(r, v, lengths, gamma=0.9, lam=1.0)[0]
    assert mc == pytest.approx([0.9 * -0.3 + 0.81, -0.3 + 0.9, 1.0])
    one = lambda_returns(r, v, lengths, gamma=0.9, lam=0.0)[0]
    assert one == pytest.approx(q_target(r[0], np.array([0.2, 0.4, 0.0]),
                                         np.array([False, False, True])))
    with pytest.raises(ValueError, match="lambda"):
        lambda_returns(r, v, lengths, lam=1.5)
