"""The static background a rig camera sees: the hall, the court lines and the net.

Every pixel's viewing ray (through the published calibration, distortion included) is
traced to the hall's floor, walls or ceiling and through the net, so the court lines and
the net tape appear exactly where a tracker that knows the calibration expects them.
Smooth procedural texture (seeded) and lens vignetting are added. Computed once per
camera geometry and seed; frames only copy it.
"""

from __future__ import annotations

import cv2
import numpy as np

from birdie.bus.frames import NET_HEIGHT_POSTS, NET_X
from birdie.simrig.cameras import Camera

#: The hall around the court, an axis-aligned box (floor at z = 0) [m]; it grows to hold a
#: camera placed outside it.
_HALL_MIN = (-6.0, -7.0, 0.0)
_HALL_MAX = (13.0, 7.0, 6.0)
#: Grey levels of the hall: moderate contrast (a hall lit for high-speed cameras), all far
#: below the marker so a threshold separates them, and low enough in contrast that edge
#: pixels of the marker (mixed with what is behind) shift its centroid little.
_GREY_FLOOR, _GREY_CEILING, _GREY_WALL, _GREY_LINE, _GREY_NET = 70.0, 112.0, 98.0, 122.0, 50.0
_GREY_SEAM_DEPTH, _NET_OPACITY, _TEXTURE_AMPLITUDE = 12.0, 0.3, 8.0
_GREY_RANGE = (30.0, 140.0)


