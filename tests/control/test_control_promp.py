"""Tests of the joint-space ProMP (birdie.control.promp).

Every formula is checked against an independent answer: movement_primitives (position
conditioning, basis, trajectories), a brute-force joint Gaussian over [w; y] written here
with dense matrices, finite differences in time, and Monte-Carlo samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from movement_primitives.promp import ProMP as ReferenceProMP

from birdie.bus import frames
from birdie.control.basis import RbfBasis
from birdie.control.demos import STROKES_PATH, load_strokes, make_demos, stroke_promp
from birdie.control.errors import ControlError, NotPositiveDefiniteError, PrompError
from birdie.control.promp import LearnConfig, ProMP, learn_promp
from birdie.control.promp_conditioning import ViaPoint
from birdie.drivers.wam import kinematics
from birdie.drivers.wam.limits import JointLimits
from birdie.simrig.config import RigConfig
from birdie.simrig.scene import Scene

N_DOF = 7
N_BASIS = 10
SHIPPED = stroke_promp()


def random_prior(
    rng: np.random.Generator, *, n_dof: int = N_DOF, n_basis: int = N_BASIS, duration: float = 1.0
) -> ProMP:
    """A ProMP with a random mean and a random well-conditioned full covariance."""
    size = n_dof * n_basis
    factor = rng.normal(size=(size, size)) * 0.05
    cov = factor @ factor.T + 1e-3 * np.eye(size)
    return ProMP(
        basis=RbfBasis.from_overlap(n_basis=n_basis),
        n_dof=n_dof,
        weight_mean=rng.normal(size=size) * 0.5,
        weight_cov=cov,
        duration=duration,
    )


def dense_design(promp: ProMP, rows: list[tuple[float, str]]) -> np.ndarray:
    """H built explicitly: one block of n_dof rows per (phase, 'q' | 'qd') observation,
    observation-major (joint j of observation k at row k·n_dof + j)."""
    n_basis = promp.basis.n_basis
    blocks = []
    for phase, kind in rows:
        grid = promp.basis.evaluate(phase)
        row = grid.values[0] if kind == "q" else grid.derivatives[0] / promp.duration
        block = np.zeros((promp.n_dof, promp.n_dof * n_basis))
        for joint in range(promp.n_dof):
            block[joint, joint * n_basis : (joint + 1) * n_basis] = row
        blocks.append(block)
    return np.vstack(blocks)


def brute_force_condition(
    mean: np.ndarray, cov: np.ndarray, design: np.ndarray, observed: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Condition w on y = H w + ε via the joint Gaussian of [w; y] and an explicit inverse."""
    joint_cov = np.block([[cov, cov @ design.T], [design @ cov, design @ cov @ design.T + noise]])
    size = mean.size
    s_ww, s_wy, s_yy = joint_cov[:size, :size], joint_cov[:size, size:], joint_cov[size:, size:]
    inverse = np.linalg.inv(s_yy)
    return mean + s_wy @ inverse @ (observed - design @ mean), s_ww - s_wy @ inverse @ s_wy.T


@pytest.fixture
def prior() -> ProMP:
    return random_prior(np.random.default_rng(7), duration=0.8)


def test_zero_noise_hit_passes_through_position_and_velocity(prior: ProMP) -> None:
    """condition_hit at zero noise passes the via-point's q and q̇ within 1e-6 and removes
    the variance there; q̇ is per second (chain rule 1/T), checked by finite differences."""
    rng = np.random.default_rng(1)
    q_hit, qd_hit = rng.normal(size=N_DOF), rng.normal(size=N_DOF) * 3.0
    hit_phase, duration = 0.62, 0.7
    stroke = prior.condition_hit(q_hit, qd_hit, hit_phase, duration)
    assert stroke.duration == duration
    t_hit = hit_phase * duration
    at_hit = stroke.trajectory(np.array([t_hit]))
    np.testing.assert_allclose(at_hit.q[0], q_hit, atol=1e-6)
    np.testing.assert_allclose(at_hit.qd[0], qd_hit, atol=1e-6)
    step = 1e-6
    around = stroke.trajectory(np.array([t_hit - step, t_hit + step])).q
    np.testing.assert_allclose((around[1] - around[0]) / (2 * step), qd_hit, atol=1e-5)
    state = stroke.distribution(np.array([t_hit]))
    assert np.abs(state.cov[0]).max() < 1e-8


