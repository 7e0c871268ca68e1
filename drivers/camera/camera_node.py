"""``birdie camera``: one real camera on the bus, as the rig's cameras are.

Reads an OpenCV ``VideoCapture`` device (an index) or a video file through
:class:`~birdie.drivers.camera.source.VideoCaptureSource` and publishes every frame as a
mono8 ``foxglove.RawImage`` on ``birdie/camera/{id}/image``, stamped at mid-exposure: the
grab time minus ``stamp_offset_ms``. The tracker subscribes those keys whatever produces
them, so the lab's graph differs from the rig's only in this node.

Parameters (launch ``params`` or ``--params-json``): :class:`CameraNodeConfig`.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.images import mono8_image
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.params import build_config
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.source import Frame, VideoCaptureSource


@dataclass(frozen=True, kw_only=True)
class CameraNodeConfig:
    """Settings of one camera node.

    camera_id: the camera's id (key part and TF frame ``camera_{id}``).
    device: OpenCV device index (int) or video file path (str).
    buffer_frames: frames kept for a slow publisher before the oldest is dropped, >= 1.
    stamp_offset_ms: mid-exposure to grab time [ms], >= 0 (half the exposure plus the
        readout and transfer time of the camera; measure it once per camera model).
    """

    camera_id: str = "0"
    device: int | str = 0
    buffer_frames: int = 2
    stamp_offset_ms: float = 0.0

    def __post_init__(self) -> None:
        try:
            keys.camera_image(self.camera_id)
        except ValueError as exc:
            raise CameraConfigError(f"`camera_id`: {exc}") from exc
        if isinstance(self.device, bool) or not isinstance(self.device, int | str):
            raise CameraConfigError(f"`device` must be an index or a path, got {self.device!r}")
        if not (isinstance(self.buffer_frames, int) and self.buffer_frames >= 1):
            raise CameraConfigError(
                f"`buffer_frames` must be an integer >= 1, got {self.buffer_frames!r}"
            )
        if not float(self.stamp_offset_ms) >= 0:
            raise CameraConfigError(f"`stamp_offset_ms` must be >= 0, got {self.stamp_offset_ms!r}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> CameraNodeConfig:
        """Settings from node parameters; unknown names raise CameraConfigError listing the known ones."""
        return build_config(cls, params, error=CameraConfigError, what="camera")


def raw_image(frame: Frame, stamp_ns: int) -> RawImage:
    """The mono8 ``foxglove.RawImage`` of ``frame``, stamped ``stamp_ns`` [ns]."""
    return mono8_image(frame.camera_id, frame.image, stamp_ns)


class CameraNode(Node):
    """Publishes one camera's frames (see the module docstring)."""

    def __init__(self, config: CameraNodeConfig) -> None:
        self.config = config
        self.source = VideoCaptureSource(
            config.device, camera_id=config.camera_id, buffer_frames=config.buffer_frames
        )

    def configure(self, runtime: NodeRuntime) -> None:
        """Open the device (SourceError: the node does not start); declare the image key."""
        self.source.open()
        self.publisher = runtime.publisher(keys.camera_image(self.config.camera_id), RawImage)
        runtime.add_counters(
            lambda: {"published": self.publisher.sent, "dropped": self.source.dropped}
        )

    def run(self, runtime: NodeRuntime) -> None:
        """Publish frames until stopped or the source ends (a file) or fails (a device)."""
        offset_ns = round(self.config.stamp_offset_ms * 1e6)
        while not runtime.stopping.is_set():
            frame = self.source.read(0.1)
            if frame is None:
                if self.source.is_live:
                    continue
                return
            stamp = frame.stamp_ns - offset_ns
            self.publisher.put(raw_image(frame, stamp), stamp_ns=stamp)
            runtime.loop_iterations += 1

    def shutdown(self, runtime: NodeRuntime) -> None:
        """Release the device."""
        self.source.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie camera`` (the settings come from ``--params-json`` or a launch file)."""
    add_node_arguments(parser, "camera")


def run(args: argparse.Namespace) -> int:
    """Run the camera node."""
    options = node_options_from_args(args)
    return run_node(CameraNode(CameraNodeConfig.from_params(options.params)), options)
