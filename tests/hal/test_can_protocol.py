"""Pure encode/decode of the CAN protocol, against cantools and the shipped DBC."""

from __future__ import annotations

import math
import struct

import cantools
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal import can_protocol as cp

NAMES = cp.axis_names()
DB = cantools.database.load_file(str(cp.DBC_PATH))

finite = st.floats(allow_nan=False, allow_infinity=False, width=32)
node = st.sampled_from(sorted(NAMES))

MESSAGES = st.one_of(
    st.builds(cp.Heartbeat, node, st.integers(0, 2**32 - 1), st.integers(0, 255),
              st.integers(0, 255), st.booleans()),
    st.builds(cp.EncoderEstimates, node, finite, finite),
    st.builds(cp.SetInputVel, node, finite, finite),
    st.builds(cp.SetInputPos, node, finite, st.integers(-32768, 32767).map(lambda i: i / 1000),
              st.integers(-32768, 32767).map(lambda i: i / 1000)),
    st.builds(cp.SetAxisState, node, st.sampled_from(list(cp.AxisState))),
    st.builds(cp.Estop, node),
    st.builds(cp.ClearErrors, node, st.booleans()),
    st.builds(cp.ErrorStatus, node, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)),
    st.builds(cp.SetControllerMode, node, st.integers(0, 3), st.integers(0, 3)),
    st.builds(cp.SetLimits, node, finite, finite),
)


@settings(max_examples=600, deadline=None)
@given(MESSAGES)
def test_encode_then_decode_round_trips_every_message(msg):
    arb, data = cp.encode(msg)
    assert len(data) == cp.DLC[arb & cp.COMMAND_MASK]
    assert cp.decode(arb, data) == msg


@settings(max_examples=400, deadline=None)
@given(MESSAGES)
def test_dbc_decodes_what_the_encoder_writes(msg):
    arb, data = cp.encode(msg)
    decoded = DB.decode_message(arb, data, decode_choices=False)
    dbc_name = DB.get_message_by_frame_id(arb).name
    assert dbc_name.startswith(NAMES[msg.node_id] + "_")
    if isinstance(msg, cp.EncoderEstimates):
        assert decoded["Pos_Estimate"] == pytest.approx(msg.pos_turns, rel=1e-6, abs=0)
        assert decoded["Vel_Estimate"] == pytest.approx(msg.vel_turns_s, rel=1e-6, abs=0)
    elif isinstance(msg, cp.Heartbeat):
        assert (decoded["Axis_Error"], decoded["Axis_State"]) == (msg.axis_error, msg.axis_state)
        assert decoded["Trajectory_Done"] == int(msg.trajectory_done)
    elif isinstance(msg, cp.SetInputPos):
        assert decoded["Input_Pos"] == pytest.approx(msg.pos_turns, rel=1e-6, abs=0)
        assert decoded["Vel_FF"] == pytest.approx(msg.vel_ff_turns_s, abs=1e-9)
        assert decoded["Torque_FF"] == pytest.approx(msg.torque_ff_nm, abs=1e-9)
    elif isinstance(msg, cp.SetInputVel):
        assert decoded["Input_Vel"] == pytest.approx(msg.vel_turns_s, rel=1e-6, abs=0)
    elif isinstance(msg, cp.SetAxisState):
        assert decoded["Axis_Requested_State"] == msg.state
    # and cantools' encoder writes the same bytes back
    assert DB.encode_message(arb, decoded) == data


def test_shipped_dbc_matches_the_protocol_table():
    assert cp.DBC_PATH.read_text() == cp.render_dbc(NAMES), (
        "hal/data/soccerbot.dbc is stale: regenerate it with "
        "hal.can_protocol.render_dbc(hal.can_protocol.axis_names())")


FRAME_BYTES = 14