def test_velocity_only_via_point(prior: ProMP) -> None:
    """A velocity-only via-point fixes q̇ at its phase and leaves q free."""
    qd = np.linspace(-2.0, 2.0, N_DOF)
    conditioned = prior.condition([ViaPoint(phase=0.3, qd=qd)])
    state = conditioned.distribution_at_phase(0.3)
    np.testing.assert_allclose(state.qd_mean[0], qd, atol=1e-6)
    assert np.abs(state.cov[0, N_DOF:, N_DOF:]).max() < 1e-8
    assert np.diag(state.cov[0, :N_DOF, :N_DOF]).min() > 1e-6


def test_position_conditioning_matches_movement_primitives(prior: ProMP) -> None:
    """Position conditioning (exact and noisy) equals movement_primitives with the same basis
    (centres linspace(0, 1), overlap 0.7, phase t / t_max) within 1e-8."""
    reference = ReferenceProMP(n_dims=N_DOF, n_weights_per_dim=N_BASIS)
    reference.from_weight_distribution(prior.weight_mean.copy(), prior.weight_cov.copy())
    rng = np.random.default_rng(2)
    target = rng.normal(size=N_DOF)
    noise = np.diag(rng.uniform(0.001, 0.01, N_DOF))
    times = np.linspace(0.0, prior.duration, 500)
    for y_cov, ours_cov in ((None, 0.0), (noise, noise)):
        theirs = reference.condition_position(target, y_cov=y_cov, t=0.45, t_max=prior.duration)
        ours = prior.condition([ViaPoint(phase=0.45 / prior.duration, q=target, q_cov=ours_cov)])
        np.testing.assert_allclose(ours.weight_mean, theirs.weight_mean, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ours.weight_cov, theirs.weight_cov, rtol=0, atol=1e-8)
        mean = ours.trajectory(times)
        np.testing.assert_allclose(mean.q, theirs.mean_trajectory(times.copy()), atol=1e-8)
        # Theirs is per unit phase: divide by the duration for rad/s.
        per_phase = theirs.mean_velocities(times.copy())
        np.testing.assert_allclose(mean.qd, per_phase / prior.duration, atol=1e-8)
        np.testing.assert_allclose(
            ours.distribution(times).cov[:, :N_DOF, :N_DOF].diagonal(axis1=1, axis2=2),
            theirs.var_trajectory(times.copy()),
            atol=1e-8,
        )


def test_multiple_via_points_match_sequential_reference(prior: ProMP) -> None:
    """One joint solve over three position via-points equals conditioning the reference
    (movement_primitives) on them one after the other, within 1e-8."""
    reference = ReferenceProMP(n_dims=N_DOF, n_weights_per_dim=N_BASIS)
    reference.from_weight_distribution(prior.weight_mean.copy(), prior.weight_cov.copy())
    rng = np.random.default_rng(3)
    phases = np.array([0.0, 0.5, 1.0])
    targets = rng.normal(size=(3, N_DOF))
    noise = 1e-3 * np.eye(N_DOF)
    theirs = reference
    for phase, target in zip(phases, targets, strict=True):
        theirs = theirs.condition_position(target, y_cov=noise, t=phase, t_max=1.0)
    ours = prior.condition(
        [ViaPoint(phase=float(z), q=y, q_cov=noise) for z, y in zip(phases, targets, strict=True)]
    )
    np.testing.assert_allclose(ours.weight_mean, theirs.weight_mean, atol=1e-8)
    np.testing.assert_allclose(ours.weight_cov, theirs.weight_cov, atol=1e-8)


