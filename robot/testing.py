"""A minimal pymavlink ground station for the link tests (a real peer on loopback UDP).

Run as a script to poke a running ``soccerbot run``:
    python -m robot.testing --listen 14550 --key FILE arm|disarm|force-disarm|params
    python -m robot.testing --port 14551 --key FILE watch     (robot on udpin:...:14551)
"""

from __future__ import annotations

import argparse
import hashlib
import socket
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mav2

from robot.mavlink_wire import signing_timestamp_now
from robot.safety import SafetyMonitor
from robot.telemetry import MavlinkLink, TelemetryConfig

ARM_DISARM = mav2.MAV_CMD_COMPONENT_ARM_DISARM
PASS = "soccerbot-test-passphrase"
ACCEPTED, DENIED, UNSUPPORTED, FAILED = 0, 2, 3, 4


def free_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_key(folder: Path, passphrase: str = PASS, mode: int = 0o600) -> Path:
    """A key file ``folder/mavlink.key`` holding ``passphrase`` with ``mode``."""
    path = Path(folder) / "mavlink.key"
    path.write_text(passphrase + "\n")
    path.chmod(mode)
    return path


def wait_until(pred, timeout: float = 3.0, step: float = 0.001) -> bool:
    """Whether ``pred()`` came true within ``timeout`` s (checked every ``step`` s)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return False


def start_link(key: Path, url: str | None = None, **kw) -> MavlinkLink:
    """A signed link at 5 Hz on ``url`` (default: ``udpin`` on a free port, kept in
    ``link.port``); ``kw`` go to :class:`MavlinkLink` (``safety`` defaults to a new one)."""
    port = free_port()
    cfg = TelemetryConfig(enabled=True, url=url or f"udpin:127.0.0.1:{port}",
                          key_file=str(key), heartbeat_hz=5.0)
    kw.setdefault("figures", lambda: {"loop_p99ms": 1.5})
    kw.setdefault("params", {"LOOP_RATE_HZ": 30.0, "GCS_TO_S": 3.0})
    ln = MavlinkLink(cfg, kw.pop("safety", None) or SafetyMonitor(), time.monotonic_ns,
                     **kw).start()
    ln.port = port
    return ln


class Gcs:
    """A ground station on its own UDP socket: signs with ``passphrase`` (None: unsigned).

    Args:
        port: the robot's ``udpin`` port to send to (None: wait for the robot's first
            datagram, as a ground station listening for a ``udpout`` robot does).
        passphrase: the signing passphrase, or None to send unsigned frames.
        system_id: our MAVLink system id.
        listen_port: the local port to bind (0: any).
        link_id: the signing link id.
        timestamp: the first signing timestamp (default: now).
    """

    def __init__(self, port: int | None, passphrase: str | None = None, system_id: int = 255,
                 listen_port: int = 0, link_id: int = 1, timestamp: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", listen_port))
        self.sock.settimeout(0.02)
        self.addr = ("127.0.0.1", port) if port is not None else None
        self.sent: list[bytes] = []
        gcs = self

        class _W:
            def write(self, buf):
                gcs.send_raw(bytes(buf))

        self.mav = mav2.MAVLink(_W(), system_id, 190)
        if passphrase is not None:
            self.mav.signing.secret_key = hashlib.sha256(passphrase.encode()).digest()
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = (signing_timestamp_now() if timestamp is None
                                          else timestamp)
        self.received: list = []

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def send_raw(self, data: bytes) -> None:
        """Send one datagram as it is (and keep it in ``sent``)."""
        self.sent.append(bytes(data))
        self.sock.sendto(bytes(data), self.addr)

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def arm(self, arm: bool = True, force: bool = False) -> None:
        self.command(1.0 if arm else 0.0, 21196.0 if force else 0.0)

    def command(self, param1: float, param2: float = 0.0, command: int = ARM_DISARM) -> None:
        """A COMMAND_LONG to system 1, component 1."""
        self.mav.command_long_send(1, 1, command, 0, param1, param2, 0, 0, 0, 0, 0)

    def packed_command(self, param1: float, param2: float = 0.0,
                       command: int = ARM_DISARM) -> bytes:
        """The bytes of a (signed, if we sign) COMMAND_LONG, not sent."""
        msg = self.mav.command_long_encode(1, 1, command, 0, param1, param2, 0, 0, 0, 0, 0)
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def poll(self, seconds: float) -> list:
        """Read for ``seconds``; returns the messages (also kept for :meth:`wait_for`)."""
        end = time.monotonic() + seconds
        out = []
        while time.monotonic() < end:
            out.extend(self._read_one())
        return out

    def _read_one(self) -> list:
        """The messages of the next datagram (waits up to the socket timeout, 20 ms)."""
        try:
            data, addr = self.sock.recvfrom(65535)
        except TimeoutError:
            return []
        if self.addr is None:
            self.addr = addr
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mav2.MAVError:
            msgs = []
        self.received.extend(msgs)
        return msgs

    def wait_for(self, kind: str, pred=lambda m: True, timeout: float = 3.0):
        """The oldest not yet consumed message of ``kind`` matching ``pred`` (or None)."""
        end = time.monotonic() + timeout
        while True:
            for i, m in enumerate(self.received):
                if m.get_type() == kind and pred(m):
                    del self.received[i]
                    return m
            if time.monotonic() >= end:
                return None
            self._read_one()

    def ack(self, command: int = ARM_DISARM, timeout: float = 3.0):
        """The next COMMAND_ACK of ``command`` (None if none within ``timeout``)."""
        return self.wait_for("COMMAND_ACK", lambda m: m.command == command, timeout)

    def close(self) -> None:
        self.sock.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--listen", type=int, default=14550,
                       help="listen here for a udpout robot (default 14550)")
    where.add_argument("--port", type=int, help="send to a udpin robot on this port")
    ap.add_argument("--key", help="file holding the signing passphrase")
    ap.add_argument("action", choices=["arm", "disarm", "force-disarm", "params", "watch"])
    a = ap.parse_args()
    passphrase = Path(a.key).read_text().strip() if a.key else None
    if a.port is not None:
        gcs = Gcs(a.port, passphrase)
    else:
        gcs = Gcs(None, passphrase, listen_port=a.listen)
        if gcs.wait_for("HEARTBEAT", timeout=5.0) is None:
            raise SystemExit(f"no heartbeat from a robot on port {a.listen} within 5 s")
    gcs.heartbeat()
    if a.action == "params":
        gcs.mav.param_request_list_send(1, 1)
    elif a.action != "watch":
        gcs.arm(a.action == "arm", a.action == "force-disarm")
    for m in gcs.poll(2.0):
        print(m)


if __name__ == "__main__":
    main()
