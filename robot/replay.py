"""Replay a recorded run through the pipeline and compare every stage with the log.

    report = replay_log("run.mcap")        # ReplayReport
    print(report.format()); report.to_json()

Stages, in the order of the loop (channels: :mod:`robot.record`):

1. **Perception** on every recorded frame (``/camera/image``), compared with the features
   recorded for that frame (``/perception/features`` with the frame's ``frame_seq``, or
   else the frame's stamp): mean and largest absolute difference per object, and the frames
   whose visibility flags differ. Every frame must have its features record (``matched``).
2. **Estimator, quantiser and policy** on the features of every recorded decision
   (``/policy/action``), in order, with the controller the run used (from the log's
   metadata; a learned policy from the log's attachment), reset at each trial, and the
   estimator fed the recorded previous action. Compared with the log: the distance of each
   object's estimator state (``/estimator/state``), and the fractions of decisions whose
   discrete state (``/state/discrete``) and whose action agree.

Which features feed stage 2 (``input``): perception's, re-computed from the frames, when
every decision's frame is in the log and lossless (PNG); otherwise the recorded features (the
default recording keeps one frame in three, as JPEG, so re-perceived features need not be the
robot's). The report says which, and why. With the recorded features a deterministic run's
decisions are reproduced exactly.

A log cut short (its writer was killed) is replayed up to its last complete chunk, and the
report says where it stopped. A log of another log-format version, or without frames, is
refused with a :class:`ReplayError` that says what to do.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spec.features import FEATURE_SIZES
from spec.features import OBJECTS as STATE_ORDER

#: The /perception/features record's blocks and their sizes (the record and perception name
#: the keeper's block "robot").
OBJECTS = {"ball": FEATURE_SIZES["ball"], "goal": FEATURE_SIZES["goal"],
           "robot": FEATURE_SIZES["keeper"]}
STATE_OBJECTS = STATE_ORDER
INPUTS = ("auto", "perception", "recorded")
TOPICS = ("/camera/image", "/perception/features", "/policy/action", "/estimator/state",
          "/state/discrete")


class ReplayError(ValueError):
    """A log that cannot be replayed (another format version, no frames, no controller)."""


@dataclass
class ReplayReport:
    """What a replay found (see the module docstring); :meth:`to_json` for ``--json``."""

    path: str = ""
    frames: int = 0
    matched: int = 0
    unmatched_seqs: list[int] = field(default_factory=list)
    image_format: str = ""
    features: dict[str, Any] = field(default_factory=dict)
    decisions: int = 0
    trials: int = 0
    controller: str = ""
    input: str = ""
    input_reason: str = ""
    states: dict[str, Any] = field(default_factory=dict)
    actions: dict[str, Any] = field(default_factory=dict)
    stopped: str = ""

    def to_json(self) -> dict:
        return {"path": self.path, "frames": self.frames, "matched": self.matched,
                "unmatched_frame_seqs": self.unmatched_seqs[:20],
                "image_format": self.image_format, "features": self.features,
                "decisions": self.decisions, "trials": self.trials,
                "controller": self.controller, "input": self.input,
                "input_reason": self.input_reason, "states": self.states,
                "actions": self.actions, "stopped": self.stopped or None}

    def format(self) -> str:
        every = " (every frame)" if self.frames and self.matched == self.frames else ""
        lines = [f"replay of {self.path}",
                 f"frames: {self.frames}, matched to their step: {self.matched}{every}"]
        if self.matched < self.frames:
            lines.append(f"  {self.frames - self.matched} frames have no features record "
                         f"(frame seqs {self.unmatched_seqs[:10]})")
        lines.append(f"perception re-run on the recorded frames ({self.image_format}):")
        for obj in OBJECTS:
            f = self.features.get(obj)
            if f:
                lines.append(f"  {obj:<5} mean |d| {f['mean_abs']:.4g}  max |d| "
                             f"{f['max_abs']:.4g}  visibility mismatches "
                             f"{f['visibility_mismatches']}")
        lines.append(f"decisions: {self.decisions} in {self.trials} trials, controller "
                     f"{self.controller}; estimator input: {self.input} ({self.input_reason})")
        st, ac = self.states, self.actions
        if st.get("agreement") is not None:
            dist = ", ".join(f"{o} {st['distance'][o]['max_abs']:.3g}" for o in STATE_OBJECTS)
            lines.append(f"  estimator state max |d|: {dist}")
            lines.append(f"  discrete states agree: {st['agreed']}/{st['compared']} "
                         f"({st['agreement']:.3f})")
        elif st.get("note"):
            lines.append(f"  estimator: {st['note']}")
        if ac.get("agreement") is not None:
            lines.append(f"  actions agree: {ac['agreed']}/{ac['compared']} "
                         f"({ac['agreement']:.3f})")
        if self.stopped:
            lines.append(f"stopped early: {self.stopped}")
        return "\n".join(lines)


def _vector(rec: dict) -> np.ndarray:
    out = []
    for obj, n in OBJECTS.items():
        vals = [np.nan if v is None else float(v) for v in (rec.get(obj) or [])]
        out += vals if len(vals) == n else [np.nan] * n
    return np.array(out)


def check_format(meta: dict, path: str) -> None:
    """Refuse a log of another log-format version (one-line :class:`ReplayError`)."""
    from logs import channels as ch

    fmt = meta.get("log_format", "")
    version = meta.get("log_format_version", "1")
    if fmt != ch.LOG_FORMAT or version != str(ch.LOG_FORMAT_VERSION):
        raise ReplayError(
            f"{path} was recorded in log format {fmt or ch.LOG_FORMAT} {version} (soccerbot "
            f"{meta.get('version', '?')}, git {meta.get('git_revision', '?')[:12]}); this "
            f"soccerbot replays format {ch.LOG_FORMAT_VERSION}: replay it with the version "
            "that recorded it")


def _read(path: str, report: ReplayReport, perceive) -> dict:
    """One streaming pass: recorded records by frame and step, features re-computed."""
    from logs.errors import LogError, LogTruncatedError
    from logs.reader import read_messages

    out: dict[str, Any] = {"rec_by_seq": {}, "rec_by_stamp": {}, "replayed": {},
                           "frame_stamps": {}, "decisions": [], "states": {}, "codes": {}}
    last = None
    try:
        for m in read_messages(path, TOPICS, seeking=False):
            last = m.stamp_ns
            v = m.value
            if m.topic == "/camera/image":
                report.frames += 1
                out["replayed"][m.sequence] = perceive(v)
                out["frame_stamps"][m.sequence] = m.stamp_ns
            elif m.topic == "/perception/features":
                if isinstance(v.get("frame_seq"), int):
                    out["rec_by_seq"][v["frame_seq"]] = v
                out["rec_by_stamp"][m.stamp_ns] = v
            elif m.topic == "/policy/action":
                out["decisions"].append((m.stamp_ns, v))
            elif m.topic == "/estimator/state":
                out["states"][v.get("step")] = v
            else:
                out["codes"][v.get("step")] = v
    except LogError as err:
        kind = "cut short (its writer was killed?)" if isinstance(err, LogTruncatedError) \
            else f"damaged ({type(err).__name__})"
        where = f", whose last message is stamped {last} ns" if last is not None else ""
        report.stopped = (f"the log is {kind}; replayed up to its last complete chunk{where} "
                          f"(`soccerbot logs recover {path} OUT.mcap` makes it whole)")
    return out


def _compare_features(data: dict, report: ReplayReport) -> None:
    sums = {o: 0.0 for o in OBJECTS}
    maxes = {o: 0.0 for o in OBJECTS}
    counts = {o: 0 for o in OBJECTS}
    vis = {o: 0 for o in OBJECTS}
    for seq, feats in data["replayed"].items():
        rec = data["rec_by_seq"].get(seq, data["rec_by_stamp"].get(data["frame_stamps"][seq]))
        if rec is None:
            report.unmatched_seqs.append(seq)
            continue
        report.matched += 1
        for obj, n in OBJECTS.items():
            got = np.asarray(getattr(feats, obj), float)
            want = np.array([np.nan if x is None else x for x in rec.get(obj) or []] or
                            [np.nan] * n, float)
            diff = np.abs(got - want) if want.shape == got.shape else np.full(n, np.nan)
            diff = diff[np.isfinite(diff)]
            sums[obj] += float(diff.sum())
            counts[obj] += diff.size
            maxes[obj] = max(maxes[obj], float(diff.max(initial=0.0)))
            flag = f"{obj}_visible"
            if flag in rec and bool(rec[flag]) != bool(getattr(feats, flag)):
                vis[obj] += 1
    report.features = {o: {"mean_abs": sums[o] / counts[o] if counts[o] else 0.0,
                           "max_abs": maxes[o], "visibility_mismatches": vis[o]}
                       for o in OBJECTS}
    report.features["frames_compared"] = report.matched


def build_controller(meta: dict, attachments: dict):
    """The controller a run used, from its metadata (and the policy attached to the log)."""
    from hal.config import config_from_mapping
    from robot.config import ControllerConfig
    from robot.rule_controllers import ExploreController, ScriptedController

    raw = meta.get("controller")
    if raw is None:
        raise ReplayError("the log does not say which controller the run used (no "
                          "'controller' in its metadata); it cannot be replayed")
    cfg = config_from_mapping(ControllerConfig, json.loads(raw) if isinstance(raw, str)
                              else raw, where="controller")
    if cfg.kind == "scripted":
        return ScriptedController(cfg.scripted), "scripted"
    if cfg.kind == "explore":
        return ExploreController(cfg.explore), "explore"
    from learning.controller import LearnedController
    from robot.assemble import POLICY_ATTACHMENT

    data = attachments.get(POLICY_ATTACHMENT)
    if data is None:
        if not Path(cfg.policy).is_file():
            raise ReplayError(f"the run's policy is neither attached to the log nor at "
                              f"{cfg.policy}; it cannot be replayed")
        return LearnedController.load(cfg.policy), f"learned ({cfg.policy})"
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / POLICY_ATTACHMENT
        p.write_bytes(data)
        return LearnedController.load(p), f"learned (policy attached to the log, {cfg.policy})"


def _choose_input(mode: str, data: dict, image_format: str) -> tuple[str, str]:
    decisions = data["decisions"]
    have = sum(1 for _, d in decisions if d.get("frame_seq") in data["replayed"])
    if mode == "recorded":
        return "recorded features", "asked for"
    if mode == "perception":
        return "replayed perception", (f"asked for; {have} of {len(decisions)} decisions have "
                                       "their frame, the others use the recorded features")
    if image_format != "png":
        return "recorded features", (f"the frames are {image_format}, lossy: re-perceived "
                                     "features need not be the robot's")
    if have < len(decisions):
        return "recorded features", (f"only {have} of {len(decisions)} decisions have their "
                                     "frame in the log")
    return "replayed perception", "every decision's frame is in the log, lossless"


def replay_log(path: str | Path, input_mode: str = "auto", perceive=None) -> ReplayReport:
    """Replay ``path`` (see the module docstring).

    Args:
        path: an MCAP log written by ``soccerbot run --record``.
        input_mode: ``"auto"``, ``"perception"`` or ``"recorded"``: the features stage 2
            takes.
        perceive: image -> ``perception.Features`` (default ``perception.extract_features``).

    Raises:
        ReplayError: another log-format version, no frames, or no usable controller.
        logs.errors.LogError: the file is not a readable MCAP log at all.
    """
    from logs.reader import read_attachments, read_metadata

    if input_mode not in INPUTS:
        raise ValueError(f"input must be one of {INPUTS}, got {input_mode!r}")
    if perceive is None:
        from perception import extract_features as perceive
    path = str(path)
    meta = read_metadata(path)
    check_format(meta, path)
    report = ReplayReport(path=path)
    report.image_format = (meta.get("recorder_config") or {}).get("image_format", "jpeg")
    data = _read(path, report, perceive)
    if report.frames == 0:
        raise ReplayError(f"{path} holds no camera frames (/camera/image)"
                          f"{' before it stops' if report.stopped else ''}; replay needs a "
                          "log of `soccerbot run --record` with [loop] record_images_every "
                          ">= 1")
    controller, report.controller = build_controller(meta, read_attachments(path))
    _compare_features(data, report)
    report.input, report.input_reason = _choose_input(input_mode, data, report.image_format)
    _replay_decisions(controller, data, report)
    return report


def _replay_decisions(controller, data: dict, report: ReplayReport) -> None:
    use_frames = report.input == "replayed perception"
    learned = hasattr(controller, "policy")
    trial = None
    agreed = states_agreed = compared_states = 0
    dist = {o: {"sum": 0.0, "n": 0, "max": 0.0} for o in STATE_OBJECTS}
    trials = set()
    for stamp, rec in data["decisions"]:
        if rec.get("trial") != trial:
            trial = rec.get("trial")
            trials.add(trial)
            controller.reset()
        seq = rec.get("frame_seq")
        if use_frames and seq in data["replayed"]:
            f = data["replayed"][seq].vector()
        else:
            feats = data["rec_by_seq"].get(seq)
            if feats is None:
                continue  # the features of this decision are not in the log
            f = _vector(feats)
        if learned:
            action = controller.act(f, stamp, previous_action=rec.get("previous_action"))
        else:
            action = controller.act(f, stamp)
        report.decisions += 1
        agreed += action == rec["action"]
        want_codes = data["codes"].get(rec.get("step"))
        info = controller.explain() if hasattr(controller, "explain") else {}
        if want_codes is not None and "codes" in info:
            compared_states += 1
            states_agreed += all(info["codes"][o] == want_codes.get(o) for o in STATE_OBJECTS)
        want_states = data["states"].get(rec.get("step"))
        if want_states is not None and "states" in info:
            for o in STATE_OBJECTS:
                got = np.asarray(info["states"][o]["x"], float)
                want = np.array([np.nan if x is None else x for x in want_states[o]["x"]])
                d = np.abs(got - want) if got.shape == want.shape else np.array([np.inf])
                dist[o]["sum"] += float(d.sum())
                dist[o]["n"] += d.size
                dist[o]["max"] = max(dist[o]["max"], float(d.max(initial=0.0)))
    report.trials = len(trials)
    n = report.decisions
    report.actions = {"agreement": agreed / n if n else None, "agreed": agreed, "compared": n}
    if compared_states:
        report.states = {
            "agreement": states_agreed / compared_states, "agreed": states_agreed,
            "compared": compared_states,
            "distance": {o: {"mean_abs": d["sum"] / d["n"] if d["n"] else 0.0,
                             "max_abs": d["max"]} for o, d in dist.items()}}
    else:
        report.states = {"agreement": None, "note": f"the {report.controller} controller has "
                         "no estimator (nothing recorded to compare)"}