def test_conditioning_matches_brute_force_joint_gaussian(prior: ProMP) -> None:
    """Position + velocity via-points with full noise covariances give the mean and
    covariance of an explicit joint Gaussian over [w; y] (dense H, matrix inverse)."""
    rng = np.random.default_rng(4)
    factor = rng.normal(size=(N_DOF, N_DOF)) * 0.05
    q_noise, qd_noise = factor @ factor.T, 0.02 * np.eye(N_DOF)
    q1, qd1, qd2 = rng.normal(size=(3, N_DOF))
    points = [
        ViaPoint(phase=0.2, q=q1, qd=qd1, q_cov=q_noise, qd_cov=qd_noise),
        ViaPoint(phase=0.9, qd=qd2, qd_cov=0.05),
    ]
    ours = prior.condition(points)
    design = dense_design(prior, [(0.2, "q"), (0.2, "qd"), (0.9, "qd")])
    noise = np.zeros((3 * N_DOF, 3 * N_DOF))
    noise[:N_DOF, :N_DOF], noise[N_DOF : 2 * N_DOF, N_DOF : 2 * N_DOF] = q_noise, qd_noise
    noise[2 * N_DOF :, 2 * N_DOF :] = 0.05 * np.eye(N_DOF)
    mean, cov = brute_force_condition(
        prior.weight_mean, prior.weight_cov, design, np.concatenate([q1, qd1, qd2]), noise
    )
    np.testing.assert_allclose(ours.weight_mean, mean, atol=1e-9)
    np.testing.assert_allclose(ours.weight_cov, cov, atol=1e-9)


def test_conditioned_covariance_matches_monte_carlo() -> None:
    """The conditioned covariance equals the residual covariance of w regressed on
    y = H w + ε over Monte-Carlo draws of the prior (linear-Gaussian: Σ_ww − Σ_wy Σ_yy⁻¹ Σ_yw)."""
    rng = np.random.default_rng(5)
    prior = random_prior(rng, n_dof=3, n_basis=6, duration=0.5)
    noise = 0.01 * np.eye(3)
    conditioned = prior.condition([ViaPoint(phase=0.4, q=np.zeros(3), qd=np.zeros(3), q_cov=noise)])
    design = dense_design(prior, [(0.4, "q"), (0.4, "qd")])
    n_draws = 200_000
    w = rng.multivariate_normal(prior.weight_mean, prior.weight_cov, size=n_draws)
    y = w @ design.T
    y[:, :3] += rng.multivariate_normal(np.zeros(3), noise, size=n_draws)
    sample_cov = np.cov(np.hstack([w, y]), rowvar=False)
    size = w.shape[1]
    s_wy, s_yy = sample_cov[:size, size:], sample_cov[size:, size:]
    residual_cov = sample_cov[:size, :size] - s_wy @ np.linalg.solve(s_yy, s_wy.T)
    scale = np.abs(prior.weight_cov).max()
    np.testing.assert_allclose(conditioned.weight_cov, residual_cov, atol=0.02 * scale)
    assert np.abs(conditioned.weight_cov - prior.weight_cov).max() > 0.1 * scale


def test_mean_velocity_is_time_derivative_of_mean_position(prior: ProMP) -> None:
    """q̇ of the mean equals central finite differences of q over time [s] (1e-6 rel.)."""
    stretched = prior.with_duration(1.7)
    step = 1e-6
    times = np.linspace(0.01, 1.69, 101)
    mean = stretched.trajectory(times)
    numeric = (stretched.trajectory(times + step).q - stretched.trajectory(times - step).q) / (
        2 * step
    )
    np.testing.assert_allclose(mean.qd, numeric, atol=1e-6 * np.abs(mean.qd).max())


def test_time_scaling_keeps_the_path_and_scales_velocity(prior: ProMP) -> None:
    """with_duration keeps q at equal phase and scales q̇ by T_old / T_new."""
    phases = np.linspace(0.0, 1.0, 11)
    slow = prior.with_duration(2.0 * prior.duration)
    fast_state, slow_state = prior.distribution_at_phase(phases), slow.distribution_at_phase(phases)
    np.testing.assert_allclose(slow_state.q_mean, fast_state.q_mean, atol=1e-14)
    np.testing.assert_allclose(slow_state.qd_mean, 0.5 * fast_state.qd_mean, atol=1e-14)
    np.testing.assert_allclose(
        slow_state.cov[:, N_DOF:, N_DOF:], 0.25 * fast_state.cov[:, N_DOF:, N_DOF:], atol=1e-14
    )


