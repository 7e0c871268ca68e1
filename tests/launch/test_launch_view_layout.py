"""The saved Foxglove layout (docs/foxglove_layout.json) is current and names only topics
that ``birdie view`` serves for the rally graph."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

from birdie.bus import keys
from birdie.launch import view_layout
from birdie.launch.view_bridge import SCENE_TOPIC

ROOT = Path(__file__).resolve().parents[2]


def _named_topics(node: object) -> set[str]:
    """Topics a layout names: topic settings' keys, image/calibration topics and the quoted
    topic of every message path."""
    found: set[str] = set()
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "topics" and isinstance(value, dict):
                found |= set(value)
            elif key in ("imageTopic", "calibrationTopic") and isinstance(value, str):
                found.add(value)
            elif key in ("value", "topicPath") and isinstance(value, str):
                found |= set(re.findall(r'^"([^"]+)"', value))
            found |= _named_topics(value)
    elif isinstance(node, list):
        for item in node:
            found |= _named_topics(item)
    return found


def test_checked_in_layout_is_current() -> None:
    """docs/foxglove_layout.json is what `python -m birdie.launch.view_layout` writes."""
    assert view_layout.LAYOUT_PATH == ROOT / "docs" / "foxglove_layout.json"
    assert view_layout.LAYOUT_PATH.read_text(encoding="utf-8") == view_layout.layout_json()


def test_layout_names_the_rally_cameras_and_served_topics() -> None:
    """Every topic of the layout is the view's scene or a bus key of the rally graph, and
    its camera panels are the cameras of launch/files/rally.toml."""
    layout = json.loads(view_layout.LAYOUT_PATH.read_text(encoding="utf-8"))
    named = _named_topics(layout)
    rally = tomllib.loads((ROOT / "launch" / "files" / "rally.toml").read_text(encoding="utf-8"))
    tracker = next(n for n in rally["node"] if n["name"] == "tracker")
    cameras = tracker["params"]["cameras"]
    expected = {SCENE_TOPIC, keys.SIMRIG_SCENE, keys.WAM_STATE, keys.ESTIMATOR_INTERCEPT}
    expected |= {keys.camera_image(c) for c in cameras}
    expected |= {keys.camera_calibration(c) for c in cameras}
    assert named == expected
