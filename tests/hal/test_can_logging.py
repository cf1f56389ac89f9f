"""Recording CAN traffic to candump .log / BLF and replaying it through LogReader."""

from __future__ import annotations

import threading
import time

import cantools
import pytest

from hal import can_protocol as cp
from hal.can_drive import CanDrive
from hal.can_logging import CanRecorder, read_log, replay
from tests.hal.can_fixtures import *  # noqa: F403  (pytest fixtures)
from tests.hal.can_fixtures import drive_config, listener
from tests.hal.drive_contract import uniform


def record_session(channel, path):
    drive = CanDrive(drive_config(channel, log_path=str(path)))
    with drive:
        drive.activate()
        for _ in range(20):
            drive.write(uniform(0.2, 0.1))
            time.sleep(0.01)
        state = drive.read()
    return drive.stats, state


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_drive_traffic_is_recorded_and_decodes_with_the_dbc(channel, nodes, tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    stats, _ = record_session(channel, path)
    frames = list(read_log(path))
    tx = [f for f in frames if not f.is_rx]
    rx = [f for f in frames if f.is_rx]
    assert len(tx) == stats["tx_frames"] and len(rx) == stats["rx_frames"]
    db = cantools.database.load_file(str(cp.DBC_PATH))
    commands = {cp.split_id(f.arbitration_id)[1] for f in frames}
    C = cp.Command
    assert {C.HEARTBEAT, C.GET_ENCODER_ESTIMATES, C.SET_INPUT_VEL, C.SET_INPUT_POS,
            C.SET_AXIS_STATE, C.CLEAR_ERRORS} <= commands
    for f in frames:
        db.decode_message(f.arbitration_id, f.data)  # every frame is a DBC message


def test_replayed_feedback_configures_a_drive_without_nodes(tmp_path, nodes, channel):
    path = tmp_path / "run.log"
    _, live_state = record_session(channel, path)
    offline = f"{channel}-replay"
    drive = CanDrive(drive_config(offline, configure_timeout_s=2.0))
    box = {}
    worker = threading.Thread(target=lambda: box.setdefault("err", _configure(drive)))
    worker.start()
    while drive.bus is None and worker.is_alive():
        time.sleep(0.005)
    sender = listener(offline)
    try:
        sent = replay(path, sender, realtime=False, direction="rx")
    finally:
        sender.shutdown()
    worker.join()
    try:
        assert box["err"] is None
        assert sent == sum(1 for f in read_log(path) if f.is_rx)
        assert drive.stats["rx_frames"] == sent
        replayed = drive.read()
        for a, b in zip(replayed.modules, live_state.modules):
            assert a.speed_mps == pytest.approx(b.speed_mps, abs=0.02)
    finally:
        drive.close()


def _configure(drive):
    try:
        drive.configure()
    except Exception as err:  # reported by the test thread
        return err
    return None


def test_recorder_drops_and_counts_when_its_queue_is_full(tmp_path):
    import can

    rec = CanRecorder(tmp_path / "x.log", queue_size=1)
    for _ in range(2000):
        rec.record(can.Message(arbitration_id=1, data=b"\x01", is_extended_id=False))
    rec.close()
    assert rec.written + rec.dropped == 2000
    assert rec.written == len(list(read_log(tmp_path / "x.log")))


def test_recorder_into_a_missing_folder_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        CanRecorder(tmp_path / "nope" / "x.log")


def test_blf_records_frames_from_a_bus_whose_name_ends_in_a_large_number(tmp_path):
    """BLF channels are 16-bit numbers taken from a name's trailing digits; frames received
    on a bus named like a test's uuid channel ("test-...a123456") failed to encode and were
    lost (the flaky BLF case of the drive test)."""
    import can

    path = tmp_path / "big.blf"
    with CanRecorder(path) as rec:
        for rx in (True, False):
            rec.record(can.Message(arbitration_id=0x21, data=b"\x01\x02", is_extended_id=False,
                                   channel="test-ab123456", timestamp=time.time()), rx=rx)
    assert rec.errors == 0, rec.last_error
    frames = list(read_log(path))
    assert [f.is_rx for f in frames] == [True, False]
    assert all(bytes(f.data) == b"\x01\x02" for f in frames)
