"""The one way a camera image goes on the bus: a mono8 ``foxglove.RawImage`` in the
camera's frame (``birdie.bus.frames.camera_frame``), the rig's and a real camera's alike."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus.frames import camera_frame


def mono8_image(camera_id: str, image: np.ndarray, stamp_ns: int) -> RawImage:
    """``image`` (height, width) uint8 as a mono8 RawImage of ``camera_id``, stamped
    ``stamp_ns`` [ns] (step = width)."""
    height, width = image.shape
    message = RawImage(
        frame_id=camera_frame(camera_id),
        width=width,
        height=height,
        encoding="mono8",
        step=width,
        data=np.ascontiguousarray(image).tobytes(),
    )
    message.timestamp.FromNanoseconds(int(stamp_ns))
    return message
