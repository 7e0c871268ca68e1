"""The estimator's per-observation arithmetic, compiled with numba.

Each observation costs one EKF step and one hitting-plane prediction: some 25 RK4 steps of
the mean, a handful of transition-matrix steps and 7×7 products. In CPython that is
≈ 250 µs warm and 2–3× more in the tracking graph, where the process wakes every 5 ms with
cold caches while the rig renders and ships images on the other CPU; the compiled kernels
do the same arithmetic in a few µs and touch a few kB of machine code.

The kernels work on plain floats and small arrays with the operations of the Python
CPython code they replaced (the RK4 step with its transition matrix, and the predictor's
loop), in the same order, without ``fastmath``: on 3,000 random states the crossing's time
and state came out bit for bit the same and the covariances within 7e-16 (relative).
``cache=True`` keeps the machine code next to this file (``__pycache__``), so only the first
process after an install pays the compilation (≈ 2 s); the others load it in milliseconds.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: plane_crossing's outcomes.
CROSSED, LANDED, HORIZON, LANDS_AT_PLANE, BAD_INPUT, PAST, AWAY = 0, 1, 2, 3, 4, 5, 6
#: plane_crossing's settings, in this order.
CROSSING_SETTINGS = (
    "gravity",
    "x_hit",
    "max_step_s",
    "step_fraction",
    "covariance_substeps",
    "floor_z",
    "max_horizon_s",
    "acceleration_density",
    "drag_density",
)

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def _rates(vx, vy, vz, k, gravity, scale, previous, out):
    """Acceleration of velocity (vx, vy, vz) and, into out (12,), d/dt of the 3×4 block
    M = [I | 0] + scale · previous (12 floats row-major, M = [∂v/∂v0 | ∂v/∂k0]):
    D M + [0 | ∂a/∂k], with D = ∂a/∂v = −k (|v| I + v vᵀ/|v|) and ∂a/∂k = −|v| v."""
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    ks = k * speed
    if speed > 0.0:
        c = -k / speed
        d00 = c * vx * vx - ks
        d11 = c * vy * vy - ks
        d22 = c * vz * vz - ks
        d01 = c * vx * vy
        d02 = c * vx * vz
        d12 = c * vy * vz
    else:
        d00 = d11 = d22 = d01 = d02 = d12 = 0.0
    m = scale * previous
    m[0] += 1.0
    m[5] += 1.0
    m[10] += 1.0
    rows = ((d00, d01, d02, vx), (d01, d11, d12, vy), (d02, d12, d22, vz))
    for i in range(3):
        a, b, c2, vi = rows[i]
        for j in range(4):
            out[4 * i + j] = a * m[j] + b * m[4 + j] + c2 * m[8 + j]
        out[4 * i + 3] -= speed * vi
    return -ks * vx, -ks * vy, -ks * vz - gravity


@numba.njit(**_JIT)
def rk4_step(state, k, gravity, h, blocks):
    """One RK4 step of length h [s] of the flight and its variational equation: state[0:6]
    = (p, v) [m, m/s] with drag k = 1/L [1/m] and gravity [m/s²], in place; into blocks
    (24,) the 6×4 row-major ∂(p, v)_new/∂(v, k) (the rest of Φ is [I 0] for p, e_k for k).

    Stage i's block is M_i = [I | 0] + c_i r_{i-1} (c = h/2, h/2, h), with r_i = D M_i +
    [0 | ∂a/∂k] its rate; at stage 1, M_1 = [I | 0] and r_1 = [D | ∂a/∂k]. Then
    ∂p_new = h/6 (M1 + 2 M2 + 2 M3 + M4) = h [I | 0] + h²/6 (r1 + r2 + r3) and
    ∂v_new = [I | 0] + h/6 (r1 + 2 r2 + 2 r3 + r4).
    """
    px, py, pz, vx, vy, vz = state[0], state[1], state[2], state[3], state[4], state[5]
    half = 0.5 * h
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    ks = k * speed
    a1x, a1y, a1z = -ks * vx, -ks * vy, -ks * vz - gravity
    r1 = np.zeros(12)
    if speed > 0.0:
        c = -k / speed
        d01, d02, d12 = c * vx * vy, c * vx * vz, c * vy * vz
        r1[0], r1[1], r1[2], r1[3] = c * vx * vx - ks, d01, d02, -speed * vx
        r1[4], r1[5], r1[6], r1[7] = d01, c * vy * vy - ks, d12, -speed * vy
        r1[8], r1[9], r1[10], r1[11] = d02, d12, c * vz * vz - ks, -speed * vz
    r2, r3, r4 = np.empty(12), np.empty(12), np.empty(12)
    v2x, v2y, v2z = vx + half * a1x, vy + half * a1y, vz + half * a1z
    a2x, a2y, a2z = _rates(v2x, v2y, v2z, k, gravity, half, r1, r2)
    v3x, v3y, v3z = vx + half * a2x, vy + half * a2y, vz + half * a2z
    a3x, a3y, a3z = _rates(v3x, v3y, v3z, k, gravity, half, r2, r3)
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    a4x, a4y, a4z = _rates(v4x, v4y, v4z, k, gravity, h, r3, r4)
    sixth = h / 6.0
    state[0] = px + sixth * (vx + 2.0 * (v2x + v3x) + v4x)
    state[1] = py + sixth * (vy + 2.0 * (v2y + v3y) + v4y)
    state[2] = pz + sixth * (vz + 2.0 * (v2z + v3z) + v4z)
    state[3] = vx + sixth * (a1x + 2.0 * (a2x + a3x) + a4x)
    state[4] = vy + sixth * (a1y + 2.0 * (a2y + a3y) + a4y)
    state[5] = vz + sixth * (a1z + 2.0 * (a2z + a3z) + a4z)
    c = h * sixth
    for i in range(12):
        blocks[i] = c * (r1[i] + r2[i] + r3[i])
        blocks[12 + i] = sixth * (r1[i] + 2.0 * (r2[i] + r3[i]) + r4[i])
    blocks[0] += h
    blocks[5] += h
    blocks[10] += h
    blocks[12] += 1.0
    blocks[17] += 1.0
    blocks[22] += 1.0


@numba.njit(**_JIT)
def _product(a, b, out):
    """out ← a b (the sums in index order)."""
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            total = 0.0
            for m in range(a.shape[1]):
                total += a[i, m] * b[m, j]
            out[i, j] = total


@numba.njit(**_JIT)
def _product_transposed(a, b, out):
    """out ← a bᵀ (the sums in index order)."""
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            total = 0.0
            for m in range(a.shape[1]):
                total += a[i, m] * b[j, m]
            out[i, j] = total


@numba.njit(**_JIT)
def transition_matrix(blocks, stm):
    """stm (7, 7) ← the step's Φ: the identity but for rows 0–5 of columns 3–6, which are
    blocks (24,) row-major (as rk4_step gives them)."""
    stm[:, :] = 0.0
    for i in range(7):
        stm[i, i] = 1.0
    for i in range(6):
        for j in range(4):
            stm[i, 3 + j] = blocks[4 * i + j]


@numba.njit(**_JIT)
def propagate_covariance(cov, stm, scratch):
    """cov (7, 7) ← Φ cov Φᵀ in place, Φ = stm (7, 7)."""
    _product(stm, cov, scratch)
    _product_transposed(scratch, stm, cov)


@numba.njit(**_JIT)
def add_process_noise(cov, acceleration_density, drag_density, h):
    """cov (7, 7) += Q(h) in place (noise.ProcessNoise.discrete)."""
    dt = abs(h)
    q = acceleration_density
    position, cross, velocity = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
    for i in range(3):
        cov[i, i] += position
        cov[i, i + 3] += cross
        cov[i + 3, i] += cross
        cov[i + 3, i + 3] += velocity
    cov[6, 6] += drag_density * dt


@numba.njit(**_JIT)
def _hermite_root(x0, d0, x1, d1, target):
    """θ in [0, 1] where the cubic Hermite through (x0, d0) at 0 and (x1, d1) at 1 hits
    target (Newton from the linear guess; see intercept._hermite_root)."""
    theta = (x0 - target) / (x0 - x1)
    for _ in range(8):
        t2 = theta * theta
        t3 = t2 * theta
        value = (
            (2 * t3 - 3 * t2 + 1) * x0
            + (t3 - 2 * t2 + theta) * d0
            + (-2 * t3 + 3 * t2) * x1
            + (t3 - t2) * d1
            - target
        )
        slope = (
            (6 * t2 - 6 * theta) * (x0 - x1)
            + (3 * t2 - 4 * theta + 1) * d0
            + (3 * t2 - 2 * theta) * d1
        )
        step = value / slope
        theta = min(1.0, max(0.0, theta - step))
        if abs(step) < 1e-12:
            break
    return theta


@numba.njit(**_JIT)
def _mean_step(px, py, pz, vx, vy, vz, k, gravity, h):
    """One RK4 step of the flight alone (no transition matrix): rk4_step's stages for p, v."""
    half = 0.5 * h
    ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
    a1x, a1y, a1z = -ks * vx, -ks * vy, -ks * vz - gravity
    v2x, v2y, v2z = vx + half * a1x, vy + half * a1y, vz + half * a1z
    ks = k * math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
    a2x, a2y, a2z = -ks * v2x, -ks * v2y, -ks * v2z - gravity
    v3x, v3y, v3z = vx + half * a2x, vy + half * a2y, vz + half * a2z
    ks = k * math.sqrt(v3x * v3x + v3y * v3y + v3z * v3z)
    a3x, a3y, a3z = -ks * v3x, -ks * v3y, -ks * v3z - gravity
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    ks = k * math.sqrt(v4x * v4x + v4y * v4y + v4z * v4z)
    sixth = h / 6.0
    return (
        px + sixth * (vx + 2.0 * (v2x + v3x) + v4x),
        py + sixth * (vy + 2.0 * (v2y + v3y) + v4y),
        pz + sixth * (vz + 2.0 * (v2z + v3z) + v4z),
        vx + sixth * (a1x + 2.0 * (a2x + a3x) + -ks * v4x),
        vy + sixth * (a1y + 2.0 * (a2y + a3y) + -ks * v4y),
        vz + sixth * (a1z + 2.0 * (a2z + a3z) + (-ks * v4z - gravity)),
    )


