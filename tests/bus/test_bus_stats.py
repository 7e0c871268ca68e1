"""The percentile summary against numpy's percentiles, on finite, non-finite and empty samples."""

from __future__ import annotations

import math

import numpy as np

from birdie.bus.stats import percentile_summary


def test_summary_is_numpys_percentiles_of_the_finite_values() -> None:
    """p50/p99/max/n of a sample with NaN and inf are numpy's of its finite part."""
    rng = np.random.default_rng(5)
    finite = rng.lognormal(size=501)
    sample = [*finite, math.nan, math.inf, -math.inf]
    got = percentile_summary(sample, maximum=True)
    p50, p99 = np.percentile(finite, [50, 99])
    assert got == {"p50": p50, "p99": p99, "max": finite.max(), "n": 501}
    assert got["p50"] < got["p99"] < got["max"]


def test_keys_rounding_and_the_empty_sample() -> None:
    """unit, prefix, digits, count and empty shape the keys and values."""
    values = np.array([1.23456, 2.34567, 3.45678])
    got = percentile_summary(values, (50, 95), unit="us", prefix="cpu_", digits=2, count=False)
    assert got == {
        "cpu_p50_us": round(float(np.percentile(values, 50)), 2),
        "cpu_p95_us": round(float(np.percentile(values, 95)), 2),
    }
    assert percentile_summary([], (50, 99.9)) == {"p50": None, "p99.9": None, "n": 0}
    assert percentile_summary([math.nan], unit="ms", maximum=True, empty=0.0) == {
        "p50_ms": 0.0,
        "p99_ms": 0.0,
        "max_ms": 0.0,
        "n": 0,
    }
