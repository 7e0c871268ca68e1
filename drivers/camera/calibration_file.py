"""The calibration file: every camera's ``CameraCalibration`` and ``FrameTransform``, as JSON.

Written by ``birdie calibrate`` and read by the tracker (its ``calibration`` parameter).
It holds exactly the Foxglove messages the tracker otherwise takes from the bus
(:meth:`~birdie.drivers.camera.calibration.CameraModel.to_foxglove`), in protobuf's JSON
mapping, so a file can be checked by eye and published as it is::

    {"cameras": [{"calibration": {CameraCalibration}, "transform": {FrameTransform}}, ...],
     "report": {...}}

``report`` (optional) is what the calibration measured (reprojection errors); the loader
ignores it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from google.protobuf import json_format

from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.errors import CalibrationError


def save_calibration_file(
    path: str | Path, models: Iterable[CameraModel], report: Mapping[str, Any] | None = None
) -> Path:
    """Write ``models`` (and ``report``) to ``path``; returns the path."""
    cameras = []
    for model in models:
        calibration, transform = model.to_foxglove()
        cameras.append(
            {
                "calibration": json_format.MessageToDict(calibration),
                "transform": json_format.MessageToDict(transform),
            }
        )
    document: dict[str, Any] = {"cameras": cameras}
    if report is not None:
        document["report"] = dict(report)
    path = Path(path)
    path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")
    return path


def load_calibration_file(path: str | Path) -> dict[str, tuple[CameraCalibration, FrameTransform]]:
    """Camera id → its (CameraCalibration, FrameTransform); each pair is checked by building
    its :class:`CameraModel`. Raises CalibrationError naming the file and what is wrong."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CalibrationError(f"calibration file {path}: cannot read it as JSON: {exc}") from exc
    cameras = document.get("cameras") if isinstance(document, dict) else None
    if not isinstance(cameras, list) or not cameras:
        raise CalibrationError(f"calibration file {path}: needs a non-empty list `cameras`")
    loaded: dict[str, tuple[CameraCalibration, FrameTransform]] = {}
    for index, entry in enumerate(cameras):
        try:
            calibration = json_format.ParseDict(entry["calibration"], CameraCalibration())
            transform = json_format.ParseDict(entry["transform"], FrameTransform())
        except (KeyError, TypeError, json_format.ParseError) as exc:
            raise CalibrationError(
                f"calibration file {path}: camera entry {index} needs `calibration` "
                f"(foxglove.CameraCalibration) and `transform` (foxglove.FrameTransform): {exc}"
            ) from exc
        try:
            model = CameraModel.from_foxglove(calibration, transform)
        except CalibrationError as exc:
            raise CalibrationError(f"calibration file {path}: {exc}") from exc
        if model.camera_id in loaded:
            raise CalibrationError(f"calibration file {path}: camera {model.camera_id!r} twice")
        loaded[model.camera_id] = (calibration, transform)
    return loaded


def load_camera_models(path: str | Path) -> dict[str, CameraModel]:
    """Camera id → :class:`CameraModel` of a calibration file."""
    return {
        camera_id: CameraModel.from_foxglove(calibration, transform)
        for camera_id, (calibration, transform) in load_calibration_file(path).items()
    }


def check_cameras(
    path: str | Path,
    loaded: Mapping[str, tuple[CameraCalibration, FrameTransform]],
    camera_ids: Sequence[str],
    image_size: tuple[int, int] | None = None,
) -> None:
    """Raise CalibrationError unless the file calibrates every camera of ``camera_ids`` and,
    when ``image_size`` (width, height) [px] is given, at that size; the message names the
    ids and sizes on both sides."""
    missing = [c for c in camera_ids if c not in loaded]
    if missing:
        raise CalibrationError(
            f"calibration file {path} has cameras {sorted(loaded)}, not {missing}: the "
            f"tracker's cameras are {list(camera_ids)}"
        )
    if image_size is None:
        return
    wrong = {
        c: (int(loaded[c][0].width), int(loaded[c][0].height))
        for c in camera_ids
        if (int(loaded[c][0].width), int(loaded[c][0].height)) != tuple(image_size)
    }
    if wrong:
        raise CalibrationError(
            f"calibration file {path} calibrates cameras {sorted(wrong)} at (width, height) "
            f"{sorted(set(wrong.values()))} px, but their images are {tuple(image_size)} px"
        )