def test_state_distribution_matches_dense_formula(prior: ProMP) -> None:
    """The [q; q̇] covariance at a phase equals H Σ Hᵀ with H written out densely."""
    state = prior.distribution_at_phase(np.array([0.0, 0.33, 1.0]))
    for index, phase in enumerate((0.0, 0.33, 1.0)):
        design = dense_design(prior, [(phase, "q"), (phase, "qd")])
        np.testing.assert_allclose(
            state.cov[index], design @ prior.weight_cov @ design.T, atol=1e-12
        )
        np.testing.assert_allclose(
            np.concatenate([state.q_mean[index], state.qd_mean[index]]),
            design @ prior.weight_mean,
            atol=1e-12,
        )


def test_sampling_statistics(prior: ProMP) -> None:
    """Sampled trajectories have the ProMP's mean and [q; q̇] covariance (Monte Carlo),
    and the same seed gives the same samples."""
    times = np.array([0.1, 0.4, 0.75])
    samples = prior.sample_trajectories(times, np.random.default_rng(6), 40_000)
    again = prior.sample_trajectories(times, np.random.default_rng(6), 40_000)
    np.testing.assert_array_equal(samples.q, again.q)
    assert samples.q.shape == (40_000, 3, N_DOF)
    state = prior.distribution(times)
    for index in range(times.size):
        stacked = np.hstack([samples.q[:, index], samples.qd[:, index]])
        std = np.sqrt(np.diag(state.cov[index]))
        mean_error = stacked.mean(axis=0) - np.concatenate(
            [state.q_mean[index], state.qd_mean[index]]
        )
        assert np.all(np.abs(mean_error) < 5.0 * std / np.sqrt(40_000))
        np.testing.assert_allclose(
            np.cov(stacked, rowvar=False),
            state.cov[index],
            atol=0.05 * np.abs(state.cov[index]).max(),
        )


def test_learning_recovers_demonstration_statistics() -> None:
    """Demos drawn exactly in the basis: the ridge fit recovers each demo's weights, so the
    learned mean and covariance equal the sample statistics with the stated prior."""
    rng = np.random.default_rng(8)
    basis = RbfBasis(n_basis=8, width=0.08, margin=0.1)
    n_dof, n_demos = 3, 12
    true_weights = rng.normal(size=(n_demos, n_dof * 8))
    times, positions = [], []
    for index in range(n_demos):
        duration = rng.uniform(0.8, 1.2)
        t = np.sort(rng.uniform(0.0, duration, 150))
        t[0], t[-1] = 0.0, duration
        values = basis.evaluate(t / duration).values
        times.append(t + 3.0)  # a time offset must not matter
        positions.append(values @ true_weights[index].reshape(n_dof, 8).T)
    config = LearnConfig(ridge=1e-12, prior_variance=0.01, prior_strength=2.0)
    learned = learn_promp(times, positions, basis=basis, config=config)
    mean = true_weights.mean(axis=0)
    centred = true_weights - mean
    cov = (centred.T @ centred + 2.0 * 0.01 * np.eye(mean.size)) / (n_demos + 2.0)
    np.testing.assert_allclose(learned.weight_mean, mean, atol=1e-6)
    np.testing.assert_allclose(learned.weight_cov, cov, atol=1e-6)
    assert learned.duration == pytest.approx(np.mean([t[-1] - t[0] for t in times]))


def test_learned_weights_match_movement_primitives_regression() -> None:
    """For one demonstration the learned mean equals movement_primitives' ridge weights."""
    rng = np.random.default_rng(9)
    times = np.linspace(0.0, 1.0, 120)
    demo = np.sin(np.outer(times, rng.uniform(1.0, 4.0, N_DOF))) + rng.normal(size=N_DOF)
    reference = ReferenceProMP(n_dims=N_DOF, n_weights_per_dim=N_BASIS)
    theirs = reference.weights(times.copy(), demo, lmbda=1e-9)
    ours = learn_promp(
        [times],
        [demo],
        basis=RbfBasis.from_overlap(n_basis=N_BASIS),
        config=LearnConfig(ridge=1e-9),
    )
    np.testing.assert_allclose(ours.weight_mean, theirs, atol=1e-8)


