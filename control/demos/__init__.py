"""Hitting-stroke demonstrations for the ProMP, and the script that makes them.

``strokes.npz`` is written by ``python -m birdie.control.demos.make_demos``: underhand lifts
of the WAM from a backswing at rest, through a hitting posture found by inverse kinematics
on the DH model (string-bed centre on a grid over the hitting area, the bed open ≈ 40–58°
up towards the net, 2.6–3.7 m/s), to rest.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from birdie.control.basis import RbfBasis
from birdie.control.errors import ControlError
from birdie.control.promp import LearnConfig, ProMP, learn_promp

STROKES_PATH = Path(__file__).with_name("strokes.npz")

#: The basis the stroke ProMPs are learned with: wide Gaussians (overlap 0.9, centres 0.1
#: beyond each end), whose fit of a swing keeps its jerk within the smoother's limits.
DEFAULT_BASIS = RbfBasis.from_overlap(n_basis=25, overlap=0.9, margin=0.1)


class Strokes(NamedTuple):
    """The shipped demonstrations.

    times: (n,) sample times [s], the same for every stroke, from 0 to the duration.
    q: (n_strokes, n, 7) joint positions [rad].
    hit_phase: phase of the hit (hit time / duration), the same for every stroke.
    hit_points: (n_strokes, 3) string-bed centre at the hit, world frame [m].
    hit_racket_velocities: (n_strokes, 3) string-bed centre velocity at the hit [m/s].
    q_hit: (n_strokes, 7) joint positions at the hit [rad].
    qd_hit: (n_strokes, 7) joint velocities at the hit [rad/s].
    """

    times: np.ndarray
    q: np.ndarray
    hit_phase: float
    hit_points: np.ndarray
    hit_racket_velocities: np.ndarray
    q_hit: np.ndarray
    qd_hit: np.ndarray


def load_strokes(path: str | Path = STROKES_PATH) -> Strokes:
    """Read the demonstrations written by make_demos; raises ControlError if unreadable."""
    fields = Strokes._fields
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            values = {name: data[name] for name in fields}
    except (OSError, KeyError, ValueError) as error:
        raise ControlError(f"cannot read stroke demonstrations from {path}: {error}") from error
    values["hit_phase"] = float(values["hit_phase"])
    return Strokes(**values)


def stroke_promp(
    *,
    basis: RbfBasis = DEFAULT_BASIS,
    config: LearnConfig | None = None,
    path: str | Path = STROKES_PATH,
) -> ProMP:
    """The ProMP learned from the shipped strokes (duration: theirs)."""
    strokes = load_strokes(path)
    return learn_promp(
        [strokes.times] * len(strokes.q), list(strokes.q), basis=basis, config=config
    )
