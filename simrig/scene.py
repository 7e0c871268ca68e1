"""The compiled MuJoCo scene: model and data, named ids, racket and link geometry.

:class:`Scene` compiles :func:`~birdie.simrig.assets.wam_court.build_mjcf` of a
configuration and answers geometric questions about the current state: the string bed's
pose and velocity, the arm's occluder capsules for the cameras, and the racket's response to
an impulse (the :class:`~birdie.simrig.string_bed.RacketContact` the shuttle's flight uses).
Queries read MuJoCo's kinematics, so call :meth:`Scene.refresh` after changing the state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from birdie.bus import frames
from birdie.simrig.assets.wam_court import DH_A, DH_D, LINK_CAPSULES, build_mjcf
from birdie.simrig.config import N_JOINTS, RigConfig
from birdie.simrig.errors import SimRigError, UnreachablePoseError


class Capsule(NamedTuple):
    """A capsule in the world frame: segment ends p0, p1 [m] (3,) and radius [m]."""

    p0: np.ndarray
    p1: np.ndarray
    radius: float


@dataclass(frozen=True)
class RacketState:
    """The string bed's pose and motion in the world frame.

    position: bed centre [m] (3,); rotation: world-from-bed (3, 3) whose columns are the bed
    normal (tool plate x), the head's y axis and the shaft (tool plate z);
    linear_velocity: of the bed centre [m/s] (3,); angular_velocity: [rad/s] (3,).
    """

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """Unit string-bed normal (3,)."""
        return self.rotation[:, 0]


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:
        raise SimRigError(f"the rig's MJCF has no {kind.name} named {name!r}")
    return index


class Scene:
    """MuJoCo model and data of the rig for one configuration.

    Attributes: ``model``, ``data``; ``shoulder``: world position of DH frame 0 [m] (3,);
    ``reach``: bound on the distance of any string-bed point from it [m].
    """

    def __init__(self, config: RigConfig) -> None:
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(config, visuals=False))
        self.data = mujoco.MjData(self.model)
        model = self.model
        self.bed_site = _id(model, mujoco.mjtObj.mjOBJ_SITE, "string_bed")
        self.tool_site = _id(model, mujoco.mjtObj.mjOBJ_SITE, "tool_plate")
        self.racket_body = _id(model, mujoco.mjtObj.mjOBJ_BODY, "racket")
        self.shuttle_mocap = int(
            model.body_mocapid[_id(model, mujoco.mjtObj.mjOBJ_BODY, "shuttle")]
        )
        self.home_key = _id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if model.nq != N_JOINTS or model.nv != N_JOINTS or model.nu != N_JOINTS:
            raise SimRigError(
                f"expected a {N_JOINTS}-joint arm, got nq={model.nq} nv={model.nv} nu={model.nu}"
            )
        capsules = [(body, spec) for body, specs in LINK_CAPSULES.items() for spec in specs]
        self._capsule_bodies = np.array(
            [_id(model, mujoco.mjtObj.mjOBJ_BODY, body) for body, _ in capsules]
        )
        self._capsule_p0 = np.array([spec[0] for _, spec in capsules])
        self._capsule_p1 = np.array([spec[1] for _, spec in capsules])
        self._capsule_radii = [float(spec[2]) for _, spec in capsules]
        self.shoulder = (0.0, 0.0, float(config.base_height))
        self.reach = (
            sum(abs(a) for a in DH_A)
            + sum(abs(d) for d in DH_D)
            + frames.RACKET_BED_OFFSET
            + max(frames.RACKET_HEAD_SEMI_Y, frames.RACKET_HEAD_SEMI_Z)
        )
        self._jacp = np.zeros((3, model.nv))
        self._response = np.zeros((3, model.nv))
        self._velocity = np.zeros(6)

    def refresh(self) -> None:
        """Recompute positions, centres of mass and velocities of the bodies from qpos/qvel."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_comVel(self.model, self.data)

    def refresh_positions(self) -> None:
        """Recompute body and site poses only (enough for :meth:`occluders` and
        :meth:`tool_plate_pose`)."""
        mujoco.mj_kinematics(self.model, self.data)

    def bed_pose(self) -> tuple[float, ...]:
        """String-bed pose now as (centre (3), row-major rotation (9)) Python floats
        (recomputes the body poses from qpos first)."""
        mujoco.mj_kinematics(self.model, self.data)
        return (
            *self.data.site_xpos[self.bed_site].tolist(),
            *self.data.site_xmat[self.bed_site].tolist(),
        )

    def racket_state(self) -> RacketState:
        """Pose and velocity of the string bed (after :meth:`refresh`)."""
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.bed_site, self._velocity, 0
        )
        return RacketState(
            position=self.data.site_xpos[self.bed_site].copy(),
            rotation=self.data.site_xmat[self.bed_site].reshape(3, 3).copy(),
            linear_velocity=self._velocity[3:].copy(),
            angular_velocity=self._velocity[:3].copy(),
        )

    def tool_plate_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of DH frame 7, the tool plate."""
        return (
            self.data.site_xpos[self.tool_site].copy(),
            self.data.site_xmat[self.tool_site].reshape(3, 3).copy(),
        )

    def occluders(self) -> list[Capsule]:
        """World capsules of the base, arm links, racket handle and racket head."""
        bodies = self._capsule_bodies
        origins = self.data.xpos[bodies]
        rotations = self.data.xmat[bodies].reshape(-1, 3, 3)
        p0 = origins + np.einsum("nij,nj->ni", rotations, self._capsule_p0)
        p1 = origins + np.einsum("nij,nj->ni", rotations, self._capsule_p1)
        return [Capsule(a, b, r) for a, b, r in zip(p0, p1, self._capsule_radii, strict=True)]

    def contact_response(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Velocity [m/s] (3,) of the racket's material point at ``point`` and J M⁻¹ Jᵀ [1/kg] (3, 3).

        Recomputes the mass matrix at the current configuration.
        """
        model, data = self.model, self.data
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_crb(model, data)
        mujoco.mj_factorM(model, data)
        mujoco.mj_jac(
            model, data, self._jacp, None, np.asarray(point, dtype=float), self.racket_body
        )
        mujoco.mj_solveM(model, data, self._response, self._jacp)
        return self._jacp @ data.qvel, self._jacp @ self._response.T

    def apply_impulse(self, point: np.ndarray, impulse: np.ndarray) -> None:
        """Change the joint velocities by M⁻¹ Jᵀ impulse for an impulse [N s] (3,) at the
        point last passed to :meth:`contact_response`."""
        self.data.qvel[:] += self._response.T @ np.asarray(impulse, dtype=float)

    def set_shuttle_marker(self, position: tuple[float, ...]) -> None:
        """Move the shuttle's (kinematic, drawn-only) body to ``position`` [m]."""
        self.data.mocap_pos[self.shuttle_mocap] = position[:3]


