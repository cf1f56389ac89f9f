"""The MAVLink link under a flood of junk and valid traffic, with the control loop running.

The loop's process holds what it holds on the robot, minus the hardware: the 30 Hz loop on
the wall clock (a fake drive and a camera that returns one rendered pybullet frame, so that
perception does its real work every cycle; scripted controller, safety, kinematics) and the
real :class:`robot.telemetry.MavlinkLink` with signing on, listening on a loopback port. A
second process is the outside world: a signed ground station (1 Hz heartbeat always) and,
during the flood phases, datagrams at ``--rate`` per second. Of those, ``--valid-share`` are
valid signed frames from the station (heartbeats, parameter reads and ARM commands, every one
of which must be ACKed); the rest come from another address: random bytes, start-byte junk,
frames with a bad CRC, truncated, unsigned and wrongly signed frames and replays.

Quiet and flood phases alternate (``--pairs`` of each, ``--phase-s`` long), so that a drift of
the shared machine's speed hits both alike. Prints, per phase and summed up:
    * datagrams/s sent and handled by the link (target >= 2,000/s), datagrams lost in the
      kernel's buffer, commands sent and ACKed, the link's refusal counters and faults;
    * the loop's compute per cycle (median, mean, p99), flood against quiet: the ratio of the
      medians per pair (target: within 5 %), and quiet against the next quiet (the floor: how
      much the same condition moves on this machine by itself).

    python benchmarks/bench_telemetry.py [--rate 2500] [--valid-share 0.1] [--pairs 20]
                                         [--phase-s 1.5] [--rt-priority 20] [--no-yield]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

PASSPHRASE = "bench-telemetry-passphrase"


def rendered_frame() -> np.ndarray:
    """One 320x240 frame of the pybullet world at a start pose (a flat field without pybullet)."""
    try:
        from hal.pybullet_backends import PybulletCamera
        from sim.world import PybulletWorld, WorldConfig
    except ImportError:
        image = np.zeros((240, 320, 3), np.uint8)
        image[...] = (26, 115, 31)
        return image
    with PybulletWorld(WorldConfig(seed=0, difficulty=0.0)) as world:
        world.reset()
        cam = PybulletCamera(world=world)
        cam.configure()
        return cam.read().image.copy()


# ---- the outside world (a process of its own) ------------------------------------------------
def junk_pool(rng: np.random.Generator, station, stranger, wrong, n: int = 2048) -> list:
    """``n`` junk datagrams, made once (sending them then costs the flooder next to nothing)."""
    out = []
    for k in range(n):
        kind = k % 7
        if kind == 0:
            out.append(rng.bytes(int(rng.integers(0, 280))))
        elif kind == 1:
            out.append(b"\xfd" + rng.bytes(int(rng.integers(0, 40))))
        elif kind == 2:
            out.append(b"\xfd\xff\x01")
        elif kind in (3, 4):
            frame = station.packed_command(1.0)
            i = len(frame) - 15
            out.append(frame[:i] + bytes([frame[i] ^ 0xA5]) + frame[i + 1:] if kind == 3
                       else frame[:int(rng.integers(1, len(frame)))])  # bad CRC, truncated
        elif kind == 5:
            out.append(stranger.packed_command(1.0))  # unsigned
        else:
            out.append(wrong.packed_command(1.0))  # signed with another key
    return out


def _acks(station, mav2) -> int:
    """ARM_DISARM ACKs among the datagrams waiting at the station's socket (non-blocking)."""
    n = 0
    while True:
        try:
            data, _ = station.sock.recvfrom(65535)
        except BlockingIOError:
            return n
        try:
            msgs = station.mav.parse_buffer(data) or []
        except mav2.MAVError:
            continue
        n += sum(m.get_type() == "COMMAND_ACK"
                 and m.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM for m in msgs)


