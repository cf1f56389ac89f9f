"""What the control loop records, every cycle and every decision (channels: ``logs.channels``).

Per perceived frame (stamped with the frame's capture time):
    ``/perception/features`` (with ``frame_seq`` and the loop ``step``); for every
    ``record_images_every``-th frame also ``/camera/image`` and ``/perception/overlay``.
Per decision (a call of the controller; stamped with the cycle's time):
    ``/policy/action`` (action, module, Q-values, the action in effect before), and for a
    controller with a state pipeline ``/estimator/state`` (each object's state, lost code,
    age) and ``/state/discrete`` (the codes), all with ``step``, ``trial`` and the
    ``frame_seq`` of the features decided on.
Per cycle:
    ``/drive/command``, ``/drive/state``, ``/safety/state``, ``/sim/ground_truth`` (in the
    simulator), the CAN frames sent and received since the last cycle (``/can/frames``, when
    the drive is CAN and ``[loop] record_can_frames``), trial events, ``/loop/timing``.

Everything handed over is either immutable or built fresh here; the recorder encodes it on
its own thread. Camera images are handed over without a copy: every camera of ``hal`` returns
a new array per frame and the loop never writes into one (a camera that reuses its buffer
must copy in ``read``). ``step`` is the loop's cycle index (0-based, counted over the whole run) and
``trial`` the index of :meth:`robot.loop.ControlLoop.run` calls (the controller is reset at
each): a replay matches frames and decisions by them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from spec.kinematics import ACTIONS


class CanFrameTap:
    """Collects the CAN frames a drive sends and receives until the loop takes them.

    Pass to ``hal.can_drive.CanDrive.tap``; ``record`` may be called from the drive's
    receive thread, :meth:`drain` from the loop's thread (a lock around a list: the loop takes
    the whole list at once, whatever its length).

    Args:
        clock: stamp of a frame, ns, on the loop's recorded time base (the loop clock plus
            its ``stamp_offset_ns``; called in ``record``).
        maxlen: frames kept before new ones are dropped (counted in ``dropped``).
    """

    def __init__(self, clock: Callable[[], int] = time.monotonic_ns,
                 maxlen: int = 8192) -> None:
        import threading

        self.clock = clock
        self.maxlen = int(maxlen)
        self._frames: list = []
        self._lock = threading.Lock()
        self.dropped = 0

    def record(self, frame: Any, *, rx: bool = True) -> None:
        frame.is_rx = rx
        item = (self.clock(), frame)
        with self._lock:
            if len(self._frames) >= self.maxlen:
                self.dropped += 1
                return
            self._frames.append(item)

    def drain(self) -> list[tuple[int, Any]]:
        """``(stamp_ns, can.Message)`` pairs, oldest first; empties the tap."""
        with self._lock:
            out, self._frames = self._frames, []
        return out


class LoopRecorder:
    """Hands the loop's data to a recorder (``write``/``write_image``, never blocking).

    Args:
        recorder: a :class:`logs.Recorder` (or anything with ``write(topic, msg, stamp)``).
        images_every: record every n-th camera frame (0 = none).
        truth: the simulator's true poses (``PybulletWorld.poses``), or None.
        can_tap: a :class:`CanFrameTap` attached to the drive, or None.
    """

    def __init__(self, recorder, images_every: int = 3,
                 truth: Callable[[], dict] | None = None,
                 can_tap: CanFrameTap | None = None) -> None:
        self.rec = recorder
        self.images_every = int(images_every)
        self.truth = truth
        self.can_tap = can_tap
        self._recorded_seq = -1
        self._last_stop = ""
        self._last_stop_step = -1
        self._has_images = hasattr(recorder, "write_image")

    def frame(self, frame, features, step: int, off: int) -> None:
        """A newly perceived frame and its features (None when perception failed)."""
        rec = self.rec
        stamp = frame.stamp_ns + off
        every = self.images_every
        msg = None
        if features is not None:
            h, w = frame.image.shape[:2]
            # One dict for the features and the overlay (read-only from here on).
            msg = {"ball": features.ball, "goal": features.goal, "robot": features.robot,
                   "ball_visible": bool(features.ball_visible),
                   "goal_visible": bool(features.goal_visible),
                   "robot_visible": bool(features.robot_visible),
                   "frame_seq": int(frame.seq), "step": step, "width": w, "height": h}
            rec.write("/perception/features", msg, stamp)
        if every and frame.seq % every == 0 and frame.seq != self._recorded_seq:
            self._recorded_seq = frame.seq
            if self._has_images:
                rec.write_image("/camera/image", frame.image, stamp, seq=frame.seq,
                                copy=False)
            else:
                rec.write("/camera/image", frame, stamp)
            if msg is not None:
                rec.write("/perception/overlay", msg, stamp)

    def decision(self, stamp: int, step: int, trial: int, frame_seq: int, action: int,
                 info: dict) -> None:
        """One controller decision; ``info`` is the controller's ``explain()`` (or {})."""
        rec = self.rec
        a = ACTIONS[action]
        head = {"step": step, "trial": trial, "frame_seq": frame_seq}
        msg = {**head, "action": a.index, "v": a.v, "phi": a.phi, "name": a.name,
               "module": info.get("module", ""), "decided": bool(info.get("decided", True)),
               "random": info.get("module") in ("random", "explore")}
        for key in ("previous_action", "q_values", "q_shoot", "q_avoid"):
            if key in info:
                msg[key] = info[key]
        rec.write("/policy/action", msg, stamp)
        if "states" in info:
            rec.write("/estimator/state", {**head, **info["states"]}, stamp)
        if "codes" in info:
            rec.write("/state/discrete", {**head, **info["codes"]}, stamp)

    def cycle(self, stamp: int, step: int, applied, drive_state, safety, reasons,
              events: list[str], off: int) -> None:
        """What every cycle records (drive, safety, ground truth, CAN frames, events)."""
        rec = self.rec
        rec.write("/drive/command", applied, stamp)
        if drive_state is not None:
            rec.write("/drive/state", drive_state, stamp)
        if reasons:
            self._last_stop, self._last_stop_step = ",".join(reasons), step
        rec.write("/safety/state", {
            "step": step, "armed": bool(safety.armed), "estop": bool(safety.estop_latched),
            "moving": not reasons, "stop_reasons": list(reasons),
            "last_stop_reason": self._last_stop, "last_stop_step": self._last_stop_step},
            stamp)
        if self.truth is not None:
            poses = self.truth()
            rec.write("/sim/ground_truth", {"learner": poses["learner"], "keeper":
                                            poses["keeper"], "ball": poses["ball"],
                                            "step": step}, stamp)
        if self.can_tap is not None:
            frames = self.can_tap.drain()
            if frames and hasattr(rec, "write_batch"):
                rec.write_batch("/can/frames", frames)
            else:
                for t, frame in frames:
                    rec.write("/can/frames", frame, t)
        for e in events:
            rec.write("/trial/event", {"event": e, "step": step}, stamp)