def test_redundant_exact_via_points_use_the_pseudo_inverse(prior: ProMP) -> None:
    """Conditioning twice on the same exact via-point (singular innovation covariance)
    still passes through it and stays finite."""
    q = np.full(N_DOF, 0.25)
    once = prior.condition([ViaPoint(phase=0.5, q=q)])
    twice = once.condition([ViaPoint(phase=0.5, q=q)])
    np.testing.assert_allclose(twice.distribution_at_phase(0.5).q_mean[0], q, atol=1e-6)
    assert np.all(np.isfinite(twice.weight_cov))
    np.testing.assert_allclose(twice.weight_mean, once.weight_mean, atol=1e-6)


def test_save_load_round_trip(prior: ProMP, tmp_path: Path) -> None:
    """save then load gives the same basis, duration and weights bit for bit, under the
    given file name (no suffix added)."""
    conditioned = prior.condition([ViaPoint(phase=0.1, q=np.zeros(N_DOF))])
    path = tmp_path / "stroke.promp"
    conditioned.save(path)
    loaded = ProMP.load(path)
    assert loaded.basis == conditioned.basis
    assert loaded.duration == conditioned.duration
    np.testing.assert_array_equal(loaded.weight_mean, conditioned.weight_mean)
    np.testing.assert_array_equal(loaded.weight_cov, conditioned.weight_cov)


def test_load_rejects_missing_and_malformed_files(tmp_path: Path) -> None:
    """A missing file or one without the ProMP fields raises PrompError naming the path."""
    with pytest.raises(PrompError, match="cannot read a ProMP"):
        ProMP.load(tmp_path / "absent.npz")
    np.savez(tmp_path / "other.npz", something=np.zeros(3))
    with pytest.raises(PrompError, match=r"other\.npz"):
        ProMP.load(tmp_path / "other.npz")


def test_weights_are_read_only(prior: ProMP) -> None:
    """The weight mean and covariance cannot be modified in place."""
    with pytest.raises(ValueError, match="read-only"):
        prior.weight_mean[0] = 1.0
    conditioned = prior.condition([ViaPoint(phase=0.1, q=np.zeros(N_DOF))])
    with pytest.raises(ValueError, match="read-only"):
        conditioned.weight_cov[0, 0] = 1.0


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        (
            lambda p: p.condition_hit(np.zeros(6), np.zeros(7), 0.5, 1.0),
            PrompError,
            r"shape \(7,\)",
        ),
        (lambda p: p.condition_hit(np.zeros(7), np.zeros((7, 1)), 0.5, 1.0), PrompError, "qd"),
        (lambda p: p.condition_hit(np.zeros(7), np.zeros(7), 1.5, 1.0), ControlError, r"\[0, 1\]"),
        (lambda p: p.condition_hit(np.zeros(7), np.zeros(7), 0.5, 0.0), PrompError, "> 0 s"),
        (lambda p: p.condition_hit(np.zeros(7), np.zeros(7), 0.5, -1.0), PrompError, "> 0 s"),
        (lambda p: p.with_duration(float("nan")), PrompError, "`duration` must be a finite"),
        (lambda p: p.condition_hit([np.nan] * 7, np.zeros(7), 0.5, 1.0), PrompError, "finite"),
        (lambda p: p.condition([]), PrompError, "at least one"),
        (lambda p: p.condition([np.zeros(7)]), PrompError, "must be a ViaPoint"),
        (lambda p: ViaPoint(phase=0.5), PrompError, "needs `q`, `qd`"),
        (lambda p: ViaPoint(phase=-0.2, q=np.zeros(7)), ControlError, r"\[0, 1\]"),
        (
            lambda p: p.condition([ViaPoint(phase=0.5, q=np.zeros(7), q_cov=-1.0)]),
            PrompError,
            r"via_points\[0\].q_cov",
        ),
        (
            lambda p: p.condition([ViaPoint(phase=0.5, q=np.zeros(7), q_cov=-np.eye(7))]),
            NotPositiveDefiniteError,
            "positive semidefinite",
        ),
        (lambda p: p.trajectory(np.array([0.0, 0.9])), PrompError, r"\[0, duration=0.8\]"),
        (lambda p: p.trajectory(np.array([-0.1])), PrompError, "must lie in"),
        (lambda p: p.sample_weights(np.random.RandomState(0), 3), PrompError, "Generator"),
        (lambda p: p.sample_weights(np.random.default_rng(0), 0), PrompError, "`n_samples`"),
    ],
)
def test_bad_input_is_rejected(prior: ProMP, call, error: type, message: str) -> None:
    """Wrong shapes, phases outside [0, 1], non-positive durations, non-finite values,
    negative noise and out-of-range times raise with a message naming the problem."""
    with pytest.raises(error, match=message):
        call(prior)


