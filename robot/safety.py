"""Safety: command and slew limits, stop conditions, the arm state and the e-stop latch.

The decisions are pure functions (:func:`stop_reasons`, :func:`limit_command`), called by the
control loop every cycle; :class:`SafetyMonitor` holds the little state that must persist
(armed, e-stop latch, consecutive overruns) behind a lock, because the MAVLink thread arms,
disarms and e-stops while the loop thread reads.

Rules:
    * Motion only when armed. Arming is refused while the e-stop is latched.
    * Stop the motors (zero speed, this cycle, without slew limiting) when
        - the newest camera frame is older than ``frame_timeout_s`` (200 ms),
        - the drive reports a fault (a lost CAN node, a motor error),
        - ``max_consecutive_overruns`` deadlines in a row were missed,
        - the estimator's input (the feature vector) is not finite,
        - the ground station's heartbeat is older than ``gcs_timeout_s`` (3 s) while
          ``require_gcs`` is set (before the first heartbeat it counts as lost),
        - the e-stop is latched.
      Every condition but the latch clears by itself when its cause goes away.
    * The e-stop latch is set by a forced disarm (MAVLink) or :meth:`SafetyMonitor.estop`,
      and only :meth:`SafetyMonitor.local_reset` clears it (on the robot: ``SIGUSR1`` to the
      ``soccerbot run`` process, i.e. someone with a shell on the robot, never the radio link).
    * Normal commands are clipped to the speed and steering limits and slew-limited (module
      speed by ``max_accel_mps2``, steering by ``max_steer_rate_rps``). Each module is limited
      on its own, so during a slew the four modules are briefly not on one common ICR; the
      drive's own motor dynamics smooth this further.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from hal.types import DriveCommand, WheelCommand
from spec.field import MODULE_STEER_LIMIT_RAD, VMAX_MPS

# Reason names, used in STATUSTEXT, the recording and the tests.
NOT_ARMED = "not_armed"
ESTOP = "estop_latched"
FRAME_STALE = "frame_stale"
DRIVE_FAULT = "drive_fault"
OVERRUNS = "overruns"
NONFINITE = "nonfinite_features"
GCS_LOST = "gcs_heartbeat_lost"
SHUTDOWN = "shutdown"


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits and watchdog thresholds.

    Attributes:
        max_speed_mps: largest |module speed| the loop commands.
        max_steer_rad: largest |module steering angle|.
        max_accel_mps2: slew limit of each module's speed (m/s per second).
        max_steer_rate_rps: slew limit of each module's steering angle (rad/s).
        frame_timeout_s: stop when the newest frame is older than this.
        max_consecutive_overruns: stop after this many missed deadlines in a row.
        require_gcs: motion needs a ground-station heartbeat no older than ``gcs_timeout_s``.
        gcs_timeout_s: ground-station heartbeat timeout.
        auto_arm: arm at start-up (simulator only; on the robot arming comes from the GCS).
    """

    max_speed_mps: float = VMAX_MPS
    max_steer_rad: float = MODULE_STEER_LIMIT_RAD
    max_accel_mps2: float = 4.0
    max_steer_rate_rps: float = 2 * math.pi
    frame_timeout_s: float = 0.2
    max_consecutive_overruns: int = 3
    require_gcs: bool = False
    gcs_timeout_s: float = 3.0
    auto_arm: bool = False

    def __post_init__(self) -> None:
        for name in ("max_speed_mps", "max_accel_mps2", "max_steer_rate_rps",
                     "frame_timeout_s", "gcs_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not 0 < self.max_steer_rad <= math.pi:
            raise ValueError(f"max_steer_rad must be in (0, pi], got {self.max_steer_rad}")
        if self.max_consecutive_overruns < 1:
            raise ValueError(
                f"max_consecutive_overruns must be >= 1, got {self.max_consecutive_overruns}")


def stop_reasons(
    cfg: SafetyConfig,
    *,
    now_ns: int,
    frame_stamp_ns: int | None,
    drive_faults: tuple[str, ...],
    consecutive_overruns: int,
    features_finite: bool,
    gcs_heartbeat_ns: int | None,
    armed: bool,
    estop_latched: bool,
) -> tuple[str, ...]:
    """Why the motors must stop now (empty tuple = motion allowed). Pure.

    Args:
        cfg: thresholds.
        now_ns: the loop's clock now.
        frame_stamp_ns: capture time of the newest frame (None: no frame yet).
        drive_faults: the drive's fault texts this cycle.
        consecutive_overruns: missed deadlines in a row, this cycle included.
        features_finite: the feature vector holds no NaN/inf.
        gcs_heartbeat_ns: when the last ground-station heartbeat arrived, on the loop's clock.
        armed: the arm state.
        estop_latched: the e-stop latch.
    """
    out = []
    if estop_latched:
        out.append(ESTOP)
    if not armed:
        out.append(NOT_ARMED)
    if frame_stamp_ns is None or now_ns - frame_stamp_ns > cfg.frame_timeout_s * 1e9:
        out.append(FRAME_STALE)
    if drive_faults:
        out.append(DRIVE_FAULT)
    if consecutive_overruns >= cfg.max_consecutive_overruns:
        out.append(OVERRUNS)
    if not features_finite:
        out.append(NONFINITE)
    if cfg.require_gcs and (gcs_heartbeat_ns is None
                            or now_ns - gcs_heartbeat_ns > cfg.gcs_timeout_s * 1e9):
        out.append(GCS_LOST)
    return tuple(out)


def limit_command(cfg: SafetyConfig, command: DriveCommand, previous: DriveCommand,
                  dt_s: float) -> DriveCommand:
    """Clip ``command`` to the limits and slew-limit it from ``previous`` over ``dt_s``. Pure.

    Raises:
        ValueError: the command is not finite (the loop never sends such a command).
    """
    if not command.is_finite():
        raise ValueError(f"command holds NaN or inf: {command}")
    dt = max(float(dt_s), 0.0)
    dv, ds = cfg.max_accel_mps2 * dt, cfg.max_steer_rate_rps * dt
    vmax, smax = cfg.max_speed_mps, cfg.max_steer_rad
    # plain floats: called every cycle on 4 modules (numpy's per-call cost would be ~0.06 ms)
    return DriveCommand(tuple(
        WheelCommand(_clip(_clip(m.speed_mps, -vmax, vmax), p.speed_mps - dv, p.speed_mps + dv),
                     _clip(_clip(m.steer_rad, -smax, smax), p.steer_rad - ds, p.steer_rad + ds))
        for m, p in zip(command.modules, previous.modules)))


def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float (``hi`` wins where ``lo > hi``, as in numpy)."""
    return float(min(max(x, lo), hi))


class SafetyMonitor:
    """Arm state, e-stop latch and overrun count; thread-safe.

    The MAVLink thread calls :meth:`arm`, :meth:`disarm`, :meth:`estop`; the loop calls
    :meth:`check` every cycle; :meth:`local_reset` is wired to a local input only.
    """

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self._lock = threading.Lock()
        self._armed = bool(self.config.auto_arm)
        self._estop = False
        self._estop_reason = ""
        self.consecutive_overruns = 0

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def estop_latched(self) -> bool:
        return self._estop

    @property
    def estop_reason(self) -> str:
        return self._estop_reason

    def arm(self) -> tuple[bool, str]:
        """Request motion. Returns ``(accepted, why)``; refused while the e-stop is latched."""
        with self._lock:
            if self._estop:
                return False, f"e-stop latched ({self._estop_reason}); local reset needed"
            self._armed = True
            return True, "armed"

    def disarm(self) -> None:
        with self._lock:
            self._armed = False

    def estop(self, reason: str = "e-stop") -> None:
        """Latch the e-stop and disarm; only :meth:`local_reset` clears it."""
        with self._lock:
            self._estop = True
            self._estop_reason = reason
            self._armed = False

    def local_reset(self) -> None:
        """Clear the e-stop latch (stays disarmed: arming is a separate, deliberate step)."""
        with self._lock:
            self._estop = False
            self._estop_reason = ""

    def note_cycle(self, overran: bool) -> None:
        """Count consecutive overruns (called by the loop once per cycle)."""
        self.consecutive_overruns = self.consecutive_overruns + 1 if overran else 0

    def check(self, *, now_ns: int, frame_stamp_ns: int | None, drive_faults: tuple[str, ...],
              features_finite: bool, gcs_heartbeat_ns: int | None) -> tuple[str, ...]:
        """The stop reasons of this cycle (see :func:`stop_reasons`)."""
        with self._lock:
            armed, estop = self._armed, self._estop
        return stop_reasons(
            self.config, now_ns=now_ns, frame_stamp_ns=frame_stamp_ns,
            drive_faults=drive_faults, consecutive_overruns=self.consecutive_overruns,
            features_finite=features_finite, gcs_heartbeat_ns=gcs_heartbeat_ns,
            armed=armed, estop_latched=estop,
        )
