"""The rig's truth as a context: the exact plane crossing, for diagnostics and the IK baseline.

Never the context of a learned policy (that is the estimator's prediction,
:mod:`birdie.harness.episode`): :func:`truth_intercept` serves the inverse-kinematics
baseline maker (:mod:`birdie.harness.make_ik_policy`), which fits on truth, and the
per-context ceiling diagnostic, which asks what is returnable at all.
"""

from __future__ import annotations

import numpy as np

from birdie.control.prediction import InterceptView
from birdie.simrig.rig import Rig
from birdie.simrig.shuttle import flight_step

_NS = 1_000_000_000


def truth_intercept(rig: Rig, x_hit: float) -> InterceptView | None:
    """The exact plane crossing of the rig's shuttle from its state now (None if it will not
    reach x = x_hit before the floor)."""
    state = rig.shuttle_state()
    s = (*state.position.tolist(), *state.velocity.tolist())
    if s[0] <= x_hit or s[3] >= 0.0:
        return None
    config = rig.config
    serve = rig.serve_result().serve
    length = config.shuttle.aero_length if serve.aero_length is None else serve.aero_length
    h, g, k = config.control_period, config.gravity, 1.0 / length
    t = 0.0
    while True:
        nxt = flight_step(s, h, g, k)
        if nxt[2] <= 0.0 or nxt[3] >= 0.0:
            return None
        if nxt[0] <= x_hit:
            f = (s[0] - x_hit) / (s[0] - nxt[0])
            crossing = np.array(s) + f * (np.array(nxt) - np.array(s))
            t += f * h
            break
        s, t = nxt, t + h
    now_ns = round(state.time * _NS)
    return InterceptView(
        track_id=rig.serve_result().index,
        valid=True,
        stamp_ns=now_ns,
        hit_stamp_ns=now_ns + round(t * _NS),
        position=crossing[:3],
        velocity=crossing[3:],
        covariance=np.zeros((6, 6)),
    )
