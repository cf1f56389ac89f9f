"""``soccerbot can-check --config FILE``: bring-up check of the motor controllers on the CAN bus.

Listens (sends nothing, so it is safe on a robot on its wheels) for ``--listen-s`` seconds on
the bus of the config's ``[drive]`` table (the keys of :class:`hal.can_drive.CanDriveConfig`;
an optional ``backend = "can"`` key is allowed), then lists every configured node with its
heartbeat and encoder-estimate rates, axis state and error bits, the ids seen that are not
configured, malformed frames and the bus load, and says plainly what is missing.

Exit status: 0 all 8 nodes seen without errors; 1 a node is missing or reports errors;
2 the config or the bus could not be used.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter, defaultdict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("can-check", help="bring-up check of the CAN motor controllers: nodes "
                       "seen, state, errors, bus load, what is missing")
    p.add_argument("--config", required=True,
                   help="TOML file with a [drive] table (CanDriveConfig keys)")
    p.add_argument("--listen-s", type=float, default=1.0,
                   help="how long to listen, seconds (default 1.0; heartbeats are 10 Hz)")
    p.set_defaults(func=run)


def load_drive_config(path: str):
    """The :class:`CanDriveConfig` of the ``[drive]`` table of ``path``."""
    from hal.can_drive import CanDriveConfig
    from hal.config import config_from_mapping, load_toml
    from hal.errors import ConfigError

    table = load_toml(path).get("drive")
    if not isinstance(table, dict):
        raise ConfigError(f"{path} has no [drive] table; add one with interface, channel, "
                          "bitrate and the node ids (see hal.can_drive.CanDriveConfig)")
    table = dict(table)
    backend = table.pop("backend", "can")
    if backend != "can":
        raise ConfigError(f"[drive].backend is {backend!r} in {path}; can-check needs 'can'")
    return config_from_mapping(CanDriveConfig, table, where="[drive]")


def survey(config, listen_s: float) -> dict:
    """Listen on the bus and collect per-node counters. Sends nothing."""
    import can

    from hal import can_protocol as cp
    from hal.errors import HalError

    try:
        bus = can.Bus(interface=config.interface, channel=config.channel,
                      bitrate=config.bitrate, receive_own_messages=False, ignore_config=True)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        raise HalError(f"cannot open CAN bus {config.interface}:{config.channel}: {err}") from err
    nodes: dict[int, Counter] = defaultdict(Counter)
    last: dict[int, cp.Heartbeat] = {}
    malformed: Counter[str] = Counter()
    frames = bits = 0
    ours = frozenset(config.node_names())
    t0 = time.monotonic()
    try:
        while (left := t0 + listen_s - time.monotonic()) > 0:
            frame = bus.recv(timeout=min(left, 0.05))
            if frame is None:
                continue
            frames += 1
            bits += cp.frame_bits(len(frame.data))
            try:
                msg = cp.decode(frame.arbitration_id, frame.data,
                                is_extended_id=frame.is_extended_id,
                                is_remote_frame=frame.is_remote_frame,
                                is_error_frame=frame.is_error_frame)
            except cp.FrameError as err:
                malformed[err.reason] += 1
                continue
            nodes[msg.node_id][type(msg).__name__] += 1
            if isinstance(msg, cp.Heartbeat):
                last[msg.node_id] = msg
    finally:
        bus.shutdown()
    elapsed = max(time.monotonic() - t0, 1e-9)
    return {"nodes": nodes, "heartbeats": last, "malformed": malformed, "frames": frames,
            "elapsed_s": elapsed, "load": bits / elapsed / config.bitrate,
            "foreign": sorted(set(nodes) - ours)}


def report(config, result: dict) -> tuple[list[str], int]:
    """Lines to print and the exit status."""
    from hal import can_protocol as cp

    names = config.node_names()
    dt = result["elapsed_s"]
    lines = [f"CAN bus {config.interface}:{config.channel} at {config.bitrate} bit/s, "
             f"listened {dt:.1f} s: {result['frames']} frames ({result['frames'] / dt:.0f}/s), "
             f"bus load ~{100 * result['load']:.0f} %",
             f"{'node':>4}  {'axis':<18} {'heartbeat':>10} {'estimates':>10}  "
             f"{'state':<20} errors"]
    missing, faulty = [], []
    for node_id, name in sorted(names.items(), key=lambda kv: kv[0]):
        counts = result["nodes"].get(node_id, Counter())
        beat = result["heartbeats"].get(node_id)
        if beat is None:
            missing.append(f"node {node_id} ({name})")
            lines.append(f"{node_id:>4}  {name:<18} {'MISSING':>10}")
            continue
        errors = cp.error_names(beat.axis_error)
        if errors:
            faulty.append(f"node {node_id} ({name}): {', '.join(errors)}")
        try:
            state = cp.AxisState(beat.axis_state).name
        except ValueError:
            state = f"state {beat.axis_state}"
        lines.append(f"{node_id:>4}  {name:<18} {counts['Heartbeat'] / dt:>7.1f} Hz "
                     f"{counts['EncoderEstimates'] / dt:>7.1f} Hz  {state:<20} "
                     f"{', '.join(errors) or '-'}")
    for node_id in result["foreign"]:
        lines.append(f"other node id {node_id} on the bus "
                     f"({sum(result['nodes'][node_id].values())} frames): a controller with a "
                     "wrong node id, or another device")
    if result["malformed"]:
        lines.append("malformed frames: " + ", ".join(f"{k} {v}" for k, v in
                                                      sorted(result["malformed"].items())))
    if missing:
        lines.append(f"MISSING: {len(missing)} of {len(names)} nodes sent no heartbeat in "
                     f"{dt:.1f} s: {', '.join(missing)}. Check their power, the CAN wiring and "
                     "termination (120 ohm at both ends), the bitrate, and that each "
                     "controller's node id matches the config.")
    if faulty:
        lines.append("ERRORS: " + "; ".join(faulty) + ". Clear them (the drive clears errors "
                     "on activate) and find the cause if they come back.")
    if not missing and not faulty:
        lines.append(f"OK: all {len(names)} nodes seen, no errors.")
    return lines, 1 if (missing or faulty) else 0


def run(args: argparse.Namespace) -> int:
    from hal.errors import ConfigError

    if not args.listen_s > 0:
        raise ConfigError(f"--listen-s must be positive, got {args.listen_s}")
    config = load_drive_config(args.config)
    lines, code = report(config, survey(config, args.listen_s))
    print("\n".join(lines))
    return code