def flood(port: int, rate: float, valid_share: float, flooding, stop, results) -> None:
    """Send the station's heartbeat at 1 Hz and, while ``flooding`` is set, the flood."""
    from pymavlink.dialects.v20 import common as mav2

    from robot.testing import Gcs

    os.nice(10)  # the network, not a competitor of the robot's process for the CPU
    station = Gcs(port, PASSPHRASE)
    station.sock.setblocking(False)
    attacker = Gcs(port, None)
    stranger, wrong = Gcs(port, None), Gcs(port, "not-the-key")
    rng = np.random.default_rng(0)
    pool = junk_pool(rng, station, stranger, wrong)
    replay_every = 8  # of the junk, one in 8 is a replay of a frame the robot accepted
    burst = max(1, int(rate / 200))  # a burst every 5 ms
    stats = {"sent": 0, "valid": 0, "commands": 0, "acks": 0, "phase_sent": 0, "beats": 0}
    captured: list[bytes] = []
    next_beat = next_burst = time.monotonic()
    was_flooding = False
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_beat:
            station.heartbeat()
            stats["beats"] += 1
            next_beat += 1.0
        if flooding.is_set():
            if not was_flooding:
                stats.update(phase_sent=0, t0=now)
                next_burst, was_flooding = now, True
            if now >= next_burst:
                for _ in range(burst):
                    if rng.random() < valid_share:
                        kind = rng.integers(4)
                        if kind == 0:
                            station.heartbeat()
                        elif kind == 1:
                            station.mav.param_request_read_send(1, 1, b"LOOP_RATE_HZ", -1)
                        else:
                            station.arm(True)
                            stats["commands"] += 1
                        if len(captured) < 200:
                            captured.append(station.sent[-1])
                        stats["valid"] += 1
                    elif captured and stats["sent"] % replay_every == 0:
                        attacker.sock.sendto(captured[stats["sent"] % len(captured)],
                                             attacker.addr)
                    else:
                        attacker.sock.sendto(pool[stats["sent"] % len(pool)], attacker.addr)
                    stats["sent"] += 1
                    stats["phase_sent"] += 1
                next_burst += burst / rate
        elif was_flooding:
            was_flooding = False
            results.put(("phase", stats["phase_sent"], now - stats["t0"]))
        stats["acks"] += _acks(station, mav2)
        del station.received[:], station.sent[:-1]
        wait = min(next_beat, next_burst if flooding.is_set() else next_beat) - time.monotonic()
        if wait > 0.001:
            time.sleep(min(wait, 0.002))
    end = time.monotonic() + 1.0  # the last ACKs
    while time.monotonic() < end:
        stats["acks"] += _acks(station, mav2)
        time.sleep(0.01)
    results.put(("done", stats))
    for g in (station, attacker, stranger, wrong):
        g.close()


# ---- the robot's side --------------------------------------------------------------------------
def schedstat(tid: int) -> tuple[int, int]:
    """(ns on a CPU, ns waiting for one) of a thread so far (Linux; zeros elsewhere)."""
    try:
        with open(f"/proc/self/task/{tid}/schedstat") as f:
            on_cpu, waiting, _ = (int(x) for x in f.read().split())
        return on_cpu, waiting
    except OSError:
        return 0, 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=2500.0, help="flood datagrams per second")
    ap.add_argument("--valid-share", type=float, default=0.1,
                    help="share of the flood that is valid signed traffic from the station")
    ap.add_argument("--pairs", type=int, default=20, help="quiet/flood phase pairs")
    ap.add_argument("--phase-s", type=float, default=1.5, help="length of one phase, s")
    ap.add_argument("--rt-priority", type=int, default=20,
                    help="SCHED_FIFO priority of the loop thread, as configs/robot.toml's [loop] "
                         "rt_priority (0 = off: the loop then also waits for a CPU behind "
                         "everything else on the machine)")
    ap.add_argument("--cpu", type=int, default=-1, help="pin the loop thread (-1 = off)")
    ap.add_argument("--no-yield", action="store_true",
                    help="the link does not wait for the loop's cycles (as before it did)")
    a = ap.parse_args()

    from hal.fake import FakeCamera, FakeDrive
    from robot.loop import ControlLoop, LoopConfig
    from robot.rule_controllers import ScriptedController
    from robot.safety import SafetyConfig, SafetyMonitor
    from robot.scheduling import apply_realtime
    from robot.telemetry import MavlinkLink, TelemetryConfig
    from robot.timing import WallClock

    image = rendered_frame()
    folder = tempfile.mkdtemp(prefix="bench-telemetry-")
    key = Path(folder) / "mavlink.key"
    key.write_text(PASSPHRASE + "\n")
    key.chmod(0o600)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    clock = WallClock()
    safety = SafetyMonitor(SafetyConfig(auto_arm=True))
    drive, camera = FakeDrive(clock=clock.now_ns), FakeCamera(clock=clock.now_ns)
    camera.set_image(image)
    drive.configure()
    camera.configure()
    loop = ControlLoop(drive, camera, ScriptedController(), clock,
                       LoopConfig(rate_hz=30.0, capture="inline"), safety)
    link = MavlinkLink(TelemetryConfig(enabled=True, url=f"udpin:127.0.0.1:{port}",
                                       key_file=str(key)), safety, clock.now_ns,
                       params={"LOOP_RATE_HZ": 30.0},
                       loop=None if a.no_yield else loop).start()
    loop.link = link
    ctx = mp.get_context("spawn")
    flooding, stop, results = ctx.Event(), ctx.Event(), ctx.Queue()
    peer = ctx.Process(target=flood, args=(port, a.rate, a.valid_share, flooding, stop,
                                           results), daemon=True)
    peer.start()
    previous_switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)  # as soccerbot run sets it on the wall clock
    import threading

    notes: list[str] = []

    def run_loop() -> None:
        notes.extend(apply_realtime(a.rt_priority, a.cpu))
        loop.run(end_events=())

    runner = threading.Thread(target=run_loop, daemon=True)
    runner.start()
    time.sleep(2.0)  # warm-up: numba/perception caches, the first heartbeats
    phases = []
    try:
        for i in range(2 * a.pairs):
            flood_on = i % 2 == 1
            (flooding.set if flood_on else flooding.clear)()
            c0, d0, t0 = loop.stats.compute.count, link.datagrams, time.monotonic()
            cpu0, sched0 = time.process_time(), schedstat(runner.native_id)
            time.sleep(a.phase_s)
            c1, d1, t1 = loop.stats.compute.count, link.datagrams, time.monotonic()
            sched1 = schedstat(runner.native_id)
            phases.append({"flood": flood_on, "cycles": (c0, c1), "handled": d1 - d0,
                           "s": t1 - t0, "cpu": time.process_time() - cpu0,
                           "oncpu": sched1[0] - sched0[0], "runq": sched1[1] - sched0[1]})
        flooding.clear()
        time.sleep(1.5)  # the flooder's last ACKs; the link drains its socket
    finally:
        stop.set()
        loop.request_stop()
        runner.join(5)
        sys.setswitchinterval(previous_switch)
    sent_phases, peer_stats = [], {}
    while True:
        kind, *rest = results.get(timeout=10)
        if kind == "phase":
            sent_phases.append(rest)
        else:
            peer_stats = rest[0]
            break
    peer.join(5)
    handled = link.datagrams
    loop.shutdown()
    link.close()
    report(a, loop, link, phases, sent_phases, peer_stats, handled)
    for note in notes:
        print(note)
    return 0


