import numpy as np

from learning.modular import ModularQ


def small():
    # ball 1 component, goal 1, keeper 1 -> 5 codes each
    return ModularQ(1, 1, 1, n_actions=3)


def test_no_conflict_takes_the_shooting_action():
    m = small()
    s, k = np.array([2]), np.array([1])
    m.q_shoot[2] = [0.0, 0.8, 0.1]
    comb = m.mark_conflicts(s, k)
    assert not m.relearn[comb].any()
    assert np.argmax(m.action_values(s, k), -1)[0] == 1


def test_conflict_moves_state_to_relearning_with_consistent_initial_values():
    m = small()
    s, k = np.array([2]), np.array([1])
    m.q_shoot[2] = [0.0, 0.8, 0.1]     # shooting wants action 1
    m.q_avoid[1] = [0.0, -0.3, 0.0]    # ... which collides
    comb = m.mark_conflicts(s, k)
    assert m.relearn[comb].all()
    assert np.allclose(m.q_comb[comb[0]], [0.0, 0.5, 0.1])
    # re-learning: the shooting action keeps colliding without scoring -> another action wins
    for _ in range(200):
        m.update(s, k, np.array([1]), np.array([0.0]), np.array([-0.3]), s, k,
                 np.array([True]), alpha=0.1)
    assert np.argmax(m.action_values(s, k), -1)[0] != 1
    # elsewhere (another keeper state) the robot still acts on the modules' values
    other = np.array([3])
    assert not m.relearn[m.comb_state(s, other)].any()
    assert np.allclose(m.action_values(s, other), m.q_shoot[s] + m.q_avoid[other])


def test_grow_keeper_preserves_the_greedy_policy():
    rng = np.random.default_rng(0)
    m = ModularQ(1, 1, 1, n_actions=4)
    m.q_shoot[:] = rng.normal(size=m.q_shoot.shape)
    m.q_avoid[:] = rng.normal(size=m.q_avoid.shape)
    shoot = rng.integers(0, m.q_shoot.shape[0], 200)
    keeper = rng.integers(0, m.n_keeper, 200)
    m.mark_conflicts(shoot, keeper)
    m.q_comb[m.relearn] += rng.normal(size=(m.relearn.sum(), 4))
    before = np.argmax(m.action_values(shoot, keeper), -1)
    m.grow_keeper()
    assert m.keeper_dim == 2 and m.n_keeper == 11
    # each old keeper code c becomes 3c..3c+2; lost codes 3, 4 become 9, 10
    for child in range(3):
        new_k = np.where(keeper < 3, 3 * keeper + child, keeper + 6)
        assert np.array_equal(np.argmax(m.action_values(shoot, new_k), -1), before)


def test_round_trip_through_arrays():
    m = small()
    m.q_shoot[3, 1] = 0.7
    m2 = ModularQ.from_arrays(m.to_arrays())
    assert m2.q_shoot[3, 1] == 0.7 and m2.keeper_dim == 1


def test_plain_learner_acts_on_the_full_state_table_and_never_splits():
    m = ModularQ(1, 1, 1, n_actions=3, plain=True)
    s, k = np.array([2]), np.array([1])
    m.q_shoot[2] = [0.0, 0.8, 0.1]
    m.q_avoid[1] = [0.0, -0.3, 0.0]
    comb = m.mark_conflicts(s, k)
    assert m.relearn.all() and not m.q_comb.any()       # nothing copied in
    m.update(s, k, np.array([2]), np.array([1.0]), np.array([-0.3]), s, k,
             np.array([True]), alpha=0.5)
    assert m.q_comb[comb[0], 2] == 0.5 * 0.7
    assert np.argmax(m.action_values(s, k), -1)[0] == 2
    back = ModularQ.from_arrays(m.to_arrays())
    assert back.plain and np.array_equal(back.q_comb, m.q_comb)
