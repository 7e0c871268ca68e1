"""How far a joint can travel while it brakes: a closed-form bound, cheaper than planning.

The safety filter ends every plan with a brake (Ruckig's velocity interface to v = 0, a = 0,
each joint on its own: no synchronisation) and accepts a plan only if that brake stays in
the joint's range. Planning the brake costs a Ruckig calculation per command; when the
target is far enough from the range's ends, this bound proves the same thing for the price
of a few multiplications, and the filter plans the brake only once it is needed.

The bound, per joint, from velocity v and acceleration a (|a| <= A, jerk limit J):

- the speed never exceeds ``v_peak = |v| + a² / (2 J)``: an acceleration that still pushes
  the speed up is brought to zero at full jerk, adding at most a²/(2J), and from then on the
  speed falls;
- the time-optimal stop takes no longer than the feasible (not optimal) profile "jerk a to
  0, then a trapezoid (or triangle) of deceleration from v_peak": ``T <= |a|/J + v_peak/A +
  A/J`` (the triangle's 2·sqrt(v_peak/J) is below v_peak/A + A/J);
- so no point of the brake is farther than ``v_peak · T`` from where it starts.

The bound is loose (about twice the true reach at speed) but never below it; the tests
check it against Ruckig's own brakes.
"""

from __future__ import annotations

from collections.abc import Sequence


def brake_reach(
    velocity: Sequence[float],
    acceleration: Sequence[float],
    max_acceleration: Sequence[float],
    max_jerk: Sequence[float],
) -> list[float]:
    """Per-joint upper bound [rad] on |q(t) − q(0)| over a time-optimal jerk-limited stop.

    velocity [rad/s], acceleration [rad/s²]: the state the brake starts from, (n,) each,
    with |acceleration| <= max_acceleration. max_acceleration [rad/s²], max_jerk [rad/s³]:
    the limits the brake keeps, (n,) each, > 0.
    """
    reach = []
    for v, a, limit_a, limit_j in zip(
        velocity, acceleration, max_acceleration, max_jerk, strict=True
    ):
        a = abs(a)
        peak = abs(v) + a * a / (2.0 * limit_j)
        reach.append(peak * (a / limit_j + peak / limit_a + limit_a / limit_j))
    return reach