def bed_inverse_kinematics(
    scene: Scene,
    position: np.ndarray,
    normal: np.ndarray,
    initial: np.ndarray,
    *,
    iterations: int = 500,
    tolerance: float = 1e-5,
) -> np.ndarray:
    """Joint positions [rad] (7,) putting the string-bed centre at ``position`` [m] (3,)
    with its normal along ``normal`` (3,).

    Damped least squares from ``initial`` (7,), kept inside the joint range, with the two
    redundant degrees of freedom pulled towards ``initial`` in the task's null space. Works
    on a scratch copy of the scene's data; raises :class:`UnreachablePoseError` if the residual
    (position [m] and normal) stays above ``tolerance``.
    """
    model = scene.model
    data = mujoco.MjData(model)
    target_n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    target_p = np.asarray(position, dtype=float)
    rest = np.clip(np.asarray(initial, dtype=float), model.jnt_range[:, 0], model.jnt_range[:, 1])
    q = rest.copy()
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    residual = np.inf
    for _ in range(iterations):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        n = data.site_xmat[scene.bed_site].reshape(3, 3)[:, 0]
        error = np.concatenate([data.site_xpos[scene.bed_site] - target_p, n - target_n])
        residual = float(np.linalg.norm(error))
        if residual < tolerance:
            return q
        mujoco.mj_jacSite(model, data, jacp, jacr, scene.bed_site)
        skew = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
        jacobian = np.vstack([jacp, -skew @ jacr])
        pseudo_inverse = jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + 1e-6 * np.eye(6))
        null_space = np.eye(model.nv) - pseudo_inverse @ jacobian
        step = pseudo_inverse @ -error + null_space @ (0.2 * (rest - q))
        q = np.clip(q + step, model.jnt_range[:, 0], model.jnt_range[:, 1])
    raise UnreachablePoseError(
        f"no joint configuration within the range reaches the pose (residual {residual:.2e})"
    )
