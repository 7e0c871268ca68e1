"""The detector's sensor model: the shipped defaults against a fresh measurement on rendered
frames, the occlusion threshold's step fit, and the model's validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from birdie.harness.errors import HarnessError
from birdie.harness.sensor_fit import measure_sensor_model, step_threshold
from birdie.harness.sensor_model import SensorModel

#: The fresh measurement: 2 serves of a seed other than the defaults' 123, whose flights
#: pass behind the arm (asserted below, so the occlusion limit is measured, not assumed).
_SEED, _SERVES = 4, 2
_SIGMA_TOLERANCE = 0.30
_PROBABILITY_TOLERANCE = 0.03
_COVERAGE_TOLERANCE = 0.05


@pytest.mark.timeout(120)
def test_shipped_defaults_agree_with_a_fresh_measurement() -> None:
    """On 2 serves of seed 4 the fitted σ, reported σ and each camera's per-axis σ are
    within 30 % of the shipped SensorModel(), the detection probability within 0.03 and the
    occlusion limit within 0.05; the centroid bias is under a quarter of σ. The fit saw
    over 1000 frames, partly hidden markers, and frames beyond the limit."""
    fit = measure_sensor_model(serves=_SERVES, seed=_SEED)
    shipped = SensorModel()
    assert fit.frames_considered > 1000
    assert fit.frames_occluded >= 10
    assert fit.frames_in_view > fit.frames_considered
    assert fit.detections <= fit.frames_considered
    measured = fit.model
    assert measured.pixel_sigma_px == pytest.approx(shipped.pixel_sigma_px, rel=_SIGMA_TOLERANCE)
    assert measured.reported_sigma_px == pytest.approx(
        shipped.reported_sigma_px, rel=_SIGMA_TOLERANCE
    )
    assert abs(measured.detection_probability - shipped.detection_probability) <= (
        _PROBABILITY_TOLERANCE
    )
    assert abs(measured.occluded_coverage - shipped.occluded_coverage) <= _COVERAGE_TOLERANCE
    assert [camera.camera_id for camera in fit.cameras] == ["0", "1"]
    for camera in fit.cameras:
        assert camera.detections > 500
        for sigma in camera.robust_sigma_px:
            assert sigma == pytest.approx(shipped.pixel_sigma_px, rel=_SIGMA_TOLERANCE)
        for bias in camera.bias_px:
            assert abs(bias) < 0.25 * shipped.pixel_sigma_px
    assert sum(b.frames for b in fit.coverage_bins) == fit.frames_in_view


@settings(max_examples=100, deadline=None)
@given(
    coverage=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=60, unique=True),
    limit=st.floats(0.0, 1.0),
)
def test_step_threshold_separates_a_clean_step(coverage: list[float], limit: float) -> None:
    """When frames succeed exactly up to a coverage, the fitted threshold lies between the
    highest success and the lowest failure; with no failure above the lowest coverage it is
    None (not measured)."""
    values = np.array(coverage)
    ok = values <= limit
    fitted = step_threshold(values, ok)
    if not np.any(~ok & (values > values.min())):
        assert fitted is None
        return
    assert fitted is not None
    assert np.all(values[ok] <= fitted)
    assert np.all(values[~ok] > fitted)


def test_step_threshold_ignores_a_stray_miss_below_the_step() -> None:
    """One miss among 20 unhidden frames does not move the threshold off the step at 0.3:
    it lands midway between the highest success (0.25) and the lowest failure (0.35)."""
    coverage = np.array([0.0] * 20 + [0.1, 0.2, 0.25, 0.35, 0.5, 0.9])
    ok = np.array([True] * 19 + [False] + [True] * 3 + [False] * 3)
    assert step_threshold(coverage, ok) == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("pixel_sigma_px", -0.01),
        ("pixel_sigma_px", math.nan),
        ("pixel_sigma_px", math.inf),
        ("reported_sigma_px", 0.0),
        ("reported_sigma_px", -1.0),
        ("reported_sigma_px", math.nan),
        ("detection_probability", -0.1),
        ("detection_probability", 1.1),
        ("detection_probability", math.nan),
        ("occluded_coverage", -0.1),
        ("occluded_coverage", 1.5),
        ("occluded_coverage", math.inf),
    ],
)
def test_sensor_model_rejects_a_bad_value_naming_the_field(field: str, value: float) -> None:
    """A negative, non-finite or out-of-range figure raises HarnessError naming its field."""
    with pytest.raises(HarnessError, match=f"`{field}`"):
        SensorModel(**{field: value})


def test_sensor_model_accepts_the_ends_of_its_ranges() -> None:
    """σ = 0 and probabilities or coverages of exactly 0 and 1 are valid."""
    SensorModel(pixel_sigma_px=0.0, detection_probability=0.0, occluded_coverage=1.0)
    SensorModel(detection_probability=1.0, occluded_coverage=0.0)


@pytest.mark.parametrize(("serves", "seed", "field"), [(0, 1, "serves"), (1, -1, "seed")])
def test_measurement_rejects_bad_arguments(serves: int, seed: int, field: str) -> None:
    """Fewer than one serve or a negative seed raises HarnessError naming the argument."""
    with pytest.raises(HarnessError, match=f"`{field}`"):
        measure_sensor_model(serves=serves, seed=seed)