@numba.njit(**_JIT)
def plane_crossing(mean, covariance, settings, plane_covariance):
    """The crossing of x = x_hit from mean (7,) [p, v, k] with covariance (7, 7), which it
    leaves as is: InterceptPredictor.predict's loop (see there). settings (9,): the values
    named by CROSSING_SETTINGS.

    Returns (outcome, time, px, py, pz, vx, vy, vz, time_variance) and fills
    plane_covariance (6, 6) when the outcome is CROSSED. BAD_INPUT: a non-finite mean or
    covariance or k < 0; PAST: already at or past the plane; AWAY: vx >= 0; LANDED:
    z < floor_z on the way (px is where); HORIZON: no crossing within max_horizon;
    LANDS_AT_PLANE: z < floor_z at the plane (pz is the height).
    """
    gravity, x_hit, max_step, fraction = settings[0], settings[1], settings[2], settings[3]
    substeps, floor_z, max_horizon = int(settings[4]), settings[5], settings[6]
    acceleration_density, drag_density = settings[7], settings[8]
    for i in range(7):
        if not math.isfinite(mean[i]):
            return BAD_INPUT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for j in range(7):
            if not math.isfinite(covariance[i, j]):
                return BAD_INPUT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if mean[6] < 0.0:
        return BAD_INPUT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if mean[0] <= x_hit:
        return PAST, 0.0, mean[0], mean[1], mean[2], mean[3], mean[4], mean[5], 0.0
    if mean[3] >= 0.0:
        return AWAY, 0.0, mean[0], mean[1], mean[2], mean[3], mean[4], mean[5], 0.0
    k = mean[6]
    px, py, pz, vx, vy, vz = mean[0], mean[1], mean[2], mean[3], mean[4], mean[5]
    cov = covariance.copy()
    scratch, stm = np.empty((7, 7)), np.empty((7, 7))
    blocks = np.empty(24)
    span_state = np.empty(6)
    t = 0.0
    h = max_step
    new_px = new_vx = 0.0
    crossed = False
    while not crossed:
        span_state[0], span_state[1], span_state[2] = px, py, pz
        span_state[3], span_state[4], span_state[5] = vx, vy, vz
        span = 0.0
        for _ in range(substeps):
            ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
            h = min(max_step, fraction / ks) if ks > 0.0 else max_step
            new_px, npy, npz, new_vx, nvy, nvz = _mean_step(px, py, pz, vx, vy, vz, k, gravity, h)
            if new_px <= x_hit:
                crossed = True
                break
            px, py, pz, vx, vy, vz = new_px, npy, npz, new_vx, nvy, nvz
            t, span = t + h, span + h
            if pz < floor_z:
                return LANDED, t, px, py, pz, vx, vy, vz, 0.0
            if t > max_horizon:
                return HORIZON, t, px, py, pz, vx, vy, vz, 0.0
        if crossed:
            part = _hermite_root(px, vx * h, new_px, new_vx * h, x_hit) * h
            px, py, pz, vx, vy, vz = _mean_step(px, py, pz, vx, vy, vz, k, gravity, part)
            t, span = t + part, span + part
        if span > 0.0:
            rk4_step(span_state, k, gravity, span, blocks)
            transition_matrix(blocks, stm)
            propagate_covariance(cov, stm, scratch)
            add_process_noise(cov, acceleration_density, drag_density, span)
    # Last Newton correction along the flow f = [v, a, 0], then f there.
    c = -k * math.sqrt(vx * vx + vy * vy + vz * vz)
    correction = (x_hit - px) / vx
    px, py, pz = px + vx * correction, py + vy * correction, pz + vz * correction
    vx, vy, vz = (
        vx + c * vx * correction,
        vy + c * vy * correction,
        vz + (c * vz - gravity) * correction,
    )
    if pz < floor_z:
        return LANDS_AT_PLANE, t + correction, px, py, pz, vx, vy, vz, 0.0
    c = -k * math.sqrt(vx * vx + vy * vy + vz * vz)
    # P_plane = M P Mᵀ, M = I − f e_xᵀ / f_x: column 0 of M is −f / f_x but for its 0.
    column = np.empty(7)
    column[0] = 0.0
    column[1] = -(vy / vx)
    column[2] = -(vz / vx)
    column[3] = -(c * vx / vx)
    column[4] = -(c * vy / vx)
    column[5] = -((c * vz - gravity) / vx)
    column[6] = 0.0
    projection = np.eye(7)
    for i in range(7):
        projection[i, 0] = column[i]
    _product(projection, cov, scratch)
    full = np.empty((7, 7))
    _product_transposed(scratch, projection, full)
    plane_covariance[:, :] = full[0:6, 0:6]
    return CROSSED, t + correction, px, py, pz, vx, vy, vz, cov[0, 0] / (vx * vx)


