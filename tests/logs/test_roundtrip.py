"""Everything written is read back equal, by topic and time range, with both readers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from logs import channels as ch
from logs.reader import read_messages
from logs.recorder import Recorder, RecorderConfig
from tests.logs.conftest import ROOMY

JSON_TOPICS = [t for t, s in ch.CHANNELS.items()
               if s.kind == ch.KIND_JSON and t != "/recorder/stats"]
READERS = pytest.mark.parametrize("seeking", [True, False], ids=["seeking", "streaming"])

json_scalar = (st.none() | st.booleans() | st.integers(-(2**62), 2**62)
               | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8))
json_value = st.recursive(
    json_scalar,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                  max_size=4),
    max_leaves=12)
message = st.tuples(
    st.sampled_from(JSON_TOPICS + ["/camera/image"]),
    st.integers(0, 3_000_000_000),
    st.dictionaries(st.text(max_size=6), json_value, max_size=5))


def _image_for(stamp: int) -> np.ndarray:
    rng = np.random.default_rng(stamp)
    return rng.integers(0, 256, size=(6, 8, 3), dtype=np.uint8)


def _write_all(path, msgs) -> None:
    # PNG is lossless, so images must come back bit-exact.
    with Recorder(path, RecorderConfig(image_format="png", chunk_bytes=1500,
                                       stats_period_s=0, **ROOMY)) as rec:
        for topic, stamp, value in msgs:
            if topic == "/camera/image":
                rec.write_image(topic, _image_for(stamp), stamp, seq=stamp % 1000)
            else:
                rec.write(topic, value, stamp)
    assert rec.stats.dropped == rec.stats.rejected == 0


def _same(read_back, expected) -> bool:
    if len(read_back) != len(expected):
        return False
    for got, (topic, stamp, value) in zip(read_back, expected):
        if (got.topic, got.stamp_ns) != (topic, stamp):
            return False
        if topic == "/camera/image":
            if not (np.array_equal(got.value, _image_for(stamp))
                    and got.sequence == stamp % 1000):
                return False
        elif got.value != value:
            return False
    return True


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(msgs=st.lists(message, max_size=30), data=st.data())
def test_round_trip_equal_by_topic_and_time_range_with_both_readers(tmp_path_factory, msgs,
                                                                    data):
    msgs = sorted(msgs, key=lambda m: m[1])  # stable: equal stamps keep hand-off order
    path = tmp_path_factory.mktemp("rt") / "rt.mcap"
    _write_all(path, msgs)
    topics = data.draw(st.none() | st.lists(st.sampled_from(JSON_TOPICS + ["/camera/image"]),
                                            min_size=1, unique=True), label="topics")
    start = data.draw(st.none() | st.integers(0, 3_000_000_000), label="start")
    end = data.draw(st.none() | st.integers(start or 0, 3_000_000_001), label="end")
    expected = [m for m in msgs
                if (topics is None or m[0] in topics)
                and (start is None or m[1] >= start) and (end is None or m[1] < end)]
    wanted = topics if topics is not None else JSON_TOPICS + ["/camera/image"]
    for seeking in (True, False):
        got = list(read_messages(path, wanted, start, end, seeking=seeking))
        if seeking:  # log-time order: ties across topics in any order (logs.reader docstring)
            got = sorted(got, key=lambda m: (m.stamp_ns, m.topic))
            want = sorted(expected, key=lambda m: (m[1], m[0]))
        else:        # file order = hand-off order, exactly
            want = expected
        assert _same(got, want), f"seeking={seeking}"


@dataclasses.dataclass(frozen=True, slots=True)
class _Features:
    ball: np.ndarray
    goal: np.ndarray
    robot: np.ndarray
    ball_visible: bool
    goal_visible: bool
    robot_visible: bool


@READERS
def test_round_trip_dataclass_and_numpy_become_plain_json(tmp_path, seeking):
    feats = _Features(np.array([0.1, 0.2, 0.3, np.nan]), np.arange(11.0), np.zeros(5, np.float32),
                      True, False, np.bool_(True))
    path = tmp_path / "np.mcap"
    with Recorder(path, RecorderConfig(validate=True)) as rec:
        rec.write("/perception/features", feats, 5)
        rec.write("/estimator/state", {"keeper": {"x": np.array([1.5, -2.0]),
                                                  "lost": np.int64(2), "age_steps": 3}}, 6)
        rec.write("/sim/ground_truth", {"learner": (1.0, 2.0, 0.5), "ball": (0.0, math.inf)}, 7)
    assert rec.rejections == []
    got = {m.topic: m.value for m in read_messages(path, seeking=seeking)}
    assert got["/perception/features"] == {
        "ball": [0.1, 0.2, 0.3, None], "goal": list(np.arange(11.0)), "robot": [0.0] * 5,
        "ball_visible": True, "goal_visible": False, "robot_visible": True}
    assert got["/estimator/state"] == {"keeper": {"x": [1.5, -2.0], "lost": 2, "age_steps": 3}}
    assert got["/sim/ground_truth"] == {"learner": [1.0, 2.0, 0.5], "ball": [0.0, None]}


@READERS
def test_read_messages_decoders_build_caller_types(sample_file, seeking):
    msgs = list(read_messages(sample_file, "/drive/command", seeking=seeking,
                              decoders={"/drive/command": lambda d: np.array(
                                  [m["speed_mps"] for m in d["modules"]])}))
    assert len(msgs) == 20
    assert all(isinstance(m.value, np.ndarray) and m.value.shape == (4,) for m in msgs)


def test_read_messages_unknown_topic_lists_valid_ones(sample_file):
    with pytest.raises(ch.UnknownTopicError, match="/camera/image"):
        read_messages(sample_file, ["/camera/imgae"])


def test_read_messages_reversed_range_is_a_value_error(sample_file):
    with pytest.raises(ValueError, match="before start_ns"):
        read_messages(sample_file, start_ns=10, end_ns=5)
