"""The default hitting policy shipped with birdie, and the stroke ProMP it was made for.

Both files sit in ``control/demos`` (package data) and are written by
``python -m birdie.harness.make_ik_policy`` (see that module for how and the figures).
"""

from __future__ import annotations

from birdie.control.policy import DEFAULT_POLICY_PATH, HitPolicy
from birdie.control.promp import ProMP

#: The stroke ProMP the default policy's θ is a via-point of.
DEFAULT_STROKE_PATH = DEFAULT_POLICY_PATH.with_name("default_stroke.npz")


def default_policy(*, mode: str = "evaluation", seed: int = 0) -> HitPolicy:
    """The shipped policy, in evaluation (mean) or learning (seeded samples) mode."""
    return HitPolicy.load(DEFAULT_POLICY_PATH, mode=mode, seed=seed)


def default_stroke() -> ProMP:
    """The shipped stroke ProMP (1.4 s, hit at phase 0.5: `StrokeConfig`'s defaults)."""
    return ProMP.load(DEFAULT_STROKE_PATH)