def test_non_positive_definite_weight_covariance_is_rejected() -> None:
    """A weight covariance that is indefinite or asymmetric is refused at construction."""
    basis = RbfBasis.from_overlap(n_basis=4)
    indefinite = np.eye(8)
    indefinite[0, 0] = -1.0
    with pytest.raises(NotPositiveDefiniteError, match="smallest eigenvalue"):
        ProMP(basis=basis, n_dof=2, weight_mean=np.zeros(8), weight_cov=indefinite, duration=1.0)
    asymmetric = np.eye(8)
    asymmetric[0, 1] = 0.5
    with pytest.raises(NotPositiveDefiniteError, match="symmetric"):
        ProMP(basis=basis, n_dof=2, weight_mean=np.zeros(8), weight_cov=asymmetric, duration=1.0)
    with pytest.raises(PrompError, match=r"`weight_mean` must have shape \(8,\)"):
        ProMP(basis=basis, n_dof=2, weight_mean=np.zeros(7), weight_cov=np.eye(8), duration=1.0)


def test_bad_demonstrations_are_rejected() -> None:
    """Mismatched demo lists, non-increasing times and wrong position shapes raise."""
    basis = RbfBasis.from_overlap(n_basis=4)
    t = np.linspace(0.0, 1.0, 20)
    with pytest.raises(PrompError, match="as many time arrays"):
        learn_promp([t, t], [np.zeros((20, 2))], basis=basis)
    with pytest.raises(PrompError, match="strictly increasing"):
        learn_promp([t[::-1]], [np.zeros((20, 2))], basis=basis)
    with pytest.raises(PrompError, match=r"positions\[1\]"):
        learn_promp([t, t], [np.zeros((20, 2)), np.zeros((19, 2))], basis=basis)
    with pytest.raises(PrompError, match="`ridge`"):
        LearnConfig(ridge=-1.0)


def test_shipped_strokes_hit_their_points_within_the_limits() -> None:
    """Every shipped stroke puts the string-bed centre (DH forward kinematics) on its hitting
    point at the hit phase with the recorded joint and racket velocities (finite differences),
    starts and ends at rest, and stays inside the WAM's velocity limits; the file is small."""
    strokes = load_strokes()
    assert STROKES_PATH.stat().st_size < 200_000
    assert 20 <= len(strokes.q) <= 40
    dt = strokes.times[1] - strokes.times[0]
    hit = round(strokes.hit_phase * (len(strokes.times) - 1))
    pose = kinematics.racket_pose(kinematics.joint_frames(strokes.q[:, hit]))
    np.testing.assert_allclose(pose.centre, strokes.hit_points, atol=1e-6)
    np.testing.assert_allclose(strokes.hit_points[:, 0], frames.DEFAULT_X_HIT)
    np.testing.assert_allclose(strokes.q[:, hit], strokes.q_hit, atol=1e-12)
    velocity = np.gradient(strokes.q, dt, axis=1)
    # Central differences of a quintic at 100 Hz: O(dt²) error of a few mrad/s.
    np.testing.assert_allclose(velocity[:, hit], strokes.qd_hit, atol=0.05)
    step = 1e-6
    ahead = kinematics.racket_pose(kinematics.joint_frames(strokes.q_hit + step * strokes.qd_hit))
    racket_velocity = (ahead.centre - pose.centre) / step
    np.testing.assert_allclose(racket_velocity, strokes.hit_racket_velocities, atol=1e-4)
    assert np.abs(velocity[:, [0, -1]]).max() < 0.05
    assert np.all(np.abs(velocity).max(axis=(0, 1)) <= np.array(JointLimits().velocity))


