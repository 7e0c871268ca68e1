"""Receding-horizon tracking of a joint reference with Ruckig, within the joint limits.

Each cycle Ruckig plans from the last output to the reference's state a horizon ahead
(position, velocity and acceleration), arriving exactly then, and the plan's first cycle is
the output. Targeting the reference one cycle ahead (``Smoother.step``) asks Ruckig to match
all three within one cycle, which the jerk limit rarely allows on a fast stroke: the output
then falls behind. Ruckig raising on a state it produced itself (seen near the velocity
limit) is caught and that cycle brakes through the velocity interface instead.
"""

from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Ruckig, RuckigError

from birdie.control.smoothing import MotionState
from birdie.drivers.wam.limits import N_JOINTS, JointLimits


class HorizonFollower:
    """Receding-horizon Ruckig tracking of a reference within ``limits``, one ``dt`` [s]
    cycle at a time (see the module docstring)."""

    def __init__(self, limits: JointLimits, dt: float) -> None:
        self._otg = Ruckig(N_JOINTS, dt)
        self._input = InputParameter(N_JOINTS)
        self._output = OutputParameter(N_JOINTS)
        self._input.max_velocity = list(limits.velocity)
        self._input.max_acceleration = list(limits.acceleration)
        self._input.max_jerk = list(limits.jerk)
        self._brake = InputParameter(N_JOINTS)
        self._brake.max_velocity = list(limits.velocity)
        self._brake.max_acceleration = list(limits.acceleration)
        self._brake.max_jerk = list(limits.jerk)
        self._brake.control_interface = ControlInterface.Velocity
        self._brake.target_velocity = [0.0] * N_JOINTS
        self._brake.target_acceleration = [0.0] * N_JOINTS
        self.fallbacks = 0

    def reset(self, state: MotionState) -> None:
        """Continue from ``state``."""
        self._input.current_position = state.position.tolist()
        self._input.current_velocity = state.velocity.tolist()
        self._input.current_acceleration = state.acceleration.tolist()

    def step(
        self, target: tuple[np.ndarray, np.ndarray, np.ndarray], horizon: float
    ) -> MotionState:
        """One cycle towards ``target`` (position, velocity, acceleration) due in ``horizon`` [s].

        Ruckig raising on a state it produced itself is caught: the cycle brakes instead.
        """
        inp = self._input
        inp.target_position = target[0].tolist()
        inp.target_velocity = target[1].tolist()
        inp.target_acceleration = target[2].tolist()
        inp.minimum_duration = horizon
        try:
            self._otg.update(inp, self._output)
        except RuckigError:
            self.fallbacks += 1
            brake = self._brake
            brake.current_position = inp.current_position
            brake.current_velocity = inp.current_velocity
            brake.current_acceleration = inp.current_acceleration
            self._otg.update(brake, self._output)
        self._output.pass_to_input(inp)
        out = self._output
        return MotionState(
            np.array(out.new_position), np.array(out.new_velocity), np.array(out.new_acceleration)
        )
