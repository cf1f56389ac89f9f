"""The shipped Foxglove layout shows channels that exist, by fields their schemas have."""

from __future__ import annotations

import json
import re
from pathlib import Path

from logs import channels as ch

LAYOUT = Path(__file__).resolve().parents[2] / "configs" / "foxglove-layout.json"


def _resolve(schema: dict, fields: list[str]) -> bool:
    """Whether a message path's fields (``a.b[0].c``) exist in a JSON schema."""
    node = schema
    for part in fields:
        name, _, index = part.partition("[")
        props = node.get("properties", {})
        if name not in props:
            return False
        node = props[name]
        if index:
            if node.get("type") != "array":
                return False
            node = node.get("items", {})
    return True


def _paths(config: dict):
    for panel in config.values():
        for p in panel.get("paths", []):
            yield p["value"]


def test_layout_panels_show_recorded_channels_and_their_fields():
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    image = config["Image!camera"]["imageMode"]
    assert ch.CHANNELS[image["imageTopic"]].schema_name == ch.IMAGE_SCHEMA_NAME
    assert [ch.CHANNELS[t].schema_name for t in image["annotations"]] == [
        ch.ANNOTATIONS_SCHEMA_NAME]
    plotted = set()
    for path in _paths(config):
        topic, _, rest = path.partition(".")
        assert topic in ch.CHANNELS, path
        fields = re.findall(r"[^.]+", rest)
        assert _resolve(ch.CHANNELS[topic].json_schema, fields), path
        plotted.add(topic)
    assert {"/estimator/state", "/policy/action", "/trial/event", "/state/discrete",
            "/safety/state"} <= plotted
    # Every panel of the layout tree is configured, and every configured panel is placed.
    placed = set(re.findall(r'"([A-Za-z]+![a-z]+)"', json.dumps(layout["layout"])))
    assert placed == set(config)