def test_stroke_promp_conditioned_on_a_demo_hit_follows_that_demo() -> None:
    """The ProMP learned from the shipped strokes, conditioned on one stroke's hit state,
    passes through it exactly and stays within 0.1 rad of that stroke everywhere
    (the prior mean alone is much further away)."""
    strokes = load_strokes()
    promp = stroke_promp()
    duration = strokes.times[-1]
    index = 5
    stroke = promp.condition_hit(
        strokes.q_hit[index], strokes.qd_hit[index], strokes.hit_phase, duration
    )
    mean = stroke.trajectory(strokes.times)
    hit = round(strokes.hit_phase * (len(strokes.times) - 1))
    np.testing.assert_allclose(mean.q[hit], strokes.q_hit[index], atol=1e-6)
    np.testing.assert_allclose(mean.qd[hit], strokes.qd_hit[index], atol=1e-6)
    assert np.abs(mean.q - strokes.q[index]).max() < 0.1
    assert np.abs(promp.trajectory(strokes.times).q - strokes.q[index]).max() > 0.2


@pytest.mark.slow
def test_make_demos_reproduces_the_shipped_file(tmp_path: Path) -> None:
    """Running make_demos with the shipped seed rewrites strokes.npz bit for bit."""
    shipped = np.load(STROKES_PATH)
    fresh = make_demos.make_strokes(seed=int(shipped["seed"]))
    assert sorted(fresh) == sorted(shipped.files)
    for key in shipped.files:
        np.testing.assert_array_equal(fresh[key], shipped[key], err_msg=key)


def test_load_strokes_rejects_a_bad_file(tmp_path: Path) -> None:
    """A demonstrations file without the stroke fields raises ControlError naming it."""
    np.savez(tmp_path / "bad.npz", times=np.zeros(3))
    with pytest.raises(ControlError, match=r"bad\.npz"):
        load_strokes(tmp_path / "bad.npz")


@settings(max_examples=60, deadline=None)
@given(
    hit_phase=st.floats(0.0, 1.0),
    duration=st.floats(0.3, 3.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_hit_conditioning_passes_through_anywhere(
    hit_phase: float, duration: float, seed: int
) -> None:
    """For the shipped stroke ProMP, any hit phase (ends included), duration and hit state
    far from the demonstrations: the conditioned mean passes through q and q̇ within 1e-6."""
    rng = np.random.default_rng(seed)
    q_hit, qd_hit = rng.normal(0.0, 1.0, N_DOF), rng.normal(0.0, 3.0, N_DOF)
    stroke = SHIPPED.condition_hit(q_hit, qd_hit, hit_phase, duration)
    state = stroke.distribution_at_phase(hit_phase)
    np.testing.assert_allclose(state.q_mean[0], q_hit, atol=1e-6)
    np.testing.assert_allclose(state.qd_mean[0], qd_hit, atol=1e-6)


def test_shipped_hit_postures_in_the_mujoco_rig() -> None:
    """In the rig's MuJoCo model (an implementation independent of the DH code the IK used)
    every shipped hit posture puts the string-bed site on its hitting point within 1 µm,
    and every stroke sample lies inside the rig's joint range."""
    strokes = load_strokes()
    config = RigConfig()
    scene = Scene(config)
    for q_hit, point in zip(strokes.q_hit, strokes.hit_points, strict=True):
        scene.data.qpos[:] = q_hit
        np.testing.assert_allclose(scene.bed_pose()[:3], point, atol=1e-6)
    assert np.all(strokes.q >= np.array(config.arm.position_min))
    assert np.all(strokes.q <= np.array(config.arm.position_max))
