"""Random Fourier features over a subset of the context's dimensions (``dims``)."""

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from birdie.learning.errors import InvalidParameterError
from birdie.learning.features import RandomFourierFeatures


def _contexts(n=100, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal([0.7, 0.0, 1.5, -6.0, 0.3, -2.0], [1e-3, 0.3, 0.3, 0.5, 0.4, 0.3], (n, 6))


def test_features_over_dims_ignore_the_other_dimensions_and_match_a_map_of_those_only():
    """With dims=(1, 2): φ(s) does not change when the other dimensions do, equals the map
    drawn by the same generator from the contexts' columns 1 and 2 alone, and its bandwidth
    is the mean pairwise distance of those normalised columns (scipy's pdist)."""
    contexts = _contexts()
    features = RandomFourierFeatures.from_contexts(
        contexts, 50, np.random.default_rng(3), dims=(1, 2)
    )
    sub = RandomFourierFeatures.from_contexts(contexts[:, 1:3], 50, np.random.default_rng(3))
    assert features.input_dim == 6
    moved = contexts.copy()
    moved[:, [0, 3, 4, 5]] += np.random.default_rng(4).normal(0.0, 1.0, (len(contexts), 4))
    np.testing.assert_array_equal(features(moved), features(contexts))
    np.testing.assert_allclose(features(contexts), sub(contexts[:, 1:3]), atol=1e-12)
    normalised = (contexts[:, 1:3] - contexts[:, 1:3].mean(axis=0)) / contexts[:, 1:3].std(axis=0)
    assert features.bandwidth == pytest.approx(pdist(normalised).mean(), rel=1e-10)


def test_features_over_all_dims_are_the_default_map():
    """dims=(0, …, 5) draws the same map as no dims (same weights, phases, bandwidth)."""
    contexts = _contexts()
    every = RandomFourierFeatures.from_contexts(
        contexts, 20, np.random.default_rng(5), dims=tuple(range(6))
    )
    default = RandomFourierFeatures.from_contexts(contexts, 20, np.random.default_rng(5))
    np.testing.assert_array_equal(every.weights, default.weights)
    np.testing.assert_array_equal(every.phases, default.phases)
    assert every.bandwidth == default.bandwidth


@pytest.mark.parametrize("dims", [(), (1, 1), (6,), (-1,), (1.0,)])
def test_features_refuse_dims_that_are_not_distinct_indices(dims):
    """Empty, repeated, out-of-range, negative or non-integer dims raise InvalidParameterError."""
    with pytest.raises(InvalidParameterError, match="dims"):
        RandomFourierFeatures.from_contexts(_contexts(), 5, np.random.default_rng(0), dims=dims)
