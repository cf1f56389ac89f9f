"""Every recorded topic and its schema, in one place, and how messages are encoded.

Encoding decisions:

* Camera frames are ``foxglove.CompressedImage`` (protobuf) holding a JPEG (or PNG, for
  lossless logs), so Foxglove shows them as images. The frame's sequence number is the MCAP
  message's ``sequence`` field.
* The perception overlay is ``foxglove.ImageAnnotations`` (protobuf, :mod:`logs.overlay`),
  stamped like its frame, so Foxglove's Image panel draws it over the camera.
* Everything else is JSON (message encoding ``json``) with a JSON Schema (schema encoding
  ``jsonschema``), consistently. A message may be a dict, a (slotted) dataclass, a list or
  tuple, a numpy array or scalar, nested in any way; it is turned into plain JSON by
  :func:`to_jsonable` on the recorder's writer thread. Tuples become lists, numpy arrays
  become (nested) lists, dataclasses become dicts of their fields, bytes become hex strings.
  JSON has no NaN/inf (and Foxglove's parser rejects them), so non-finite floats are written
  as ``null`` and read back as ``None``.
* Time: every message's MCAP ``log_time`` is its ``stamp_ns`` (integer nanoseconds,
  ``time.monotonic_ns()`` on the robot, simulated time in the simulator).
* One metadata record per file, named :data:`METADATA_NAME`, holds the run's configuration
  (JSON), the project version, the git revision, the seed and the log format
  (:data:`LOG_FORMAT`, :data:`LOG_FORMAT_VERSION`: what these channels hold; a reader of
  another format version refuses the file): see :func:`run_metadata`.

To add a topic, add a :class:`ChannelSpec` to :data:`CHANNELS`; the recorder registers every
listed channel in every file, so the file's summary always lists all of them.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import json
import math
import os
import subprocess
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from logs import overlay
from logs.errors import UnknownTopicError

__all__ = ["CHANNELS", "ChannelSpec", "UnknownTopicError", "channel", "encode_json",
           "run_metadata", "to_jsonable"]

METADATA_NAME = "soccerbot.run"
#: What the channels hold; bumped whenever a channel's meaning changes.
LOG_FORMAT, LOG_FORMAT_VERSION = "soccerbot.log", 2
IMAGE_SCHEMA_NAME = "foxglove.CompressedImage"
ANNOTATIONS_SCHEMA_NAME = "foxglove.ImageAnnotations"
KIND_JSON, KIND_IMAGE, KIND_PROTO = "json", "image", "protobuf"
#: protobuf schema name -> "module:class" of its message
PROTO_CLASSES = {
    IMAGE_SCHEMA_NAME: "foxglove_schemas_protobuf.CompressedImage_pb2:CompressedImage",
    ANNOTATIONS_SCHEMA_NAME: "foxglove_schemas_protobuf.ImageAnnotations_pb2:ImageAnnotations",
}


def _num_array(n: int | None = None, what: str = "") -> dict:
    schema: dict[str, Any] = {"type": "array", "items": {"type": ["number", "null"]}}
    if n is not None:
        schema.update(minItems=n, maxItems=n)
    if what:
        schema["description"] = what
    return schema


def _obj(properties: dict, required: tuple[str, ...] = (), extra: Any = False,
         title: str = "") -> dict:
    schema: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "type": "object",
        "properties": properties,
        "required": list(required),
        "additionalProperties": extra,
    }
    if title:
        schema["title"] = title
    return schema


_INT = {"type": "integer"}
_NUM = {"type": ["number", "null"]}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_STRS = {"type": "array", "items": _STR}
_WHEEL_COMMAND = {
    "type": "object",
    "properties": {"speed_mps": _NUM, "steer_rad": _NUM},
    "required": ["speed_mps", "steer_rad"],
}
_WHEEL_STATE = {
    "type": "object",
    "properties": {"speed_mps": _NUM, "steer_rad": _NUM, "speed_stamp_ns": _INT,
                   "steer_stamp_ns": _INT, "faults": _STRS},
    "required": ["speed_mps", "steer_rad"],
}

#: Trial events (``/trial/event``): what the robot loop and the simulator report.
TRIAL_EVENTS = ("start", "goal", "collision", "timeout", "ball_out", "end", "abort")


def _can_frame(obj: Any) -> Any:
    """Accept a ``can.Message`` (duck-typed: python-can is not imported here) or a dict."""
    if hasattr(obj, "arbitration_id") and hasattr(obj, "data"):
        return {
            "arbitration_id": int(obj.arbitration_id),
            "is_extended_id": bool(getattr(obj, "is_extended_id", False)),
            "is_rx": bool(getattr(obj, "is_rx", True)),
            "dlc": int(getattr(obj, "dlc", len(obj.data))),
            "data_hex": bytes(obj.data).hex(),
            "channel": str(getattr(obj, "channel", "") or ""),
            "timestamp_s": float(getattr(obj, "timestamp", 0.0) or 0.0),
        }
    return obj


@dataclass(frozen=True)
class ChannelSpec:
    """One topic: its schema and how its messages are encoded.

    Attributes:
        topic: MCAP topic name.
        kind: :data:`KIND_JSON`, :data:`KIND_IMAGE` or :data:`KIND_PROTO`.
        schema_name: MCAP schema name.
        json_schema: the JSON Schema (JSON channels only).
        description: what the messages hold, with units.
        adapt: optional function applied to a message before :func:`to_jsonable` (on the
            writer thread), e.g. to accept a ``can.Message``.
        encode: ``(message, stamp_ns) -> bytes`` of a :data:`KIND_PROTO` channel (on the
            writer thread).
    """

    topic: str
    kind: str
    schema_name: str
    json_schema: dict | None = None
    description: str = ""
    adapt: Callable[[Any], Any] | None = field(default=None, compare=False)
    encode: Callable[[Any, int], bytes] | None = field(default=None, compare=False)

    @property
    def message_encoding(self) -> str:
        return "json" if self.kind == KIND_JSON else "protobuf"

    @property
    def schema_encoding(self) -> str:
        return "jsonschema" if self.kind == KIND_JSON else "protobuf"


_OBJECT_STATE = {
    "type": "object",
    "properties": {"x": _num_array(None, "CVA state, components in canonical-correlation order"),
                   "lost": {"type": "integer", "minimum": 0, "maximum": 2},
                   "age_steps": _INT, "age_s": _NUM},
    "required": ["x", "lost", "age_steps"],
}
_STEP = {"step": _INT, "trial": _INT, "frame_seq": _INT}
_Q7 = _num_array(7, "one value per action 0..6")

_SPECS = (
    ChannelSpec("/camera/image", KIND_IMAGE, IMAGE_SCHEMA_NAME,
                description="camera frames, JPEG (or PNG) in foxglove.CompressedImage; "
                            "MCAP sequence = frame sequence number"),
    ChannelSpec("/perception/overlay", KIND_PROTO, ANNOTATIONS_SCHEMA_NAME,
                description="what perception found on a recorded frame, drawn in pixels: the "
                            "ball's fitted circle, the goal's corner polygon, the keeper's box "
                            "(same stamp as its /camera/image frame)",
                encode=lambda obj, stamp_ns: overlay.encode(obj, stamp_ns)),
    ChannelSpec("/perception/features", KIND_JSON, "soccerbot.Features", _obj(
        {"ball": _num_array(4, "area, centroid x, y, radius (normalised)"),
         "goal": _num_array(11, "area, centroid x, y, 4 corners x, y (normalised)"),
         "robot": _num_array(5, "area, centroid x, y, bbox width, height (normalised)"),
         "ball_visible": _BOOL, "goal_visible": _BOOL, "robot_visible": _BOOL, **_STEP,
         "width": _INT, "height": _INT},
        required=("ball", "goal", "robot"), extra=True, title="image features y(t)"),
        description="perception.Features of every perceived frame (stamp = the frame's; "
                    "frame_seq = its sequence number, step = the loop cycle; the image's "
                    "width and height, px)"),
    ChannelSpec("/estimator/state", KIND_JSON, "soccerbot.EstimatorState", _obj(
        {**_STEP, "ball": _OBJECT_STATE, "goal": _OBJECT_STATE, "keeper": _OBJECT_STATE},
        extra=True, title="estimated state x(t) per object"),
        description="per decision: each object's CVA state estimate, its lost code (0 "
                    "visible, 1 lost left, 2 lost right) and its age (control periods / s "
                    "since the object was last seen)"),
    ChannelSpec("/state/discrete", KIND_JSON, "soccerbot.DiscreteState", _obj(
        {**_STEP, "ball": _INT, "goal": _INT, "keeper": _INT, "shoot": _INT, "combined": _INT,
         "hold_key": _INT},
        required=("ball", "goal", "keeper"), extra=True, title="quantised state"),
        description="per decision: the quantiser's code of each object, the shooting "
                    "module's state and the combined state"),
    ChannelSpec("/policy/action", KIND_JSON, "soccerbot.Action", _obj(
        {"action": {"type": "integer", "minimum": 0, "maximum": 6},
         "v": {"type": "integer", "minimum": -1, "maximum": 1},
         "phi": {"type": "integer", "minimum": -1, "maximum": 1},
         "name": _STR, "module": _STR, "decided": _BOOL, "random": _BOOL,
         "previous_action": _INT, "q_values": _Q7, "q_shoot": _Q7, "q_avoid": _Q7, **_STEP},
        required=("action",), extra=True, title="policy output u(t)"),
        description="per decision: action index 0..6 (spec.kinematics.ACTIONS), its (v, phi), "
                    "the module that chose it and the values it acted on"),
    ChannelSpec("/drive/command", KIND_JSON, "soccerbot.DriveCommand", _obj(
        {"modules": {"type": "array", "items": _WHEEL_COMMAND, "minItems": 4, "maxItems": 4}},
        required=("modules",), title="hal.types.DriveCommand"),
        description="applied wheel-module set-points, m/s and rad, MODULE_NAMES order"),
    ChannelSpec("/drive/state", KIND_JSON, "soccerbot.DriveState", _obj(
        {"modules": {"type": "array", "items": _WHEEL_STATE, "minItems": 4, "maxItems": 4},
         "stamp_ns": _INT, "faults": _STRS, "active": _BOOL},
        required=("modules",), title="hal.types.DriveState"),
        description="measured wheel-module states"),
    ChannelSpec("/safety/state", KIND_JSON, "soccerbot.SafetyState", _obj(
        {"step": _INT, "armed": _BOOL, "estop": _BOOL, "moving": _BOOL,
         "stop_reasons": _STRS, "last_stop_reason": _STR, "last_stop_step": _INT},
        required=("armed", "estop", "stop_reasons"), extra=True, title="safety state"),
        description="per cycle: armed, e-stop latched, the stop reasons of this cycle and "
                    "the reason of the last stop"),
    ChannelSpec("/trial/event", KIND_JSON, "soccerbot.TrialEvent", _obj(
        {"event": {"type": "string", "enum": list(TRIAL_EVENTS)}, "trial": _INT,
         "keeper_speed": _NUM, "detail": _STR, "step": _INT},
        required=("event",), extra=True, title="trial event"),
        description="trial start/goal/collision/timeout/ball_out/end/abort"),
    ChannelSpec("/loop/timing", KIND_JSON, "soccerbot.LoopTiming", _obj(
        {"cycle": _INT, "period_s": _NUM, "total_s": _NUM, "overrun": _BOOL,
         "sections_s": {"type": "object", "additionalProperties": _NUM},
         "cpu_sections_s": {"type": "object", "additionalProperties": _NUM}},
        extra=True, title="control-loop timing"),
        description="time spent per loop section, s (wall and the loop thread's CPU time)"),
    ChannelSpec("/can/frames", KIND_JSON, "soccerbot.CanFrame", _obj(
        {"arbitration_id": _INT, "is_extended_id": _BOOL, "is_rx": _BOOL, "dlc": _INT,
         "data_hex": {"type": "string", "pattern": "^([0-9a-f]{2})*$"}, "channel": _STR,
         "timestamp_s": _NUM},
        required=("arbitration_id", "data_hex"), title="raw CAN frame"),
        description="raw CAN frames sent (is_rx false) and received by the drive (a "
                    "can.Message or a dict)", adapt=_can_frame),
    ChannelSpec("/sim/ground_truth", KIND_JSON, "soccerbot.GroundTruth", _obj(
        {"learner": _num_array(3, "x m, y m, yaw rad"), "keeper": _num_array(3, "x, y, yaw"),
         "ball": _num_array(2, "x m, y m"), "events": _STRS, "step": _INT},
        extra=True, title="simulator poses"),
        description="per cycle, in the simulator: true poses (PybulletWorld.poses())"),
    ChannelSpec("/recorder/stats", KIND_JSON, "soccerbot.RecorderStats", _obj(
        {"handed": _INT, "written": _INT, "dropped": _INT, "rejected": _INT,
         "queue_size": _INT}, extra=True, title="recorder counters"),
        description="the recorder's own counters, about once a second"),
)

#: topic -> spec, for every recorded topic.
CHANNELS: dict[str, ChannelSpec] = {spec.topic: spec for spec in _SPECS}
IMAGE_TOPICS = tuple(t for t, s in CHANNELS.items() if s.kind == KIND_IMAGE)
#: the channels the loop writes (everything but the recorder's own counters)
LOOP_TOPICS = tuple(t for t in CHANNELS if t != "/recorder/stats")


def channel(topic: str) -> ChannelSpec:
    """The spec of ``topic``; :class:`UnknownTopicError` lists the valid topics."""
    try:
        return CHANNELS[topic]
    except KeyError:
        raise UnknownTopicError(
            f"unknown topic {topic!r}; recorded topics are: {', '.join(CHANNELS)} "
            "(add a ChannelSpec to logs.channels.CHANNELS for a new one)"
        ) from None


def to_jsonable(obj: Any) -> Any:
    """Turn a message into plain JSON values (see the module docstring for the rules).

    Raises:
        TypeError: ``obj`` holds something with no JSON form; the message names its type.
    """
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            return to_jsonable(obj.tolist())
        if obj.dtype.kind in "biuf":
            return obj.tolist()
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return bytes(obj).hex()
    raise TypeError(
        f"cannot record a {type(obj).__name__} as JSON; pass a dict, dataclass, list, tuple, "
        "number, string or numpy array"
    )


def encode_json(spec: ChannelSpec, obj: Any) -> bytes:
    """JSON bytes of one message of ``spec``'s channel (compact, UTF-8, no NaN)."""
    if spec.adapt is not None:
        obj = spec.adapt(obj)
    return json.dumps(to_jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


def proto_class(schema_name: str) -> type:
    """The protobuf message class of a protobuf channel's schema name."""
    import importlib

    module, _, name = PROTO_CLASSES[schema_name].partition(":")
    return getattr(importlib.import_module(module), name)


def file_descriptor_set(schema_name: str = IMAGE_SCHEMA_NAME) -> bytes:
    """The serialized protobuf ``FileDescriptorSet`` of a protobuf schema (default
    ``foxglove.CompressedImage``)."""
    from mcap_protobuf.schema import build_file_descriptor_set

    return build_file_descriptor_set(proto_class(schema_name)).SerializeToString()


def schema_bytes(spec: ChannelSpec) -> bytes:
    """The MCAP schema data of ``spec``."""
    if spec.kind != KIND_JSON:
        return file_descriptor_set(spec.schema_name)
    return json.dumps(spec.json_schema, separators=(",", ":")).encode()


def _git_revision(start: Path) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=start, capture_output=True,
                             text=True, timeout=2.0, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def project_version() -> str:
    """The installed ``soccerbot`` version, or ``"unknown"``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("soccerbot")
    except PackageNotFoundError:
        return "unknown"


def run_metadata(config: Any = None, seed: int | None = None,
                 extra: Mapping[str, Any] | None = None) -> dict[str, str]:
    """The metadata record of a run: every value a string, as MCAP requires.

    Args:
        config: the run's configuration (a dict such as the loaded TOML, or a dataclass);
            stored as JSON under ``"config"``.
        seed: the run's random seed (``"none"`` when not given).
        extra: more key/values (values JSON-encoded unless already strings).

    Returns:
        Keys ``config``, ``version``, ``git_revision``, ``seed``, ``created_utc``,
        ``pid``, ``log_format``, ``log_format_version`` plus ``extra``.
    """
    out = {
        "log_format": LOG_FORMAT,
        "log_format_version": str(LOG_FORMAT_VERSION),
        "config": json.dumps(to_jsonable(config) if config is not None else {}, sort_keys=True),
        "version": project_version(),
        "git_revision": _git_revision(Path(__file__).resolve().parent),
        "seed": "none" if seed is None else str(int(seed)),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "pid": str(os.getpid()),
    }
    for key, value in (extra or {}).items():
        out[str(key)] = value if isinstance(value, str) else json.dumps(to_jsonable(value))
    return out