def report(a, loop, link, phases, sent_phases, peer, handled) -> None:
    compute = np.asarray(loop.stats.compute.values(), float) / 1e6  # ms per cycle
    offset = loop.stats.compute.count - len(compute)  # the ring keeps the latest cycles

    def cycles_of(p):
        lo, hi = (max(0, c - offset) for c in p["cycles"])
        return compute[lo:hi]

    print(f"loop 30 Hz on the wall clock (fake drive, rendered frame, perception, scripted "
          f"controller); link udpin with signing; flood {a.rate:g} datagrams/s, "
          f"{100 * a.valid_share:g} % valid signed traffic; {a.pairs} x (quiet, flood) of "
          f"{a.phase_s:g} s; {os.cpu_count()} CPUs; the link "
          f"{'works anyway' if a.no_yield else 'keeps clear of the cycles'}")
    print("per phase: compute per cycle, ms (median, mean, p99); the loop thread's time on a "
          "CPU and waiting for one, ms per cycle; the flood's datagrams/s; the process's CPU")
    print(f"{'phase':>6} {'cycles':>6} {'median':>8} {'mean':>8} {'p99':>8} {'on-cpu':>7} "
          f"{'runq':>6} {'sent/s':>8} {'CPU':>5}")
    flood_i = 0
    for p in phases:
        c = cycles_of(p)
        sent = ""
        if p["flood"] and flood_i < len(sent_phases):
            n, s = sent_phases[flood_i]
            sent = f"{n / s:8.0f}"
            flood_i += 1
        print(f"{'flood' if p['flood'] else 'quiet':>6} {len(c):6d} {np.median(c):8.3f} "
              f"{c.mean():8.3f} {np.percentile(c, 99):8.3f} {p['oncpu'] / len(c) / 1e6:7.3f} "
              f"{p['runq'] / len(c) / 1e6:6.3f} {sent:>8} {100 * p['cpu'] / p['s']:4.0f}%")
    quiet = [cycles_of(p) for p in phases if not p["flood"]]
    flooded = [cycles_of(p) for p in phases if p["flood"]]
    ratio = [np.median(f) / np.median(q) for q, f in zip(quiet, flooded)]
    floor = [np.median(b) / np.median(q) for q, b in zip(quiet, quiet[1:])]
    q_all, f_all = np.concatenate(quiet), np.concatenate(flooded)
    sent = sum(n for n, _ in sent_phases)
    seconds = sum(s for _, s in sent_phases)
    lost = sent + peer.get("beats", 0) - handled
    print(f"compute per cycle, ms: quiet median {np.median(q_all):.3f} mean {q_all.mean():.3f}"
          f" p99 {np.percentile(q_all, 99):.3f}; flood median {np.median(f_all):.3f} mean "
          f"{f_all.mean():.3f} p99 {np.percentile(f_all, 99):.3f}")
    print(f"flood/quiet, ratio of the medians per pair: median {np.median(ratio):.3f} "
          f"(quartiles {np.percentile(ratio, 25):.3f} .. {np.percentile(ratio, 75):.3f}); "
          f"all flood cycles/all quiet cycles {np.median(f_all) / np.median(q_all):.3f}; "
          "target 0.95 .. 1.05")
    if floor:
        print(f"floor, a quiet phase/the quiet phase before: median {np.median(floor):.3f} "
              f"(quartiles {np.percentile(floor, 25):.3f} .. {np.percentile(floor, 75):.3f})")
    print(f"link: {sent / seconds:.0f} datagrams/s of flood (target >= 2000), {sent} sent, "
          f"{handled} handled with the station's heartbeats, {max(lost, 0)} lost; ARM "
          f"commands {peer.get('commands', 0)}, ACKed {peer.get('acks', 0)}; faults "
          f"{link.faults}; refused {link.rejected}")
    print(f"loop: {loop.stats.cycles} cycles, overruns {loop.stats.overruns}, skipped "
          f"deadlines {loop.stats.skipped_deadlines}")


if __name__ == "__main__":
    sys.exit(main())
