"""Adam (Kingma & Ba, 2015) for gradient *ascent* on a parameter vector."""

from __future__ import annotations

import numpy as np

from birdie.learning.algorithms.base import check_positive
from birdie.learning.errors import InvalidParameterError


class Adam:
    """Adam state for one parameter vector of length n.

    learning_rate: step size α [parameter units]. beta1, beta2: moment decays in [0, 1).
    """

    def __init__(
        self, n: int, *, learning_rate: float, beta1: float = 0.9, beta2: float = 0.999
    ) -> None:
        self.learning_rate = check_positive(learning_rate, "learning_rate")
        for name, beta in (("beta1", beta1), ("beta2", beta2)):
            if not 0.0 <= beta < 1.0:
                raise InvalidParameterError(f"`{name}` must be in [0, 1), got {beta}")
        self.beta1 = beta1
        self.beta2 = beta2
        self.first = np.zeros(n)
        self.second = np.zeros(n)
        self.steps = 0

    def step(self, gradient: np.ndarray) -> np.ndarray:
        """The ascent step for `gradient` (n,), updating the moments."""
        self.steps += 1
        self.first = self.beta1 * self.first + (1.0 - self.beta1) * gradient
        self.second = self.beta2 * self.second + (1.0 - self.beta2) * gradient * gradient
        first = self.first / (1.0 - self.beta1**self.steps)
        second = self.second / (1.0 - self.beta2**self.steps)
        return self.learning_rate * first / (np.sqrt(second) + 1e-12)
