#!/bin/sh
# Bring up a SocketCAN interface for the wheel-module motor controllers.
#   deploy/can0-up.sh [IFACE] [BITRATE] [RESTART_MS]     (defaults: can0 1000000 100)
# BITRATE must match the motor controllers and [drive] bitrate in configs/robot.toml.
# RESTART_MS: the controller leaves bus-off by itself after this many ms (0 = never).
set -eu
IFACE="${1:-can0}"
BITRATE="${2:-1000000}"
RESTART_MS="${3:-100}"

if ! ip link show "$IFACE" >/dev/null 2>&1; then
    echo "can0-up: no interface $IFACE; is the CAN adapter plugged in and its driver loaded?" >&2
    echo "         (lsmod | grep -i can; dmesg | grep -i can)" >&2
    exit 1
fi
ip link set "$IFACE" down 2>/dev/null || true
ip link set "$IFACE" type can bitrate "$BITRATE" restart-ms "$RESTART_MS"
ip link set "$IFACE" txqueuelen 1000
ip link set "$IFACE" up
ip -details link show "$IFACE"
echo "can0-up: $IFACE up at $BITRATE bit/s, restart-ms $RESTART_MS"
