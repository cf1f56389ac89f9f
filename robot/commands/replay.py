"""``soccerbot replay FILE``: re-run perception on recorded frames, compare with the log.

For every frame on ``/camera/image`` the recorded ``/perception/features`` message of that
frame is looked up (one whose ``frame_seq`` field is the frame's sequence number, or else
one stamped with the frame's ``stamp_ns``: the recorder's users must do one of the two), the
features are computed again with ``perception.extract_features`` and the distance is
reported per object (ball, goal, robot: mean and max absolute difference of the normalised
features) together with how often the visibility flags disagree.

JPEG is lossy, so re-running perception on a JPEG-logged frame need not give exactly what
the robot computed from the raw frame; record with ``image_format = "png"`` to check for an
exact match. Re-running the estimator and the policy on the replayed features (and comparing
with ``/estimator/state`` and ``/policy/action``) is not done yet.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

OBJECTS = {"ball": 4, "goal": 11, "robot": 5}


@dataclass
class ReplayReport:
    """Distances between replayed and recorded features.

    Attributes:
        frames: frames read.
        matched: frames that had a recorded features message with the same stamp.
        mean_abs: object -> mean |replayed - recorded| over matched frames and components.
        max_abs: object -> largest |replayed - recorded|.
        visibility_mismatches: object -> frames whose visible flag differs.
    """

    frames: int = 0
    matched: int = 0
    mean_abs: dict[str, float] = field(default_factory=dict)
    max_abs: dict[str, float] = field(default_factory=dict)
    visibility_mismatches: dict[str, int] = field(default_factory=dict)

    def format(self) -> str:
        lines = [f"frames: {self.frames}, with recorded features: {self.matched}"]
        if self.frames and not self.matched:
            lines.append("  no features message matches a frame: record /perception/features "
                         "with the frame's stamp_ns or a frame_seq field")
        for obj in OBJECTS:
            if obj in self.mean_abs:
                lines.append(f"  {obj:<5} mean |d| {self.mean_abs[obj]:.4g}  max |d| "
                             f"{self.max_abs[obj]:.4g}  visibility mismatches "
                             f"{self.visibility_mismatches[obj]}")
        lines.append("estimator and policy replay: not implemented yet")
        return "\n".join(lines)


def _as_array(values, n: int) -> np.ndarray:
    arr = np.array([np.nan if v is None else v for v in (values or [])], dtype=float)
    return arr if arr.shape == (n,) else np.full(n, np.nan)


def compare_features(path: str, extract: Callable[[np.ndarray], object],
                     topic: str = "/camera/image", limit: int | None = None) -> ReplayReport:
    """Re-run ``extract`` (image -> Features-like object) on the frames of ``path``.

    Raises:
        logs.errors.LogError: the file is damaged (recover it first).
    """
    from logs.reader import read_messages

    by_stamp, by_seq = {}, {}
    for m in read_messages(path, "/perception/features"):
        if isinstance(m.value.get("frame_seq"), int):
            by_seq[m.value["frame_seq"]] = m.value
        else:
            by_stamp[m.stamp_ns] = m.value
    sums = {o: 0.0 for o in OBJECTS}
    maxes = {o: 0.0 for o in OBJECTS}
    counts = {o: 0 for o in OBJECTS}
    vis = {o: 0 for o in OBJECTS}
    report = ReplayReport()
    for msg in read_messages(path, topic):
        if limit is not None and report.frames >= limit:
            break
        report.frames += 1
        rec = by_seq.get(msg.sequence, by_stamp.get(msg.stamp_ns))
        if rec is None:
            continue
        report.matched += 1
        feats = extract(msg.value)
        for obj, n in OBJECTS.items():
            diff = np.abs(np.asarray(getattr(feats, obj), float) - _as_array(rec.get(obj), n))
            diff = diff[np.isfinite(diff)]
            sums[obj] += float(diff.sum())
            counts[obj] += diff.size
            maxes[obj] = max(maxes[obj], float(diff.max(initial=0.0)))
            flag = f"{obj}_visible"
            if flag in rec and bool(rec[flag]) != bool(getattr(feats, flag)):
                vis[obj] += 1
    if report.matched:
        report.mean_abs = {o: sums[o] / counts[o] if counts[o] else 0.0 for o in OBJECTS}
        report.max_abs = maxes
        report.visibility_mismatches = vis
    return report


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="re-run perception on a recording and report how far "
                                      "it is from the recorded features")
    p.add_argument("file", help="an .mcap recording")
    p.add_argument("--topic", default="/camera/image", help="image topic to replay")
    p.add_argument("--limit", type=int, default=None, help="replay at most this many frames")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from perception import extract_features

    try:
        report = compare_features(args.file, extract_features, args.topic, args.limit)
    except LogError as err:
        print(f"soccerbot replay: error: {err}", file=sys.stderr)
        return 2
    print(report.format())
    return 0
