"""The perception overlay: what perception found on a frame, as ``foxglove.ImageAnnotations``.

The loop hands one dict per recorded frame (on its own thread nothing is encoded)::

    {"width": W, "height": H, "ball": (4,), "goal": (11,), "robot": (5,),
     "ball_visible": bool, "goal_visible": bool, "robot_visible": bool}

(the feature layout of ``perception.Features``: ``x = (u - W/2) / (W/2)``,
``y = (v - H/2) / (H/2)``, ball radius / W, keeper box width / W and height / H) and the
recorder's writer thread turns it into pixels with :func:`encode`:

* ball: a circle at the fitted silhouette's centre with its radius (orange);
* goal: the mouth's corner polygon tl -> tr -> br -> bl, closed (white);
* keeper: its bounding box, drawn centred on the silhouette's centroid (the features hold the
  centroid and the box's size, not the box's own centre), closed (red);
* a text label at each object.

An object that is not visible draws nothing. Pixel coordinates have their origin at the
top-left corner of the top-left pixel, as Foxglove expects.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: RGBA colours (0..1) of the ball, goal and keeper marks
COLOURS = {"ball": (1.0, 0.55, 0.0, 1.0), "goal": (1.0, 1.0, 1.0, 1.0),
           "keeper": (1.0, 0.15, 0.15, 1.0)}
LINE_PX = 2.0


def shapes(msg: Mapping[str, Any]) -> dict[str, Any]:
    """The overlay's shapes in pixels (pure; what :func:`encode` draws).

    Returns:
        ``{"ball": (u, v, radius) | None, "goal": [(u, v) x 4] | None,
        "keeper": [(u, v) x 4] | None}``.
    """
    w, h = float(msg["width"]), float(msg["height"])

    def px(x: float, y: float) -> tuple[float, float]:
        return (float(x) + 1.0) * w / 2.0, (float(y) + 1.0) * h / 2.0

    out: dict[str, Any] = {"ball": None, "goal": None, "keeper": None}
    ball, goal, robot = msg["ball"], msg["goal"], msg["robot"]
    if msg.get("ball_visible", ball[0] > 0):
        u, v = px(ball[1], ball[2])
        out["ball"] = (u, v, float(ball[3]) * w)
    if msg.get("goal_visible", goal[0] > 0):
        out["goal"] = [px(goal[3 + 2 * i], goal[4 + 2 * i]) for i in range(4)]
    if msg.get("robot_visible", robot[0] > 0):
        u, v = px(robot[1], robot[2])
        hw, hh = float(robot[3]) * w / 2.0, float(robot[4]) * h / 2.0
        out["keeper"] = [(u - hw, v - hh), (u + hw, v - hh), (u + hw, v + hh), (u - hw, v + hh)]
    return out


def encode(msg: Mapping[str, Any], stamp_ns: int) -> bytes:
    """Serialized ``foxglove.ImageAnnotations`` of one overlay dict (see the module doc)."""
    from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.Point2_pb2 import Point2
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
    from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation

    def colour(name: str, alpha: float | None = None) -> Color:
        r, g, b, a = COLOURS[name]
        return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)

    out = ImageAnnotations()
    out.timestamp.FromNanoseconds(stamp_ns)
    found = shapes(msg)
    labels = []
    if found["ball"] is not None:
        u, v, r = found["ball"]
        circle = CircleAnnotation(position=Point2(x=u, y=v), diameter=2.0 * r,
                                  thickness=LINE_PX, outline_color=colour("ball"),
                                  fill_color=colour("ball", 0.0))
        circle.timestamp.FromNanoseconds(stamp_ns)
        out.circles.append(circle)
        labels.append(("ball", u + r + 2.0, v))
    for name in ("goal", "keeper"):
        corners = found[name]
        if corners is None:
            continue
        poly = PointsAnnotation(type=PointsAnnotation.LINE_LOOP,
                                points=[Point2(x=u, y=v) for u, v in corners],
                                outline_color=colour(name), thickness=LINE_PX)
        poly.timestamp.FromNanoseconds(stamp_ns)
        out.points.append(poly)
        labels.append((name, corners[0][0], corners[0][1] - 2.0))
    for name, u, v in labels:
        text = TextAnnotation(position=Point2(x=u, y=v), text=name, font_size=10.0,
                              text_color=colour(name), background_color=colour(name, 0.0))
        text.timestamp.FromNanoseconds(stamp_ns)
        out.texts.append(text)
    return out.SerializeToString()
