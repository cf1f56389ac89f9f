"""The schedules see finished trials in start order (learning.train.StartOrder)."""

import pytest

from learning.curriculum import EasyMissions
from learning.train import StartOrder


def test_start_order_hands_trials_on_in_start_order_when_they_finish_out_of_order():
    seen = []
    feed = StartOrder(lambda serial, ok: seen.append((serial, ok)) or serial)
    assert feed.add(2, 2, True) == []  # trial 0 and 1 still running
    assert feed.add(0, 0, False) == [0]
    assert feed.add(1, 1, True) == [1, 2]
    assert seen == [(0, False), (1, True), (2, True)]


def test_start_order_rejects_a_trial_handed_on_twice():
    feed = StartOrder(lambda *item: None)
    feed.add(0, "a")
    with pytest.raises(ValueError, match="already"):
        feed.add(0, "a")


def test_easy_missions_fed_in_start_order_are_not_raised_by_quick_successes():
    # 600 trials in flight at level 0: the 300 successes finish first, then 300 failures.
    # In finishing order the window would be 100 % and the level would rise; in start order
    # (successes and failures alternate) it is 50 %, under the 60 % criterion.
    lem = EasyMissions((0.0, 1.0), criterion=0.6, window=300)
    feed = StartOrder(lambda ok: lem.record(ok))
    finishing = [s for s in range(600) if s % 2 == 0] + [s for s in range(600) if s % 2]
    for s in finishing:
        feed.add(s, s % 2 == 0)
    assert lem.difficulty == 0.0
    assert lem.trials == 600
