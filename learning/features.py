"""Random Fourier features φ(s) = sqrt(2/D) cos(W s_n + b) over a normalized context.

s_n = (s − offset) / scale. The rows of W are drawn from N(0, I / ν²) and the phases b
from U[0, 2π), so φ(s)ᵀφ(s') approximates the Gaussian kernel exp(−|s_n − s_n'|² / (2ν²)).
The bandwidth ν follows Rajeswaran et al., "Towards Generalization and Simplicity in
Continuous Control" (NeurIPS 2017), which the paper cites: the *average* pairwise distance
between (normalized) context vectors collected beforehand. An optional constant feature 1
lets the linear policy on top hold an offset. The layout matches the ``birdie.FeatureMap``
protobuf message.
"""

from __future__ import annotations

import math

import numpy as np

from birdie.learning.errors import InvalidParameterError, ShapeError


def average_pairwise_distance(points: np.ndarray) -> float:
    """Mean Euclidean distance over all pairs i < j of points (n, k), n ≥ 2."""
    values = np.asarray(points, dtype=float)
    if values.ndim != 2 or values.shape[0] < 2:
        raise ShapeError(
            f"need at least 2 points (n, k) for pairwise distances, got {values.shape}"
        )
    squared = np.sum(values * values, axis=1)
    gram = squared[:, None] + squared[None, :] - 2.0 * values @ values.T
    upper = np.triu_indices(values.shape[0], k=1)
    return float(np.sqrt(np.maximum(gram[upper], 0.0)).mean())


#: Relative spread below which a context dimension counts as constant.
_CONSTANT_SPREAD = 1e-9


class RandomFourierFeatures:
    """A fixed random Fourier feature map from contexts (input_dim,) to features (feature_dim,).

    weights: (n_features, input_dim) W, already divided by the bandwidth.
    phases: (n_features,) b [rad]. offset, scale: (input_dim,) context normalization
    (scale > 0). bandwidth: ν it was drawn with (recorded for provenance).
    append_bias: add a constant feature 1 after the cosines.
    """

    def __init__(
        self,
        *,
        weights: np.ndarray,
        phases: np.ndarray,
        offset: np.ndarray,
        scale: np.ndarray,
        bandwidth: float,
        append_bias: bool = True,
    ) -> None:
        self.weights = np.array(weights, dtype=float)
        if self.weights.ndim != 2 or 0 in self.weights.shape:
            raise ShapeError(f"weights must be (n_features, input_dim), got {self.weights.shape}")
        n_features, input_dim = self.weights.shape
        self.phases = _vector(phases, n_features, "phases")
        self.offset = _vector(offset, input_dim, "offset")
        self.scale = _vector(scale, input_dim, "scale")
        if np.any(self.scale <= 0.0):
            raise InvalidParameterError(f"`scale` entries must be > 0, got {self.scale}")
        if not (math.isfinite(bandwidth) and bandwidth > 0.0):
            raise InvalidParameterError(f"`bandwidth` must be finite and > 0, got {bandwidth!r}")
        self.bandwidth = float(bandwidth)
        self.append_bias = bool(append_bias)
        for array in (self.weights, self.phases, self.offset, self.scale):
            array.flags.writeable = False

    @classmethod
    def from_contexts(
        cls,
        contexts: np.ndarray,
        n_features: int,
        rng: np.random.Generator,
        *,
        append_bias: bool = True,
        bandwidth: float | None = None,
        dims: tuple[int, ...] | None = None,
    ) -> RandomFourierFeatures:
        """Draw a feature map for contexts like these, (n, input_dim), n ≥ 2.

        The normalization is the contexts' mean and standard deviation (1 where constant);
        the bandwidth, unless given, is their average pairwise distance after normalization.
        dims: the context dimensions the features depend on (distinct indices; None: all).
        The others get zero columns in W, so the map keeps its input_dim but ignores them
        (e.g. contexts that fill a low-dimensional surface, parametrized by a few of them);
        the bandwidth is then measured over these dimensions only.
        """
        values = np.asarray(contexts, dtype=float)
        if values.ndim != 2 or values.shape[0] < 2 or not np.isfinite(values).all():
            raise ShapeError(
                f"contexts must be finite (n ≥ 2, input_dim), got shape {values.shape}"
            )
        if (
            isinstance(n_features, bool)
            or not isinstance(n_features, int | np.integer)
            or n_features < 1
        ):
            raise InvalidParameterError(f"`n_features` must be an integer ≥ 1, got {n_features!r}")
        input_dim = values.shape[1]
        used = list(range(input_dim)) if dims is None else list(dims)
        if (
            not used
            or len(set(used)) != len(used)
            or not all(isinstance(d, int | np.integer) and 0 <= d < input_dim for d in used)
        ):
            raise InvalidParameterError(
                f"`dims` must be distinct indices in [0, {input_dim}), got {dims!r}"
            )
        offset = values.mean(axis=0)
        spread = values.std(axis=0)
        # A dimension that does not vary (e.g. x = x_hit of every plane crossing) has a
        # round-off spread (~1e-15); dividing by it would turn a 1e-12 change into a random
        # feature, so it gets scale 1 instead.
        constant = spread <= _CONSTANT_SPREAD * np.maximum(1.0, np.abs(offset))
        scale = np.where(constant, 1.0, spread)
        if bandwidth is None:
            bandwidth = average_pairwise_distance(((values - offset) / scale)[:, used])
            if bandwidth <= 0.0:
                raise InvalidParameterError(
                    "contexts are all identical; give `bandwidth` explicitly"
                )
        weights = np.zeros((n_features, input_dim))
        weights[:, used] = rng.standard_normal((n_features, len(used))) / bandwidth
        return cls(
            weights=weights,
            phases=rng.uniform(0.0, 2.0 * math.pi, n_features),
            offset=offset,
            scale=scale,
            bandwidth=bandwidth,
            append_bias=append_bias,
        )

    @property
    def input_dim(self) -> int:
        """Dimension of a context s."""
        return self.weights.shape[1]

    @property
    def n_features(self) -> int:
        """Number D of cosine features."""
        return self.weights.shape[0]

    @property
    def feature_dim(self) -> int:
        """Length of φ(s): D, plus 1 with the bias feature."""
        return self.n_features + int(self.append_bias)

    def __call__(self, contexts: np.ndarray) -> np.ndarray:
        """φ(s) for contexts (n, input_dim) → (n, feature_dim), or (input_dim,) → (feature_dim,)."""
        values = np.asarray(contexts, dtype=float)
        single = values.ndim == 1
        batch = values[None, :] if single else values
        if batch.ndim != 2 or batch.shape[1] != self.input_dim:
            raise ShapeError(
                f"contexts must have shape (n, {self.input_dim}) or ({self.input_dim},), got {values.shape}"
            )
        normalized = (batch - self.offset) / self.scale
        phi = math.sqrt(2.0 / self.n_features) * np.cos(normalized @ self.weights.T + self.phases)
        if self.append_bias:
            phi = np.hstack([phi, np.ones((phi.shape[0], 1))])
        return phi[0] if single else phi

    def __repr__(self) -> str:
        return (
            f"RandomFourierFeatures(input_dim={self.input_dim}, n_features={self.n_features}, "
            f"bandwidth={self.bandwidth:.4g}, append_bias={self.append_bias})"
        )


def _vector(values: np.ndarray, length: int, name: str) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.shape != (length,) or not np.isfinite(array).all():
        raise ShapeError(
            f"`{name}` must be a finite vector of shape ({length},), got {array.shape}"
        )
    return array