def _smooth_noise(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """Multi-octave value noise (height, width), zero mean, about unit amplitude."""
    image = np.zeros((height, width), np.float32)
    for cells, amplitude in ((4, 0.6), (16, 0.3), (64, 0.15)):
        grid = rng.standard_normal((max(2, cells * height // width) + 2, cells + 2))
        image += amplitude * cv2.resize(
            grid.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC
        )
    return image


def _line_coverage(distance: np.ndarray, half_width: float, footprint: np.ndarray) -> np.ndarray:
    """Anti-aliased coverage of a painted line: distance and footprint (pixel size there) [m]."""
    return np.clip((half_width - distance) / footprint + 0.5, 0.0, 1.0)


def _world_rays(camera: Camera, step: int = 8) -> np.ndarray:
    """Unit viewing rays (3, height * width) of every pixel (row-major) in world coordinates, float32.

    Undistorted on a grid every ``step`` px and bilinearly interpolated (the distortion
    is smooth, so the interpolation error is far below a pixel).
    """
    width, height = camera.width, camera.height
    us, vs = np.arange(0, width + step, step), np.arange(0, height + step, step)
    grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2).astype(float)
    coarse = camera.normalized_rays(grid)[:, :2].reshape(len(vs), len(us), 2).astype(np.float32)
    map_u = np.broadcast_to(np.arange(width, dtype=np.float32) / step, (height, width))
    map_v = np.broadcast_to(np.arange(height, dtype=np.float32)[:, None] / step, (height, width))
    flat = cv2.remap(
        coarse, np.ascontiguousarray(map_u), np.ascontiguousarray(map_v), cv2.INTER_LINEAR
    ).reshape(-1, 2)
    rays = camera.rotation_world_camera.astype(np.float32) @ np.vstack(
        [flat.T, np.ones((1, len(flat)), np.float32)]
    )
    return rays / np.sqrt(np.sum(rays * rays, axis=0))


def _painted_lines(distances: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Coverage of 4 cm wide lines at the smallest of several distances (k, n) [m]."""
    return _line_coverage(np.min(distances, axis=0), 0.02, footprint)


def scene_background(camera: Camera, rng: np.random.Generator) -> np.ndarray:
    """The camera's static view of the hall (height, width) uint8, grey levels in [30, 140].

    Each pixel's ray is traced to the hall's floor, walls or ceiling (a box around the
    court) and through the net: the floor carries the court lines (anti-aliased), the
    walls panel seams, the net a dark mesh band under its white tape; smooth value noise
    and lens vignetting are added. Lines stay darker than the bright marker (≈ 250).
    """
    width, height = camera.width, camera.height
    rays = _world_rays(camera)
    origin = camera.position_world.astype(np.float32)
    low = np.minimum(_HALL_MIN, origin - 1.0)
    high = np.maximum(_HALL_MAX, origin + 1.0)
    low[2] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        exits = np.stack(
            [(np.where(rays[a] > 0, high[a], low[a]) - origin[a]) / rays[a] for a in range(3)]
        )
    exits = np.where(np.isfinite(exits) & (exits > 0), exits, np.inf).astype(np.float32)
    surface = np.argmin(exits, axis=0)
    distance = np.min(exits, axis=0)
    incidence = np.abs(np.take_along_axis(rays, surface[None], axis=0)[0])
    footprint = distance / (camera.K[0, 0] * np.maximum(incidence, 0.15))
    floor = (surface == 2) & (rays[2] < 0)
    image = np.where(surface == 2, np.where(floor, _GREY_FLOOR, _GREY_CEILING), _GREY_WALL)
    image = image.astype(np.float32)
    on = np.nonzero(floor)[0]
    x = origin[0] + distance[on] * rays[0, on] - NET_X
    y = origin[1] + distance[on] * rays[1, on]
    ax, ay = np.abs(x), np.abs(y)
    across = np.abs(ax[None] - np.array([1.98, 5.94, 6.7], np.float32)[:, None])
    along = np.abs(ay[None] - np.array([0.0, 2.59, 3.05], np.float32)[:, None])
    along[0] = np.where((ax >= 1.98) & (ax <= 6.72), along[0], np.inf)
    court = np.maximum(
        _painted_lines(across, footprint[on]) * (ay <= 3.07),
        _painted_lines(along, footprint[on]) * (ax <= 6.72),
    )
    image[on] += court * (_GREY_LINE - image[on])
    on = np.nonzero(surface != 2)[0]
    wall_axis = np.where(surface[on] == 0, 1, 0)
    along_wall = origin[wall_axis] + distance[on] * rays[wall_axis, on]
    seam = np.abs((along_wall + 0.625) % 1.25 - 0.625)
    image[on] -= _GREY_SEAM_DEPTH * _line_coverage(seam, 0.02, footprint[on])
    with np.errstate(divide="ignore", invalid="ignore"):
        to_net = (NET_X - origin[0]) / rays[0]
    on = np.nonzero((to_net > 0) & (to_net < distance))[0]
    net_y = origin[1] + to_net[on] * rays[1, on]
    net_z = origin[2] + to_net[on] * rays[2, on]
    in_net = (
        (np.abs(net_y) <= 3.05) & (net_z <= NET_HEIGHT_POSTS) & (net_z >= NET_HEIGHT_POSTS - 0.76)
    )
    tape = in_net & (net_z >= NET_HEIGHT_POSTS - 0.075)
    mesh = on[in_net & ~tape]
    image[mesh] += _NET_OPACITY * (_GREY_NET - image[mesh])
    image[on[tape]] = _GREY_LINE
    image = image.reshape(height, width) + _TEXTURE_AMPLITUDE * _smooth_noise(width, height, rng)
    radius2 = ((np.arange(width) - camera.K[0, 2]) / width) ** 2 + (
        (np.arange(height)[:, None] - camera.K[1, 2]) / width
    ) ** 2
    image *= (1.0 - 0.5 * radius2).astype(np.float32)
    return np.clip(image, *_GREY_RANGE).round().astype(np.uint8)


_BACKGROUNDS: dict[tuple, np.ndarray] = {}
_BACKGROUNDS_KEPT = 16


def cached_background(camera: Camera) -> np.ndarray:
    """scene_background of the camera's seed, computed once per geometry and seed (read-only)."""
    c = camera.config
    key = (
        c.width,
        c.height,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.distortion,
        c.position,
        c.look_at,
        c.up,
        c.background_seed,
    )
    image = _BACKGROUNDS.get(key)
    if image is None:
        image = scene_background(camera, np.random.default_rng(c.background_seed))
        image.flags.writeable = False
        if len(_BACKGROUNDS) >= _BACKGROUNDS_KEPT:
            _BACKGROUNDS.pop(next(iter(_BACKGROUNDS)))
        _BACKGROUNDS[key] = image
    return image
