"""The Foxglove layout for ``birdie view`` (and for the logs ``birdie rally`` writes).

:func:`layout_json` builds it with ``foxglove.layouts``, naming only topics the view serves;
the checked-in :data:`LAYOUT_PATH` is its output (``python -m birdie.launch.view_layout``
rewrites it, and a test fails when it is stale). Panels: the 3D scene (the view's scene and
arm TF, the rig's court, the cameras' poses) beside the two rig cameras' images and a plot
of the joint positions of ``birdie/wam/state``, with the estimator's intercept as raw
messages.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from birdie.bus import frames, keys
from birdie.launch.view_bridge import SCENE_TOPIC

LAYOUT_PATH = Path(__file__).resolve().parents[1] / "docs" / "foxglove_layout.json"
#: The rig's camera ids (launch/files/rally.toml).
CAMERAS = ("0", "1")


def _plot_path(key: str, field: str) -> str:
    return f'"{key}".{field}'


def layout() -> fl.Layout:
    """The layout: 3D scene | cameras, joint plot and intercept."""
    scene_topics = {
        SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        keys.SIMRIG_SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
    }
    three_d = fl.ThreeDeePanel(
        title="rally",
        config=fl.ThreeDeeConfig(
            follow_tf=frames.WORLD_FRAME,
            fixed_frame=frames.WORLD_FRAME,
            topics=scene_topics,
        ),
    )
    images = [
        fl.SplitItem(
            proportion=1,
            content=fl.ImagePanel(
                title=f"camera {camera}",
                config=fl.ImageConfig(
                    image_mode=fl.ImageModeConfig(
                        image_topic=keys.camera_image(camera),
                        calibration_topic=keys.camera_calibration(camera),
                    )
                ),
            ),
        )
        for camera in CAMERAS
    ]
    plot = fl.PlotPanel(
        title="joint positions [rad]",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(
                    value=_plot_path(keys.WAM_STATE, f"joints[{j}].position"), label=f"j{j + 1}"
                )
                for j in range(7)
            ]
        ),
    )
    intercept = fl.RawMessagesPanel(
        title="intercept", config=fl.RawMessagesConfig(topic_path=f'"{keys.ESTIMATOR_INTERCEPT}"')
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            *images,
            fl.SplitItem(proportion=1, content=plot),
            fl.SplitItem(proportion=1, content=intercept),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=2, content=three_d),
                fl.SplitItem(proportion=1, content=side),
            ],
        )
    )


def layout_json() -> str:
    """The layout as the JSON text of :data:`LAYOUT_PATH` (indented, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    LAYOUT_PATH.write_text(layout_json(), encoding="utf-8")
    print(f"wrote {LAYOUT_PATH}", file=sys.stderr)
    sys.exit(0)
