"""``birdie simrig-views``: a PNG strip (and an MP4) of what the rig cameras see of a few serves,
or (``--target chessboard``) calibration-target views for ``birdie calibrate``.

The serves are the rig's own (:class:`~birdie.simrig.rig.Rig`: serve machine, drag,
contacts), with the arm holding its home pose; its link and racket capsules are the
occluders. The strip has one row per camera: a trail panel (the brightest value of every
frame of every serve, so each serve's flight shows as a streak), then snapshots of the
first serve at evenly spaced instants. The MP4 (mp4v, if OpenCV can encode it here) shows
all cameras side by side, frame by frame, slowed down to ``--fps``. Frames are streamed:
only the trails and the first serve's shrunk frames are kept.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from birdie.simrig.camera_config import DistractorConfig, RigCameraError, default_camera_set
from birdie.simrig.config import RigConfig
from birdie.simrig.render import CameraRenderer, renderers_for
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.target_views import FLOOR_POSES, write_views

_PANEL_WIDTH = 320
#: Longest a serve is filmed [s] (a served shuttle lands well within it).
_MAX_FLIGHT_S = 3.0


class Reel:
    """What the views keep while filming, without holding every full frame.

    Per camera: the running brightest-value trail of all frames, and the frames of the
    first serve shrunk to panel width; every frame set (one per camera) goes to the
    video writer as soon as all cameras have delivered it.
    """

    def __init__(self, cameras: int, video: cv2.VideoWriter | None) -> None:
        self.trails: list[np.ndarray | None] = [None] * cameras
        self.first_serve: list[list[np.ndarray]] = [[] for _ in range(cameras)]
        self.video = video
        self._pending: list[deque[np.ndarray]] = [deque() for _ in range(cameras)]

    def add(self, serve: int, camera: int, image: np.ndarray) -> None:
        """Take frame ``image`` (height, width) uint8 of camera index ``camera`` in serve ``serve``."""
        trail = self.trails[camera]
        self.trails[camera] = image.copy() if trail is None else np.maximum(trail, image)
        if serve == 0:
            self.first_serve[camera].append(_shrink(image))
        if self.video is not None:
            self._pending[camera].append(image)
            while all(self._pending):
                self.video.write(np.hstack([queue.popleft() for queue in self._pending]))


def film_serves(
    rig: Rig,
    renderers: tuple[CameraRenderer, ...],
    serves: int,
    rng: np.random.Generator,
    reel: Reel,
) -> None:
    """Film ``serves`` serves into ``reel`` (a dropped frame repeats the camera's last image).

    Each camera's frames follow its own clock (frame k at ``mid_exposure_ns(k)`` on the rig
    clock); the shuttle state of the tick just after a frame's mid-exposure instant is
    moved back to that instant along its velocity (at most one control tick).
    """
    next_index = [0] * len(renderers)
    last: list[np.ndarray] = [r.background for r in renderers]
    for serve in range(serves):
        observation = rig.reset()
        hold = ServoCommand.hold(observation.position)
        for k, renderer in enumerate(renderers):
            period = renderer.camera.period_ns * 1e-9
            next_index[k] = max(next_index[k], math.ceil(rig.time / period))
        end = rig.time + _MAX_FLIGHT_S
        while not rig.done and rig.time < end:
            rig.step(hold)
            due = [
                r.camera.mid_exposure_ns(i) * 1e-9
                for r, i in zip(renderers, next_index, strict=True)
            ]
            if min(due) > rig.time:
                continue
            truth = rig.truth()
            occluders = rig.occluders()
            for k, renderer in enumerate(renderers):
                while renderer.camera.mid_exposure_ns(next_index[k]) * 1e-9 <= truth.time:
                    lag = renderer.camera.mid_exposure_ns(next_index[k]) * 1e-9 - truth.time
                    position = truth.shuttle_position + lag * truth.shuttle_velocity
                    frame = renderer.render(
                        next_index[k], position, truth.shuttle_velocity, occluders, rng
                    )
                    if frame.image is not None:
                        last[k] = frame.image
                    reel.add(serve, k, last[k])
                    next_index[k] += 1


def _shrink(image: np.ndarray) -> np.ndarray:
    height = round(image.shape[0] * _PANEL_WIDTH / image.shape[1])
    return cv2.resize(image, (_PANEL_WIDTH, height), interpolation=cv2.INTER_AREA)


def _panel(small: np.ndarray, label: str) -> np.ndarray:
    colour = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
    cv2.putText(
        colour, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 220, 255), 1, cv2.LINE_AA
    )
    return colour


def write_strip(path: Path, reel: Reel, serves: int, snapshots: int, rate_hz: float) -> None:
    """Write the PNG strip: per camera a trail panel and ``snapshots`` frames of the first serve."""
    rows = []
    for camera, (trail, first) in enumerate(zip(reel.trails, reel.first_serve, strict=True)):
        picks = np.linspace(0, len(first) - 1, snapshots).round().astype(int)
        panels = [_panel(_shrink(trail), f"camera {camera}: {serves} serves")]
        panels += [_panel(first[i], f"camera {camera}  t = {i / rate_hz:.3f} s") for i in picks]
        rows.append(np.hstack(panels))
    if not cv2.imwrite(str(path), np.vstack(rows)):
        raise RigCameraError(f"could not write PNG {str(path)!r}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Command-line options of ``birdie simrig-views``."""
    parser.add_argument("--output", default="simrig-views.png", help="PNG strip path")
    parser.add_argument(
        "--video", default=None, help="also write an MP4 here (e.g. simrig-views.mp4)"
    )
    parser.add_argument("--serves", type=int, default=3, help="number of serves (default 3)")
    parser.add_argument("--cameras", type=int, default=2, help="number of cameras (default 2)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument(
        "--snapshots", type=int, default=4, help="snapshot panels per camera (default 4)"
    )
    parser.add_argument(
        "--fps", type=float, default=30.0, help="MP4 frame rate (200 Hz frames, slowed)"
    )
    parser.add_argument(
        "--distractor", action="store_true", help="add a moving distractor blob to camera 0"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--target",
        choices=("chessboard",),
        help="instead: render calibration-target views for `birdie calibrate` into --out",
    )
    parser.add_argument(
        "--views", type=int, default=20, help="hand-held target views per camera (default 20)"
    )
    parser.add_argument("--out", default="calibration-views", help="folder for --target views")


