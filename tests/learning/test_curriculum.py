import pytest

from learning.curriculum import ComplexityScheduler, EasyMissions


def feed(s, outcomes):
    return [c for c in (s.record(o) for o in outcomes) if c is not None]


def test_fixed_mode_raises_speed_at_80_percent():
    s = ComplexityScheduler("fixed", 2, 4, window=100, check_every=10, patience=1000)
    changes = feed(s, [True] * 9 * 10 + [False] * 10 + [True] * 100)
    assert changes[0].reason == "criterion" and changes[0].speed == pytest.approx(0.1)
    assert changes[0].dim == 2 and changes[0].trial == 100


def test_below_criterion_without_stall_changes_nothing():
    s = ComplexityScheduler("fixed", 1, 4, window=100, check_every=10, patience=500)
    rising = [i % 10 < 2 + i // 200 for i in range(900)]  # 20 % rising by 10 % every 200
    assert feed(s, rising) == []


def test_proposed_mode_adds_axis_when_stuck_then_raises_speed_at_full_dim():
    s = ComplexityScheduler("proposed", 3, 4, window=100, check_every=10, patience=300)
    flat = [i % 10 < 3 for i in range(2000)]  # 30 %, below the 50 % criterion, no gain
    changes = feed(s, flat)
    assert [c.reason for c in changes[:2]] == ["stuck->axis", "stuck"]
    assert changes[0].dim == 4 and changes[0].speed == 0.0
    assert changes[1].dim == 4 and changes[1].speed == pytest.approx(0.1)
    assert s.changes[0].reason == "start" and len(s.changes) == len(changes) + 1


def test_proposed_criterion_is_50_percent_and_top_speed_finishes():
    s = ComplexityScheduler("proposed", 1, 4, speed=0.9, window=50, check_every=10,
                            patience=10_000)
    changes = feed(s, [True, False] * 100)
    assert [c.reason for c in changes] == ["criterion"]   # 50 % reached: 0.9 -> 1.0
    assert s.speed == pytest.approx(1.0) and s.finished   # and at the top nothing is left


def test_dimension_outside_range_is_rejected():
    with pytest.raises(ValueError, match="1..4"):
        ComplexityScheduler("fixed", 5, 4)
    with pytest.raises(ValueError, match="mode"):
        ComplexityScheduler("other", 1, 4)


def test_easy_missions_advance_on_success_or_after_max_trials():
    lem = EasyMissions(levels=(0.0, 0.5, 1.0), criterion=0.6, window=10, max_trials=50)
    for _ in range(10):
        lem.record(True)
    assert lem.difficulty == 0.5
    for _ in range(50):
        lem.record(False)
    assert lem.difficulty == 1.0 and lem.done
    assert lem.changes == [(0, 0.0), (10, 0.5), (60, 1.0)]
