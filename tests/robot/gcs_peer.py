"""A minimal pymavlink ground station for the link tests (a real peer on loopback UDP).

Run as a script to poke a running ``soccerbot run``:
    python tests/robot/gcs_peer.py --port 14550 --key FILE arm|disarm|force-disarm|params
"""

from __future__ import annotations

import argparse
import hashlib
import socket
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mav2

from robot.telemetry import signing_timestamp_now


class Gcs:
    """Sends to the robot's ``udpin`` port, reads everything it answers."""

    def __init__(self, port: int, passphrase: str | None = None, system_id: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addr = ("127.0.0.1", port)
        self.sent: list[bytes] = []
        gcs = self

        class _W:
            def write(self, buf):
                gcs.sent.append(bytes(buf))
                gcs.sock.sendto(bytes(buf), gcs.addr)

        self.mav = mav2.MAVLink(_W(), system_id, 190)
        if passphrase is not None:
            self.mav.signing.secret_key = hashlib.sha256(passphrase.encode()).digest()
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = signing_timestamp_now()
            self.mav.signing.allow_unsigned_callback = lambda *_: True
        self.received: list = []

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def arm(self, arm: bool = True, force: bool = False) -> None:
        self.mav.command_long_send(1, 1, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                   1.0 if arm else 0.0, 21196.0 if force else 0.0,
                                   0, 0, 0, 0, 0)

    def replay_last(self) -> None:
        self.sock.sendto(self.sent[-1], self.addr)

    def poll(self, seconds: float) -> list:
        """Read for ``seconds``; returns the messages (also kept for :meth:`wait_for`)."""
        end = time.monotonic() + seconds
        out = []
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            out.extend(self.mav.parse_buffer(data) or [])
        self.received.extend(out)
        return out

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
            self.poll(0.05)

    def close(self) -> None:
        self.sock.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=14550)
    ap.add_argument("--key", help="file holding the signing passphrase")
    ap.add_argument("action", choices=["arm", "disarm", "force-disarm", "params", "watch"])
    a = ap.parse_args()
    gcs = Gcs(a.port, Path(a.key).read_text().strip() if a.key else None)
    gcs.heartbeat()
    if a.action == "params":
        gcs.mav.param_request_list_send(1, 1)
    elif a.action != "watch":
        gcs.arm(a.action == "arm", a.action == "force-disarm")
    for m in gcs.poll(2.0):
        print(m)


if __name__ == "__main__":
    main()
