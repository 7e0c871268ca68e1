"""The simulated tracker's occlusion test against an independent numpy implementation, and
its observations against the rig's truth."""

from __future__ import annotations

import numpy as np

from birdie.harness.sensing import SimulatedTracker, _band_share, _Occluders
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig
from birdie.simrig.scene import Capsule


def hidden_reference(camera: np.ndarray, point: np.ndarray, capsules, marker_radius, limit):
    """The same band model with numpy vectors, capsule by capsule."""
    ray = point - camera
    depth = np.linalg.norm(ray)
    direction = ray / depth
    for capsule in capsules:
        a, b = capsule.p0 - camera, capsule.p1 - camera
        axis = b - a
        denominator = axis @ axis - (axis @ direction) ** 2
        s = (
            0.0
            if denominator <= 1e-12
            else ((axis @ direction) * (a @ direction) - a @ axis) / denominator
        )
        q = a + np.clip(s, 0.0, 1.0) * axis
        t = q @ direction
        if not 0.0 < t < depth:
            continue
        gap = np.linalg.norm(q - t * direction) / t
        if _band_share(gap, capsule.radius / t, marker_radius / depth) > limit:
            return True
    return False


def test_occlusion_agrees_with_a_numpy_reference_on_random_geometry() -> None:
    """On 3,000 random capsule sets and shuttle positions near the arm the plain-float
    occlusion test decides as the numpy reference does, and both cases occur."""
    tracker = SimulatedTracker()
    rng = np.random.default_rng(5)
    camera = tracker._cameras[0].position_world
    outcomes = []
    for _ in range(3000):
        capsules = [
            Capsule(p0, p0 + rng.normal(0.0, 0.2, 3), float(rng.uniform(0.02, 0.08)))
            for p0 in rng.uniform([0.0, -0.5, 0.8], [1.2, 0.5, 1.8], (6, 3))
        ]
        point = rng.uniform([0.2, -0.6, 0.8], [2.0, 0.6, 2.2])
        ours = tracker._hidden(0, point, _Occluders(capsules))
        reference = hidden_reference(
            camera, point, capsules, tracker._marker_radius, tracker.sensor.occluded_coverage
        )
        assert ours == reference
        outcomes.append(ours)
    assert 0 < sum(outcomes) < len(outcomes)


def test_observations_are_the_truth_within_the_detectors_noise() -> None:
    """A serve seen by the simulated tracker: one observation per synchronised frame pair,
    each within 2 mm of the shuttle's true position at its stamp (the rig's ideal cameras
    give ≈ 0.25 mm)."""
    rig = Rig(RigConfig(seed=2))
    rig.reset(clock_s=4.0)
    tracker = SimulatedTracker()
    tracker.start(rig, np.random.default_rng(0))
    errors = []
    for _ in range(400):
        rig.step_at_rest()
        for observation in tracker.observe(rig):
            state = rig.shuttle_state()
            lag = observation.stamp_ns * 1e-9 - state.time
            truth = state.position + lag * state.velocity
            position = np.array(
                [observation.position.x, observation.position.y, observation.position.z]
            )
            errors.append(np.linalg.norm(position - truth))
    assert len(errors) > 100 and max(errors) < 0.002 and np.median(errors) > 0.0


def test_each_observation_is_what_the_trackers_triangulate_best_makes_of_the_same_pixels() -> None:
    """The simulated tracker triangulates as the tracker node does: for the same candidate
    pixels, the tracker's full ``triangulate_best`` (its σ floor, DLT pre-gate, refinement and
    gates) gives the same position and covariance (within 1e-9 relative)."""
    from birdie.drivers.camera.detect import Candidate
    from birdie.drivers.camera.triangulate import triangulate_best

    rig = Rig(RigConfig(seed=3))
    rig.reset(clock_s=4.0)
    tracker = SimulatedTracker()
    tracker.start(rig, np.random.default_rng(1))
    seen = []
    original = tracker._detect

    def recording(k, position, occluders):
        pixels = original(k, position, occluders)
        seen.append((k, pixels))
        return pixels

    tracker._detect = recording
    compared = 0
    for _ in range(300):
        rig.step_at_rest()
        seen.clear()
        observations = tracker.observe(rig)
        if len(observations) != 1 or len(seen) != 2 or not all(p for _, p in seen):
            continue
        sigma = tracker.sensor.reported_sigma_px
        views = {
            tracker._models[k].camera_id: (
                tracker._models[k],
                [Candidate(p[0].u, p[0].v, 50, 1.0, 1.0, 200.0, 1.0, sigma, 0.0)],
            )
            for k, p in seen
        }
        best = triangulate_best(views, stamp_ns=observations[0].stamp_ns).observation
        ours = observations[0]
        position = np.array([ours.position.x, ours.position.y, ours.position.z])
        assert np.allclose(position, best.position, rtol=0, atol=1e-9)
        assert np.allclose(np.reshape(ours.covariance, (3, 3)), best.covariance, rtol=1e-9)
        compared += 1
    assert compared > 50