def run(args: argparse.Namespace) -> int:
    """Render the serves and write the PNG strip (and the MP4 if asked), or with
    ``--target`` the calibration views (:mod:`birdie.simrig.target_views`)."""
    if args.target is not None:
        config = default_camera_set(count=args.cameras, width=args.width, height=args.height)
        out = write_views(config, args.views, Path(args.out), seed=args.seed)
        print(
            f"wrote {args.views} hand-held and {len(FLOOR_POSES)} floor views per camera to {out}"
        )
        return 0
    if args.serves < 1 or args.snapshots < 1:
        raise RigCameraError(
            f"--serves and --snapshots must be >= 1, got {args.serves}, {args.snapshots}"
        )
    if not args.fps > 0:
        raise RigCameraError(f"--fps must be > 0, got {args.fps}")
    distractor = (
        DistractorConfig(
            centre_px=(args.width * 0.2, args.height * 0.3), amplitude_px=(args.width * 0.05, 0.0)
        )
        if args.distractor
        else None
    )
    config = default_camera_set(
        count=args.cameras, width=args.width, height=args.height, distractor=distractor
    )
    renderers = renderers_for(config)
    video = None
    if args.video:
        size = (args.width * len(renderers), args.height)
        video = cv2.VideoWriter(args.video, cv2.VideoWriter_fourcc(*"mp4v"), args.fps, size, False)
        if not video.isOpened():
            print(
                f"OpenCV cannot encode mp4v here; no video written to {args.video}", file=sys.stderr
            )
            video = None
    reel = Reel(len(renderers), video)
    try:
        rig = Rig(RigConfig(seed=args.seed))
        film_serves(rig, renderers, args.serves, np.random.default_rng(args.seed), reel)
    finally:
        if video is not None:
            video.release()
    output = Path(args.output)
    write_strip(output, reel, args.serves, args.snapshots, config.cameras[0].rate_hz)
    print(f"wrote {output} ({len(renderers)} cameras, {args.serves} rig serves, arm at home)")
    if video is not None:
        print(f"wrote {args.video}")
    elif args.video:
        return 1
    return 0
