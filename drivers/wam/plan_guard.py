"""Keep-out check of the WAM safety filter's plans (Ruckig trajectories) against the zones of
:mod:`birdie.drivers.wam.keepout`.

A trajectory is sampled at the midpoints of equal intervals, each sample covering its interval
by the lever-arm bound on how far the robot can move
(:meth:`~birdie.drivers.wam.keepout.KeepOut.lever_arms`). A full check runs forward kinematics
on every sample and leaves joint-space *certificate* balls around the approach and a *tube*
along the brake, against which the next plan of a streamed reference is usually cleared without
forward kinematics.
"""

from __future__ import annotations

import math

import numpy as np

from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.errors import KeepOutError
from birdie.drivers.wam.keepout import PARTS, ZONES, KeepOut, Violation


class PlanGuard:
    """Keep-out check of a safety-filter plan: the Ruckig trajectory to a target (the
    *approach*, whose per-joint extrema are known) and optionally the brake after it.

    Full check: each trajectory of duration T is sampled at the midpoints of ``ceil(T /
    check_interval)`` equal intervals; a sample with joint velocity v covers its interval
    (half-width τ) when its clearance is at least ``Σ_j L_j (|v_j| τ + a_j τ² / 2)`` (a_j: the
    acceleration bound) — a bound on how far any point of the robot can move in τ.

    Escape: a plan that starts inside a margin (the unchecked brake after an accepted target,
    or the watchdog's brake, can end there) is accepted when no sample is deeper than the
    start (counted in ``escapes``), so that the arm can be led out rather than held inside
    with every command refused.

    Fast paths, so that a smoothly streamed reference rarely pays for forward kinematics:

    - approach: the last full check left *certificates*, configurations q_k with clearance
      r_k, so every q with ``Σ_j L_j |q_j − q_k,j| ≤ r_k`` is clear; an approach whose joint
      box fits in one of those balls is clear. They sit at the approach box's centre and at
      ``certificates − 1`` points extrapolated along the approach's end state over
      ``horizon`` seconds.
    - brake: the last full check's brake samples q_i with clearances c_i form a *tube*; a new
      brake sampled at as many midpoints, q'_i with velocities v'_i, is clear when
      ``Σ_j L_j |q'_ij − q_ij| + Σ_j L_j (|v'_ij| τ' + a_j τ'² / 2) ≤ c_i`` for every i —
      the clearance is 1-Lipschitz in the weighted distance, so q'_i keeps at least
      ``c_i − Σ L |q' − q|`` and covers its own interval. No forward kinematics, a few
      ``at_time`` calls.

    keepout: the zones.
    acceleration_bound: joint acceleration bound [rad/s²], (7,).
    check_interval: longest sampling interval along a trajectory [s], > 0.
    certificates: number of certificate balls kept, >= 1.
    horizon: how far ahead the last certificate is extrapolated [s], >= 0.
    """

    def __init__(
        self,
        keepout: KeepOut,
        *,
        acceleration_bound: np.ndarray,
        check_interval: float,
        certificates: int = 12,
        horizon: float = 0.4,
    ) -> None:
        if not (math.isfinite(check_interval) and check_interval > 0.0):
            raise KeepOutError(f"`check_interval` must be > 0 [s], got {check_interval}")
        if certificates < 1:
            raise KeepOutError(f"`certificates` must be >= 1, got {certificates}")
        if not (math.isfinite(horizon) and horizon >= 0.0):
            raise KeepOutError(f"`horizon` must be >= 0 [s], got {horizon}")
        self.keepout = keepout
        self._lever = keepout.lever
        self._lever_list = self._lever.tolist()
        self._lever_acc = float(self._lever @ np.asarray(acceleration_bound, dtype=float))
        self._check_interval = check_interval
        self._ahead = np.linspace(0.0, horizon, certificates)[:, None]
        self._centres = np.zeros((certificates, kin.N_JOINTS))
        self._centre_lists = self._centres.tolist()
        self._radii = np.full(certificates, -1.0)
        self._radii_list = self._radii.tolist()
        self._last_hit = 0
        self._scan_order = [_nearest_first(start, certificates) for start in range(certificates)]
        self._tube_q = np.zeros((0, kin.N_JOINTS))
        self._tube_clear = np.zeros(0)
        self.full_checks = 0
        self.certificate_hits = 0
        self.escapes = 0

    def forget(self) -> None:
        """Drop the certificates and the tube: the next plan gets a full check."""
        self._radii[:] = -1.0
        self._radii_list = self._radii.tolist()
        self._tube_q = np.zeros((0, kin.N_JOINTS))
        self._tube_clear = np.zeros(0)

    def check(
        self, approach: object, low: list[float], high: list[float], brake: object | None = None
    ) -> Violation | None:
        """None when the plan stays out of every zone, else the first violation found.

        approach: the ``ruckig.Trajectory`` to the target.
        low, high: its per-joint minimum and maximum [rad], 7 each (low <= high).
        brake: the ``ruckig.Trajectory`` braking after the approach, checked too when given.
        """
        if self._ball_covers(low, high) and (brake is None or self._tube_covers(brake)):
            self.certificate_hits += 1
            return None
        return self._full_check(approach, np.array(low), np.array(high), brake)

    def _ball_covers(self, low: list[float], high: list[float]) -> bool:
        # Plain Python on 7 numbers per ball, starting from the ball that covered the last
        # approach and going outwards from it: a streamed approach moves along the balls'
        # path, forwards or backwards, so it or a neighbour nearly always covers (scanning
        # onwards and wrapping round cost a dozen tests when the approach stepped back one
        # ball). Whether some ball covers does not depend on the order. With low <= high,
        # max(hi - c, c - lo) is max(|lo - c|, |hi - c|), without four calls per joint.
        lever = self._lever_list
        radii, centres = self._radii_list, self._centre_lists
        for k in self._scan_order[self._last_hit]:
            radius = radii[k]
            if radius <= 0.0:
                continue
            reach = 0.0
            for weight, lo, hi, c in zip(lever, low, high, centres[k], strict=True):
                ahead, behind = hi - c, c - lo
                reach += weight * (ahead if ahead > behind else behind)
                if reach > radius:
                    break
            else:
                self._last_hit = k
                return True
        return False

    def _tube_covers(self, brake: object) -> bool:
        if brake.duration <= 0.0:
            return True  # it ends where the approach does, inside the approach's box
        m = len(self._tube_q)
        if m == 0:
            return False
        positions, velocities, tau = _midpoint_samples(brake, m)
        need = np.abs(positions - self._tube_q) @ self._lever
        need += np.abs(velocities) @ self._lever * tau + 0.5 * self._lever_acc * tau * tau
        return bool((need <= self._tube_clear).all())

    def _full_check(
        self, approach: object, low: np.ndarray, high: np.ndarray, brake: object | None
    ) -> Violation | None:
        self.full_checks += 1
        segments = [approach] if brake is None or brake.duration <= 0.0 else [approach, brake]
        parts = [
            _midpoint_samples(seg, max(1, math.ceil(seg.duration / self._check_interval)))
            for seg in segments
        ]
        n = sum(len(part[0]) for part in parts)
        m = len(self._ahead)
        q = np.empty((n + m + 1, kin.N_JOINTS))
        q[:n] = np.concatenate([part[0] for part in parts])
        _, end_velocity, end_acceleration = approach.at_time(approach.duration)
        q[n : n + m] = (
            0.5 * (low + high)
            + self._ahead * np.array(end_velocity)
            + 0.5 * self._ahead**2 * np.array(end_acceleration)
        )
        q[-1] = approach.at_time(0.0)[0]  # where the plan starts
        speed = np.abs(np.concatenate([part[1] for part in parts])) @ self._lever
        half = np.concatenate([np.full(len(part[0]), part[2]) for part in parts])
        zones = self.keepout.zone_clearances(self.keepout.points(q))
        clear = np.minimum(zones[:3].min(axis=(0, 2)), 0.5 * zones[3:].min(axis=(0, 2)))
        margin = clear[:n] - (speed * half + 0.5 * self._lever_acc * half * half)
        worst = int(np.argmin(margin))
        if margin[worst] < 0.0:
            self.forget()
            if clear[-1] < 0.0 and clear[:n].min() >= clear[-1]:
                # The arm is already inside a margin (an unchecked brake ended there): a plan
                # that goes no deeper is let through, so the arm can be led out again
                # instead of being held inside for good.
                self.escapes += 1
                return None
            zone, link = np.unravel_index(np.argmin(zones[:, worst, :]), zones[:, worst, :].shape)
            return Violation(
                zone=ZONES[zone], link=PARTS[link], sample=worst, clearance=float(margin[worst])
            )
        self._centres = q[n : n + m]
        self._centre_lists = self._centres.tolist()
        self._radii = clear[n : n + m]
        self._radii_list = self._radii.tolist()
        self._last_hit = 0
        if len(segments) == 2:
            first = len(parts[0][0])
            self._tube_q = q[first:n].copy()
            self._tube_clear = clear[first:n].copy()
        else:
            self._tube_q = np.zeros((0, kin.N_JOINTS))
            self._tube_clear = np.zeros(0)
        return None


def _nearest_first(start: int, count: int) -> list[int]:
    """0 .. count − 1 by distance from ``start``, ahead before behind: start, start + 1,
    start − 1, start + 2, …"""
    return sorted(range(count), key=lambda k: (abs(k - start), k < start))


def _midpoint_samples(trajectory: object, count: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Positions and velocities (count, 7) at the midpoints of ``count`` equal intervals of a
    Ruckig trajectory, and the intervals' half-width τ [s]."""
    tau = 0.5 * trajectory.duration / count
    positions = np.empty((count, kin.N_JOINTS))
    velocities = np.empty((count, kin.N_JOINTS))
    for m in range(count):
        positions[m], velocities[m], _ = trajectory.at_time((2 * m + 1) * tau)
    return positions, velocities, tau
