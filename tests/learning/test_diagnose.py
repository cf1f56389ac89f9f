"""The diagnostic controller: its goal memory is what turns a captured ball to the goal."""

import numpy as np

from experiments.learner.diagnose import feature_expert, rollout


def test_expert_turns_a_ball_on_the_bumper_towards_the_side_the_goal_was_last_seen():
    f = np.zeros((2, 20))
    f[:, 0], f[:, 1], f[:, 2] = 1.0, 0.0, 0.6  # ball visible, centred, on the bumper
    # goal out of view (f[:, 4] = 0): without memory push straight on, with it turn
    assert feature_expert(f, np.zeros(2, bool)).tolist() == [1, 1]
    assert feature_expert(f, np.zeros(2, bool), np.array([False, True])).tolist() == [2, 3]


def test_goal_memory_raises_the_experts_success_from_the_full_starts_in_the_pocket_world():
    with_memory = rollout(300, 1.0, seed=3, epsilon=0.1, pocket=True)["goal"]
    without = rollout(300, 1.0, seed=3, epsilon=0.1, pocket=True, goal_memory=False)["goal"]
    assert with_memory > without + 0.15