def frame_from_bytes(raw: bytes) -> tuple[int, bytes, bool, bool, bool]:
    """One random frame from 14 random bytes (cheap to draw, so 10,000 frames stay fast).

    Mostly 11-bit ids of nodes 0..9 (ours are 0..7) with any of the 32 commands, any length
    0..8; sometimes extended/remote/error flags; sometimes a float exponent forced to all ones
    (NaN or inf).
    """
    flags, length, data = raw[4], raw[5] % 9, bytearray(raw[6:14])
    if flags & 0x40:
        arb = int.from_bytes(raw[0:4], "little") & 0x1FFFFFFF
    else:
        arb = ((raw[0] % 10) << cp.COMMAND_BITS) | (raw[1] & cp.COMMAND_MASK)
    if flags & 0x80:
        data[3] |= 0x7F
        data[2] |= 0x80
    ext = flags & 0x03 == 0x03
    rtr = (flags >> 2) & 0x03 == 0x03
    err = (flags >> 4) & 0x03 == 0x03
    return arb, bytes(data[:length]), ext, rtr, err


def _check_decode(frame) -> str:
    arb, data, ext, rtr, err = frame
    try:
        msg = cp.decode(arb, data, is_extended_id=ext, is_remote_frame=rtr, is_error_frame=err,
                        node_ids=frozenset(NAMES))
    except cp.FrameError as exc:
        assert exc.reason in {"extended_id", "remote_frame", "error_frame", "unknown_command",
                              "unknown_node", "wrong_dlc", "non_finite", "bad_value"}
        return exc.reason
    assert not (ext or rtr or err) and msg.node_id in NAMES
    for value in (getattr(msg, f) for f in msg.__slots__):
        if isinstance(value, float):
            assert math.isfinite(value)
    return "ok"


def test_decoder_never_raises_anything_but_frame_error_on_random_frames():
    seen = 0

    @settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.binary(min_size=40 * FRAME_BYTES, max_size=40 * FRAME_BYTES))
    def check(raw):
        nonlocal seen
        for i in range(0, len(raw), FRAME_BYTES):
            _check_decode(frame_from_bytes(raw[i:i + FRAME_BYTES]))
            seen += 1

    check()
    assert seen >= 10_000


def test_random_frame_generator_reaches_every_decoder_outcome():
    import random

    rng = random.Random(0)
    outcomes = {_check_decode(frame_from_bytes(rng.randbytes(FRAME_BYTES)))
                for _ in range(20_000)}
    assert outcomes >= {"ok", "extended_id", "remote_frame", "error_frame", "unknown_command",
                        "unknown_node", "wrong_dlc", "non_finite"}


@pytest.mark.parametrize("data,reason", [
    (struct.pack("<ff", math.nan, 0.0), "non_finite"),
    (struct.pack("<ff", 0.0, -math.inf), "non_finite"),
    (bytes(7), "wrong_dlc"),
    (bytes(9)[:0], "wrong_dlc"),
])
def test_bad_encoder_frames_raise_frame_error_with_reason(data, reason):
    with pytest.raises(cp.FrameError) as err:
        cp.decode(cp.arbitration_id(1, cp.Command.GET_ENCODER_ESTIMATES), data)
    assert err.value.reason == reason


def test_unknown_command_and_foreign_node_are_rejected():
    with pytest.raises(cp.FrameError, match="unknown_command"):
        cp.decode(cp.arbitration_id(1, 0x1E), bytes(8))
    with pytest.raises(cp.FrameError, match="unknown_node"):
        cp.decode(cp.arbitration_id(40, cp.Command.HEARTBEAT), bytes(8),
                  node_ids=frozenset(NAMES))


def test_encode_refuses_non_finite_and_out_of_range_values():
    with pytest.raises(ValueError, match="finite"):
        cp.encode(cp.SetInputVel(0, math.nan))
    with pytest.raises(ValueError, match="int16"):
        cp.encode(cp.SetInputPos(4, 0.0, vel_ff_turns_s=40.0))
    with pytest.raises(ValueError, match="node_id"):
        cp.arbitration_id(64, 1)


def test_fast_paths_equal_the_generic_encoder():
    assert cp.encode_input_vel(3, 1.25) == cp.encode(cp.SetInputVel(3, 1.25))
    assert cp.encode_input_pos(6, -0.125) == cp.encode(cp.SetInputPos(6, -0.125))


def test_identifier_layout_is_node_shifted_by_five():
    assert cp.arbitration_id(5, cp.Command.HEARTBEAT) == 0xA1
    assert cp.split_id(0xA1) == (5, 1)
    assert cp.error_names(cp.AxisError.WATCHDOG_TIMER_EXPIRED | 0x80) == (
        "WATCHDOG_TIMER_EXPIRED", "0x80")
