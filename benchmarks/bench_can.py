"""CAN drive throughput, latency and CPU on the python-can virtual bus.

8 axes at 100 Hz set-points (the control loop, absolute deadlines) with 100 Hz encoder feedback
and 10 Hz heartbeats from the simulated nodes (~1,700 frames/s), for ``--duration`` seconds.
Prints frames/s on the bus, set-point -> encoder-estimate latency (median, p99; target p99 <
2 ms) and the process CPU share (target < 30 % of one core). The simulated nodes run in the
same process (the virtual bus is in-process), so the CPU figure covers both ends of the bus.

Also compares encoding one control cycle's 8 set-points with cantools (the DBC) and with
plain ``struct`` (what CanDrive uses).

    python benchmarks/bench_can.py [--duration 60]
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hal import can_protocol as cp  # noqa: E402
from hal.can_drive import CanDrive, CanDriveConfig  # noqa: E402
from hal.can_sim_node import SimMotorControllers  # noqa: E402
from hal.errors import DriveFaultError  # noqa: E402
from hal.types import DriveCommand  # noqa: E402


def bench_encoding(cycles: int = 20_000) -> tuple[float, float]:
    """Microseconds to encode one cycle's 8 set-points: (struct, cantools)."""
    import cantools

    db = cantools.database.load_file(str(cp.DBC_PATH))
    vel = [db.get_message_by_frame_id(cp.arbitration_id(n, cp.Command.SET_INPUT_VEL))
           for n in cp.DEFAULT_DRIVE_NODE_IDS]
    pos = [db.get_message_by_frame_id(cp.arbitration_id(n, cp.Command.SET_INPUT_POS))
           for n in cp.DEFAULT_STEER_NODE_IDS]
    t0 = time.perf_counter()
    for k in range(cycles):
        v = 0.001 * k
        for n in cp.DEFAULT_DRIVE_NODE_IDS:
            cp.encode_input_vel(n, v)
        for n in cp.DEFAULT_STEER_NODE_IDS:
            cp.encode_input_pos(n, v)
    t_struct = (time.perf_counter() - t0) / cycles * 1e6
    n_ct = cycles // 10
    t0 = time.perf_counter()
    for k in range(n_ct):
        v = 0.001 * k
        for m in vel:
            m.encode({"Input_Vel": v, "Input_Torque_FF": 0.0})
        for m in pos:
            m.encode({"Input_Pos": v, "Vel_FF": 0.0, "Torque_FF": 0.0})
    t_cantools = (time.perf_counter() - t0) / n_ct * 1e6
    return t_struct, t_cantools


def bench_floor(rounds: int = 500) -> np.ndarray:
    """Bare python-can virtual-bus ping-pong between two threads, ms: this machine's floor."""
    import threading

    import can

    channel = f"floor-{uuid.uuid4().hex}"
    a = can.Bus(interface="virtual", channel=channel)
    b = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            m = b.recv(0.01)
            if m is not None:
                b.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data,
                                   is_extended_id=False))

    thread = threading.Thread(target=echo)
    thread.start()
    lat = []
    try:
        for _ in range(rounds):
            t0 = time.perf_counter_ns()
            a.send(can.Message(arbitration_id=1, data=bytes(8), is_extended_id=False))
            if a.recv(0.5) is not None:
                lat.append(time.perf_counter_ns() - t0)
            time.sleep(0.01)
    finally:
        stop.set()
        thread.join()
        a.shutdown()
        b.shutdown()
    return np.array(lat) / 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="seconds of traffic (60)")
    p.add_argument("--rate", type=float, default=100.0, help="set-point rate, Hz (100)")
    p.add_argument("--switch-interval-ms", type=float, default=0.5,
                   help="sys.setswitchinterval for the run, ms (Python's default is 5)")
    args = p.parse_args(argv)
    sys.setswitchinterval(args.switch_interval_ms / 1000)

    t_struct, t_cantools = bench_encoding()
    print(f"encode 8 set-points: struct {t_struct:.1f} us/cycle, cantools {t_cantools:.1f} "
          f"us/cycle ({t_cantools / t_struct:.0f}x); at 100 Hz: struct "
          f"{t_struct * 1e-2:.3f} %, cantools {t_cantools * 1e-2:.3f} % of a core "
          "-> CanDrive uses struct")

    floor = bench_floor()
    print(f"floor: bare virtual-bus ping-pong between 2 threads: median {np.median(floor):.3f} "
          f"ms, p99 {np.percentile(floor, 99):.3f} ms (scheduling noise of this machine)")

    channel = f"bench-{uuid.uuid4().hex}"
    period_ns = int(1e9 / args.rate)
    with SimMotorControllers(channel=channel) as nodes:
        nodes.start()
        drive = CanDrive(CanDriveConfig(channel=channel))
        with drive:
            drive.activate()
            drive.feedback_latencies_ns()
            rx0, tx0 = drive.stats.get("rx_frames", 0), drive.stats.get("tx_frames", 0)
            cpu0, wall0 = time.process_time(), time.perf_counter()
            start = time.monotonic_ns()
            deadline = start
            cycles = overruns = 0
            fault_events: list[str] = []
            end = start + int(args.duration * 1e9)
            while deadline < end:
                k = cycles
                s = 0.3 * np.sin(np.full(4, k * 0.01))
                try:
                    drive.write(DriveCommand.from_arrays(s, 0.5 * s))
                except DriveFaultError as err:  # e.g. this process starved > 250 ms
                    fault_events.append(f"{(time.monotonic_ns() - start) / 1e9:.1f} s: {err}")
                    drive.deactivate()
                    drive.activate()
                drive.read()
                cycles += 1
                deadline += period_ns
                sleep_ns = deadline - time.monotonic_ns()
                if sleep_ns > 0:
                    time.sleep(sleep_ns / 1e9)
                else:
                    overruns += 1
            wall = time.perf_counter() - wall0
            cpu = time.process_time() - cpu0
            stats = drive.stats
            lat = drive.feedback_latencies_ns() / 1e6
            faults = drive.read().faults
    rx = stats.get("rx_frames", 0) - rx0
    tx = stats.get("tx_frames", 0) - tx0
    bits = rx * cp.frame_bits(8) + tx * cp.frame_bits(8)
    print(f"duration {wall:.1f} s, {cycles} cycles at {args.rate:g} Hz, {overruns} overruns")
    print(f"frames/s: {(rx + tx) / wall:.0f} (host tx {tx / wall:.0f}, rx {rx / wall:.0f}); "
          f"bus load at 1 Mbit/s ~{100 * bits / wall / 1e6:.0f} %")
    if len(lat):
        p90, p95 = np.percentile(lat, [90, 95])
        print(f"set-point -> feedback latency: median {np.median(lat):.3f} ms, p90 {p90:.3f} "
              f"ms, p95 {p95:.3f} ms, p99 "
              f"{np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms (n={len(lat)}) "
              f"[target p99 < 2 ms: {'met' if np.percentile(lat, 99) < 2 else 'NOT met'}]")
    print(f"process CPU: {100 * cpu / wall:.1f} % of one core (drive + 8 simulated nodes) "
          f"[target < 30 %: {'met' if cpu / wall < 0.3 else 'NOT met'}]")
    print(f"drive faults during the run (re-activated each time): {len(fault_events)}")
    for text in fault_events[:5]:
        print(f"  {text[:300]}")
    malformed = {k: v for k, v in stats.items() if k.startswith("malformed")}
    print(f"faults: {list(faults) or 'none'}; malformed: {malformed or 'none'}; "
          f"node stats: {dict(nodes.stats)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
