"""The learner node's parameters: one table, validated.

``start`` (the policy file learning starts from: the controller's ``policy``; required),
``checkpoint`` (the learner's state file; "" = none), ``algorithm`` (a name of
:data:`birdie.learning.algorithms.LEARNERS`), ``gamma`` (risk factor γ), ``batch``
(episodes per update, the controller's ``learn_batch``), ``seed``, ``options`` (the
algorithm's own settings, e.g. ``{kl_bound = 0.01}``), ``history`` (episodes asked for from
the controller's cache on start), ``status_hz``. What they do is described in
:mod:`birdie.learning.learner_node`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from birdie.bus.params import build_config
from birdie.learning.algorithms import LEARNERS
from birdie.learning.errors import LearningError


class LearnerConfigError(LearningError):
    """The learner node was given invalid parameters."""


@dataclass(frozen=True, kw_only=True)
class LearnerConfig:
    """Learner node settings (see the module docstring for each parameter)."""

    start: str = ""
    checkpoint: str = ""
    algorithm: str = "npg"
    gamma: float = 0.0
    batch: int = 10
    seed: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)
    history: int = 1024
    status_hz: float = 2.0

    def __post_init__(self) -> None:
        if not isinstance(self.start, str) or not self.start:
            raise LearnerConfigError(
                "`start` is required: the policy file (.json, .npz or .pb) learning starts "
                "from, the same file as the controller's `policy`"
            )
        if not isinstance(self.checkpoint, str):
            raise LearnerConfigError(
                f"`checkpoint` must be a file path or '' (none), got {self.checkpoint!r}"
            )
        if self.algorithm not in LEARNERS:
            raise LearnerConfigError(
                f"`algorithm` must be one of {sorted(LEARNERS)}, got {self.algorithm!r}"
            )
        if isinstance(self.gamma, bool) or not (
            isinstance(self.gamma, int | float) and math.isfinite(self.gamma)
        ):
            raise LearnerConfigError(f"`gamma` must be a finite number, got {self.gamma!r}")
        for name, low in (("batch", 1), ("seed", 0), ("history", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise LearnerConfigError(f"`{name}` must be an integer >= {low}, got {value!r}")
        if not isinstance(self.options, Mapping):
            raise LearnerConfigError(
                f"`options` must be a table of the algorithm's settings, got {self.options!r}"
            )
        if not (isinstance(self.status_hz, int | float) and self.status_hz > 0):
            raise LearnerConfigError(f"`status_hz` must be > 0 Hz, got {self.status_hz!r}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> LearnerConfig:
        """Settings from one parameter table; unknown names are refused, naming the known."""
        return build_config(cls, params, error=LearnerConfigError, what="learner")
