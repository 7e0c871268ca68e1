"""``birdie calibrate``: a calibration file for the tracker from a folder of target images.

The folder (as ``birdie simrig-views --target chessboard`` writes it, or as a lab collects
it) holds ``target.json`` (the hand-held board, the floor mat and its surveyed poses, the
camera ids) and ``camera_{id}/intrinsics_*.png`` and ``camera_{id}/floor_{k}.png`` (the
mat at pose k). Writes the calibration file (``--out``), and in ``--report DIR``
``calibration.json`` (per-camera and per-view reprojection RMS, skipped images, and with
``--truth`` the errors against the rig's cameras) and ``residuals.png`` (every corner's
residual, scaled, over the image).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from birdie.drivers.camera.calibrate import (
    Board,
    calibrate_camera,
    camera_model,
    floor_view,
    pose_errors,
    relative_pose,
)
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.calibration_file import save_calibration_file
from birdie.drivers.camera.errors import CalibrationError


def _board(spec: dict[str, Any]) -> Board:
    return Board(int(spec["cols"]), int(spec["rows"]), float(spec["square_m"]))


def _images(paths: list[Path]) -> dict[str, np.ndarray]:
    images = {}
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise CalibrationError(f"{path}: not an image OpenCV can read")
        images[path.name] = image
    return images


def calibrate_folder(folder: Path) -> tuple[list[CameraModel], dict[str, Any], dict[str, Any]]:
    """Calibrate every camera of ``folder``; returns the models, the report, and the
    residuals per camera (for the plot)."""
    try:
        target = json.loads((folder / "target.json").read_text())
    except (OSError, ValueError) as exc:
        raise CalibrationError(
            f"{folder}: needs target.json describing the targets: {exc}"
        ) from exc
    handheld, floor = _board(target["handheld"]), _board(target["floor"])
    poses = [(np.array(p["R_wb"]), np.array(p["t_wb"])) for p in target["floor"]["poses"]]
    models, report, residuals = [], {"cameras": {}}, {}
    for camera_id in target["cameras"]:
        sub = folder / f"camera_{camera_id}"
        views = _images(sorted(sub.glob("intrinsics_*.png")))
        if not views:
            raise CalibrationError(f"{sub}: no intrinsics_*.png images")
        first = next(iter(views.values()))
        size = (first.shape[1], first.shape[0])
        floor_images = _images(sorted(sub.glob("floor_*.png")))
        floor_poses = {f"floor_{k}.png": pose for k, pose in enumerate(poses)}
        unknown = sorted(set(floor_images) - set(floor_poses))
        if unknown:
            raise CalibrationError(f"{sub}: {unknown} have no surveyed pose in target.json")
        try:
            floor_seen = floor_view(floor_images, floor, floor_poses)
            calibration = calibrate_camera(views, handheld, floor_seen, size)
        except CalibrationError as exc:
            raise CalibrationError(f"camera {camera_id}: {exc}") from exc
        models.append(camera_model(camera_id, size, calibration))
        report["cameras"][camera_id] = {
            "image_size": list(size),
            "rms_px": calibration.rms_px,
            "views": dict(zip(calibration.views, calibration.per_view_rms_px, strict=True)),
            "skipped": calibration.skipped,
            "floor_rms_px": calibration.floor_rms_px,
            "floor_views": floor_seen.views,
            "floor_skipped": floor_seen.skipped,
        }
        residuals[camera_id] = (calibration.corners_px, calibration.residuals_px, size)
    return models, report, residuals


def truth_errors(models: list[CameraModel], truth_path: Path) -> dict[str, Any]:
    """Errors of ``models`` against a truth file (simrig-views' ``truth.json``)."""
    cameras = json.loads(truth_path.read_text())["cameras"]
    truths = {
        c: CameraModel.from_pose(
            camera_id=c,
            width=t["width"],
            height=t["height"],
            K=np.array(t["K"]),
            D=np.array(t["D"]),
            R_wc=np.array(t["R_wc"]),
            t_wc=np.array(t["t_wc"]),
        )
        for c, t in cameras.items()
    }
    errors: dict[str, Any] = {m.camera_id: pose_errors(m, truths[m.camera_id]) for m in models}
    for a, b in itertools.pairwise(models):
        R_est, t_est = relative_pose(a, b)
        R_true, t_true = relative_pose(truths[a.camera_id], truths[b.camera_id])
        cos = (np.trace(R_est @ R_true.T) - 1) / 2
        errors[f"{a.camera_id}->{b.camera_id}"] = {
            "translation_mm": float(np.linalg.norm(t_est - t_true) * 1e3),
            "rotation_deg": float(np.degrees(np.arccos(np.clip(cos, -1, 1)))),
        }
    return errors


def plot_residuals(path: Path, residuals: dict[str, Any], scale: float = 200.0) -> None:
    """One panel per camera: each corner's residual as an arrow, ``scale`` times longer."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(residuals), figsize=(6 * len(residuals), 4.8), squeeze=False)
    for ax, (camera_id, (corners, residual, size)) in zip(axes[0], residuals.items(), strict=True):
        rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
        ax.quiver(
            corners[:, 0], corners[:, 1], residual[:, 0], residual[:, 1],
            angles="xy", scale_units="xy", scale=1 / scale, width=0.002,
        )  # fmt: skip
        ax.set_xlim(0, size[0])
        ax.set_ylim(size[1], 0)
        ax.set_aspect("equal")
        ax.set_title(f"camera {camera_id}: RMS {rms:.3f} px (arrows ×{scale:g})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie calibrate``."""
    parser.add_argument("--views", required=True, type=Path, help="folder of target images")
    parser.add_argument("--out", required=True, type=Path, help="calibration file to write")
    parser.add_argument("--report", type=Path, help="folder for calibration.json and residuals.png")
    parser.add_argument("--truth", type=Path, help="the rig's truth.json: report errors against it")


def run(args: argparse.Namespace) -> int:
    """Calibrate, write the file and the report; print the report."""
    models, report, residuals = calibrate_folder(args.views)
    if args.truth is not None:
        report["errors_vs_truth"] = truth_errors(models, args.truth)
    save_calibration_file(args.out, models, report)
    if args.report is not None:
        args.report.mkdir(parents=True, exist_ok=True)
        (args.report / "calibration.json").write_text(json.dumps(report, indent=1) + "\n")
        plot_residuals(args.report / "residuals.png", residuals)
    for camera_id, entry in report["cameras"].items():
        skipped = entry["skipped"] + entry["floor_skipped"]
        if skipped:
            print(f"camera {camera_id}: skipped (no whole target): {skipped}", file=sys.stderr)
    json.dump(report, sys.stdout, indent=1)
    print()
    return 0
