"""The recorder's hand-off: drop-oldest, bad input, rotation, signals, stop on error."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest

from logs import channels as ch
from logs.errors import UnknownTopicError
from logs.info import file_info
from logs.reader import read_messages
from logs.recorder import Recorder, RecorderConfig, rotated_path
from tests.logs.conftest import ROOMY, field_image


class _HeldRecorder(Recorder):
    """A recorder whose writer thread waits for ``release`` before it starts draining."""

    def __init__(self, *args, **kwargs):
        self.release = threading.Event()
        super().__init__(*args, **kwargs)

    def _run(self):
        self.release.wait(10.0)
        super()._run()


def test_full_queue_drops_oldest_and_counts_them(tmp_path):
    rec = _HeldRecorder(tmp_path / "d.mcap", RecorderConfig(queue_size=4, image_queue_size=2))
    for i in range(10):
        assert rec.write("/policy/action", {"action": i % 7, "v": 0, "phi": 0}, i)
    for i in range(5):
        assert rec.write_image("/camera/image", field_image(), 100 + i, seq=i)
    rec.release.set()
    stats = rec.finish()
    assert (stats.handed, stats.dropped) == (15, 6 + 3)
    kept = list(read_messages(tmp_path / "d.mcap", ["/policy/action", "/camera/image"]))
    assert [m.stamp_ns for m in kept] == [6, 7, 8, 9, 103, 104]  # the newest survive
    assert [m.sequence for m in kept if m.topic == "/camera/image"] == [3, 4]


def test_write_unknown_topic_or_wrong_kind_is_a_clear_error(tmp_path):
    with Recorder(tmp_path / "e.mcap") as rec:
        with pytest.raises(UnknownTopicError, match="/perception/features"):
            rec.write("/percepton/features", {}, 0)
        with pytest.raises(UnknownTopicError, match="write_image"):
            rec.write("/camera/image", {}, 0)
        with pytest.raises(UnknownTopicError, match=r"use Recorder\.write\(\)"):
            rec.write_image("/policy/action", field_image(), 0)


def test_write_bad_stamp_or_image_is_a_clear_error(tmp_path):
    with Recorder(tmp_path / "e.mcap") as rec:
        with pytest.raises(TypeError, match="integer number of nanoseconds"):
            rec.write("/policy/action", {"action": 1}, 1.5)
        with pytest.raises(ValueError, match=r"\[0, 2\*\*64\)"):
            rec.write("/policy/action", {"action": 1}, -1)
        with pytest.raises(ValueError, match="RGB uint8"):
            rec.write_image("/camera/image", np.zeros((4, 4), np.uint8), 0)
        with pytest.raises(ValueError, match="RGB uint8"):
            rec.write_image("/camera/image", np.zeros((4, 4, 3), np.float32), 0)
        assert rec.write("/policy/action", {"action": 1}, np.int64(3))  # numpy ints are fine
    assert rec.stats.handed == 1


def test_unencodable_message_is_rejected_and_recording_goes_on(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(path, RecorderConfig(validate=True)) as rec:
        rec.write("/policy/action", {"action": object()}, 1)  # no JSON form
        rec.write("/policy/action", {"action": 9}, 2)  # violates the schema (0..6)
        rec.write("/policy/action", {"action": 3}, 3)
    assert rec.stats.rejected == 2
    assert "object" in rec.rejections[0] and "ValidationError" in rec.rejections[1]
    assert [m.value for m in read_messages(path, "/policy/action")] == [{"action": 3}]


def test_write_after_finish_returns_false_and_counts_lost(tmp_path):
    rec = Recorder(tmp_path / "f.mcap")
    rec.finish()
    assert rec.write("/policy/action", {"action": 1}, 1) is False
    assert rec.write_image("/camera/image", field_image(), 1) is False
    assert rec.stats.lost == 2
    assert rec.finish() == rec.stats  # idempotent


def test_can_message_objects_are_recorded_as_can_frames(tmp_path):
    import can

    path = tmp_path / "c.mcap"
    with Recorder(path, RecorderConfig(validate=True)) as rec:
        rec.write("/can/frames", can.Message(arbitration_id=0x123, data=b"\x01\xab",
                                             is_extended_id=False, timestamp=2.5), 10)
    (msg,) = read_messages(path, "/can/frames")
    assert msg.value["arbitration_id"] == 0x123 and msg.value["data_hex"] == "01ab"
    assert msg.value["timestamp_s"] == 2.5 and rec.stats.rejected == 0


@pytest.mark.parametrize("rotation", [dict(max_file_bytes=6000),
                                      dict(max_file_duration_s=0.25)], ids=["size", "duration"])
def test_rotation_splits_into_complete_files_with_every_channel(tmp_path, rotation):
    path = tmp_path / "rot.mcap"
    cfg = RecorderConfig(chunk_bytes=2000, stats_period_s=0, **ROOMY, **rotation)
    with Recorder(path, cfg) as rec:
        for i in range(40):
            rec.write_image("/camera/image", field_image(k=i), i * 33_000_000, seq=i)
            rec.write("/policy/action", {"action": i % 7}, i * 33_000_000)
    files = rec.stats.files
    assert len(files) >= 3 and files[0] == str(path) and files[1] == str(rotated_path(path, 1))
    seqs = []
    for f in files:
        info = file_info(f)
        assert {c.topic for c in info.channels} == set(ch.CHANNELS)
        if "max_file_bytes" in rotation:
            with open(f, "rb") as fh:  # the data section (before the summary) is bounded
                fh.seek(-28, os.SEEK_END)
                summary_start = int.from_bytes(fh.read(8), "little")
            assert 0 < summary_start <= 6000
        else:
            assert info.duration_s < 0.25
        seqs += [m.sequence for m in read_messages(f, "/camera/image")]
    assert seqs == list(range(40))


def test_sigterm_finishes_the_file_and_chains_to_the_previous_handler(tmp_path):
    calls = []
    previous = signal.signal(signal.SIGTERM, lambda s, f: calls.append(s))
    try:
        path = tmp_path / "s.mcap"
        rec = Recorder(path, handle_signals=True)
        rec.write("/trial/event", {"event": "start"}, 1)
        # raise_signal: sent to this (the main) thread and handled before it returns; a kill
        # of the process may land on another thread and be handled some bytecodes later.
        signal.raise_signal(signal.SIGTERM)
        assert calls == [signal.SIGTERM]
        assert rec.write("/trial/event", {"event": "end"}, 2) is False  # finished
        assert signal.getsignal(signal.SIGTERM) is not rec._on_signal  # handler restored
        assert [m.value["event"] for m in read_messages(path, "/trial/event")] == ["start"]
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_sigint_finishes_the_file_then_raises_keyboard_interrupt(tmp_path):
    # Python's own SIGINT handler, whatever this process inherited: a shell starts background
    # jobs with SIGINT ignored, and the Recorder rightly leaves an ignored signal ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        path = tmp_path / "i.mcap"
        rec = Recorder(path, handle_signals=True)
        rec.write("/trial/event", {"event": "start"}, 1)
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)   # handled before it returns (see above)
        assert file_info(path).messages >= 1
    finally:
        signal.signal(signal.SIGINT, previous)


def test_recorder_stats_channel_is_written(tmp_path):
    path = tmp_path / "st.mcap"
    with Recorder(path) as rec:
        rec.write("/policy/action", {"action": 1}, 5)
    (stats,) = [m.value for m in read_messages(path, "/recorder/stats")]
    assert stats["handed"] == 1 and stats["dropped"] == 0


def test_uncreatable_file_fails_at_construction(tmp_path):
    from logs.errors import LogWriteError

    with pytest.raises(LogWriteError, match="folder exists"):
        Recorder(tmp_path / "missing" / "x.mcap")


def test_a_batch_is_one_hand_off_written_as_one_message_each(tmp_path):
    path = tmp_path / "batch.mcap"
    frames = [(1000 + k, {"arbitration_id": k, "data_hex": "00"}) for k in range(5)]
    frames[2] = (-1, frames[2][1])  # a bad stamp: only that message is rejected
    with Recorder(path, RecorderConfig(validate=True)) as rec:
        assert rec.write_batch("/can/frames", frames)
        assert rec.write_batch("/can/frames", [])
        assert rec.stats.handed == 5
    assert rec.stats.rejected == 1
    got = [(m.stamp_ns, m.value["arbitration_id"]) for m in read_messages(path, "/can/frames")]
    assert got == [(1000, 0), (1001, 1), (1003, 3), (1004, 4)]


def test_a_full_queue_counts_every_message_of_a_dropped_batch(tmp_path):
    rec = _HeldRecorder(tmp_path / "full.mcap", RecorderConfig(queue_size=2))
    for b in range(5):
        rec.write_batch("/can/frames", [(10 * b + k, {"arbitration_id": b, "data_hex": ""})
                                        for k in range(3)])
    rec.release.set()
    stats = rec.finish()
    assert (stats.handed, stats.dropped) == (15, 9)  # three whole batches of 3
    kept = [m.value["arbitration_id"] for m in read_messages(tmp_path / "full.mcap",
                                                             "/can/frames")]
    assert kept == [3, 3, 3, 4, 4, 4]