@numba.njit(**_JIT)
def ekf_predict(x, covariance, transition, process_noise, gravity, h):
    """One EKF predict of length h [s]: x (7,) [p, v, k] ← its RK4 step, transition (7, 7)
    ← the step's Φ, covariance (7, 7) ← Φ P Φᵀ + Q with Q = process_noise (7, 7); in place."""
    blocks = np.empty(24)
    rk4_step(x, x[6], gravity, h, blocks)
    transition_matrix(blocks, transition)
    propagate_covariance(covariance, transition, np.empty((7, 7)))
    for i in range(7):
        for j in range(7):
            covariance[i, j] += process_noise[i, j]


@numba.njit(**_JIT)
def ekf_gated_update(x, covariance, z, z_covariance, gate, gain):
    """Fuse the position z (3,) with covariance R (3, 3) into x (7,), P (7, 7) if its
    squared Mahalanobis distance rᵀ S⁻¹ r (S = P[:3, :3] + R) is at most gate.

    The update is filterpy's EKF update for H = [I 0] in Joseph form, P ← (I − K H) P
    (I − K H)ᵀ + K R Kᵀ, K = P Hᵀ S⁻¹ written into gain (7, 3); k = x[6] is kept >= 0.
    Returns (fused, d²); d² is inf when |r|² > gate · tr S, which implies d² > gate
    (λ_max(S) <= tr S), so the far-off distractor costs no solve.
    """
    r0, r1, r2 = z[0] - x[0], z[1] - x[1], z[2] - x[2]
    s00 = covariance[0, 0] + z_covariance[0, 0]
    s01 = covariance[0, 1] + z_covariance[0, 1]
    s02 = covariance[0, 2] + z_covariance[0, 2]
    s10 = covariance[1, 0] + z_covariance[1, 0]
    s11 = covariance[1, 1] + z_covariance[1, 1]
    s12 = covariance[1, 2] + z_covariance[1, 2]
    s20 = covariance[2, 0] + z_covariance[2, 0]
    s21 = covariance[2, 1] + z_covariance[2, 1]
    s22 = covariance[2, 2] + z_covariance[2, 2]
    if r0 * r0 + r1 * r1 + r2 * r2 > gate * (s00 + s11 + s22):
        return False, math.inf
    # S⁻¹ by cofactors (S is 3×3 symmetric positive definite).
    c00 = s11 * s22 - s12 * s21
    c01 = s02 * s21 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c10 = s12 * s20 - s10 * s22
    c11 = s00 * s22 - s02 * s20
    c12 = s02 * s10 - s00 * s12
    c20 = s10 * s21 - s11 * s20
    c21 = s01 * s20 - s00 * s21
    c22 = s00 * s11 - s01 * s10
    det = s00 * c00 + s01 * c10 + s02 * c20
    inverse = np.empty((3, 3))
    inverse[0, 0], inverse[0, 1], inverse[0, 2] = c00 / det, c01 / det, c02 / det
    inverse[1, 0], inverse[1, 1], inverse[1, 2] = c10 / det, c11 / det, c12 / det
    inverse[2, 0], inverse[2, 1], inverse[2, 2] = c20 / det, c21 / det, c22 / det
    residual = np.array((r0, r1, r2))
    distance2 = 0.0
    for i in range(3):
        for j in range(3):
            distance2 += residual[i] * inverse[i, j] * residual[j]
    if distance2 > gate:
        return False, distance2
    _product(covariance[:, 0:3], inverse, gain)
    for i in range(7):
        x[i] += gain[i, 0] * r0 + gain[i, 1] * r1 + gain[i, 2] * r2
    # (I − K H) P (I − K H)ᵀ + K R Kᵀ, with (I − K H) = I but for columns 0–2, I − K there.
    i_kh = np.eye(7)
    for i in range(7):
        for j in range(3):
            i_kh[i, j] -= gain[i, j]
    left, kr, noise = np.empty((7, 7)), np.empty((7, 3)), np.empty((7, 7))
    _product(i_kh, covariance, left)
    _product(gain, z_covariance, kr)
    _product_transposed(kr, gain, noise)
    _product_transposed(left, i_kh, covariance)
    for i in range(7):
        for j in range(7):
            covariance[i, j] += noise[i, j]
    x[6] = max(x[6], 0.0)
    return True, distance2


_warm = False


def warm_up() -> None:
    """Load (or, after an install, compile) every kernel with the argument types the
    estimator passes, so that the first observation does not wait for it (≈ 0.2 s from
    the cache, seconds to compile). Call it while the process starts up; later calls
    return at once."""
    global _warm
    if _warm:
        return
    _warm = True
    state = np.array((5.0, 0.0, 1.5, -10.0, 0.0, 3.0, 0.2))
    covariance = np.eye(7) * 1e-4
    transition, noise = np.eye(7), np.zeros((7, 7))
    ekf_predict(state.copy(), covariance.copy(), transition, noise, 9.81, 0.005)
    ekf_gated_update(
        state.copy(), covariance.copy(), state[0:3].copy(), np.eye(3) * 1e-6, 16.0, np.empty((7, 3))
    )
    rk4_step(state.copy(), 0.2, 9.81, 0.005, np.empty(24))
    transition_matrix(np.zeros(24), np.empty((7, 7)))
    settings = np.array((9.81, 1.0, 0.04, 0.1, 3.0, 0.0, 3.0, 1e-5, 1e-7))
    plane_crossing(state, covariance, settings, np.empty((6, 6)))
