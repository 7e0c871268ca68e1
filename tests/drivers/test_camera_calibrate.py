"""``birdie calibrate`` on target views rendered through the rig's cameras recovers the rig's
intrinsics and poses; a view without the target is listed and skipped, too few views is an
error naming the count; the file it writes is what the tracker loads."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from birdie.drivers.camera import calibrate_cli
from birdie.drivers.camera.calibrate import MIN_VIEWS, Board
from birdie.drivers.camera.calibration_file import load_camera_models
from birdie.drivers.camera.errors import CalibrationError
from birdie.simrig.camera_config import default_camera_set
from birdie.simrig.target_views import write_views

#: Tolerances against the rig's truth: the measured errors with a margin (README, "Known
#: limits"). Two runs (15 views, seed 0; 12 views, seed 4) gave RMS 0.10 px (floor views
#: 0.15 px), centres 1.3-12 mm, rotations 0.05-0.21°, fx/fy within 0.61 px (0.12 %), cx/cy
#: within 1.9 px, and the extrinsics between the cameras 14-19 mm and 0.02-0.26° off.
RMS_PX, CENTRE_MM, ROTATION_DEG, FOCAL_PX, PRINCIPAL_PX = 0.2, 15.0, 0.3, 1.0, 2.5
RELATIVE_MM, RELATIVE_DEG = 25.0, 0.35
VIEWS = 12


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("views")
    write_views(default_camera_set(), VIEWS, out, seed=4)
    # A view without the target: a blank image among the hand-held ones.
    blank = out / "camera_0" / f"intrinsics_{VIEWS:03d}.png"
    cv2.imwrite(str(blank), np.full((480, 640), 110, np.uint8))
    return out


def _run(views: Path, out: Path) -> dict:
    args = argparse.Namespace(
        views=views, out=out / "cal.json", report=out, truth=views / "truth.json"
    )
    assert calibrate_cli.run(args) == 0
    return json.loads((out / "calibration.json").read_text())


@pytest.mark.slow
def test_calibration_recovers_the_rigs_cameras(views: Path, tmp_path: Path) -> None:
    """Every camera: reprojection RMS <= 0.2 px, optical centre within 15 mm of the rig's,
    rotation within 0.3°, focal lengths within 1 px and principal point within 2.5 px; the
    extrinsics between the cameras within 25 mm and 0.35°; the blank view is listed as skipped; the
    file loads as the tracker's models, and the residual plot is written."""
    report = _run(views, tmp_path)
    errors = report["errors_vs_truth"]
    for camera_id in ("0", "1"):
        entry = report["cameras"][camera_id]
        assert entry["rms_px"] <= RMS_PX and entry["floor_rms_px"] <= RMS_PX, entry
        assert len(entry["views"]) + len(entry["skipped"]) == VIEWS + (camera_id == "0")
        assert len(entry["views"]) >= VIEWS - 3
        error = errors[camera_id]
        assert error["centre_mm"] <= CENTRE_MM, error
        assert error["rotation_deg"] <= ROTATION_DEG, error
        for key in ("fx_px", "fy_px"):
            assert abs(error[key]) <= FOCAL_PX, error
        for key in ("cx_px", "cy_px"):
            assert abs(error[key]) <= PRINCIPAL_PX, error
    assert f"intrinsics_{VIEWS:03d}.png" in report["cameras"]["0"]["skipped"]
    assert errors["0->1"]["translation_mm"] <= RELATIVE_MM
    assert errors["0->1"]["rotation_deg"] <= RELATIVE_DEG
    models = load_camera_models(tmp_path / "cal.json")
    assert sorted(models) == ["0", "1"] and models["0"].width == 640
    assert (tmp_path / "residuals.png").stat().st_size > 10_000


@pytest.mark.slow
def test_too_few_views_is_an_error_naming_the_count(views: Path, tmp_path: Path) -> None:
    """With fewer than MIN_VIEWS hand-held images the calibration stops, naming how many
    showed the board and how many are needed."""
    few = tmp_path / "few"
    shutil.copytree(views, few)
    for path in sorted((few / "camera_1").glob("intrinsics_*.png"))[MIN_VIEWS - 1 :]:
        path.unlink()
    with pytest.raises(
        CalibrationError, match=rf"camera 1: {MIN_VIEWS - 1} of .*at least {MIN_VIEWS}"
    ):
        calibrate_cli.calibrate_folder(few)


def test_a_board_that_looks_the_same_turned_is_refused() -> None:
    """A board with two odd (or two even) inner-corner counts is refused: its origin could
    not be told from its 180° turn."""
    with pytest.raises(CalibrationError, match="180"):
        Board(7, 5, 0.3)
    Board(8, 5, 0.3)
