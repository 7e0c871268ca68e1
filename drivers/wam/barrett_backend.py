"""The real Barrett WAM behind the ArmBackend seam, through birdie's libbarrett shim.

What it needs on the WAM's control PC (none of it is present in this repository's
environment, so :meth:`BarrettBackend.open` fails there with
:class:`~birdie.drivers.wam.errors.BackendUnavailable` and a message saying so):

- **libbarrett** (Barrett Technology's C++ library, GPL) and the thin shim over it that
  :mod:`birdie.drivers.wam.barrett_binding` specifies: its calls, units and threads.
- The WAM's **CAN bus**: a PEAK or ESD CAN card driven by SocketCAN or Xenomai RTDM (a
  device such as ``/dev/rtcan0`` or ``can0``) and libbarrett's configuration
  (``/etc/barrett/default.conf`` or ``~/.barrett/``) describing the 7-DOF WAM, its zero
  calibration and the safety module's limits.
- A real-time kernel (Xenomai) for libbarrett's 500 Hz execution manager, and the WAM zeroed
  and activated (Shift-Idle, Shift-Activate on the pendant).

How it maps the seam. :meth:`~BarrettBackend.open` connects and starts tracking *the
measured position*, so the arm holds where it is: homing is the driver's own
(:class:`~birdie.drivers.wam.states.DriverStateMachine`: the route of
:mod:`birdie.drivers.wam.homing`, planned and checked by the safety filter, keep-out zones
included, then streamed through :meth:`~BarrettBackend.send` like any command), never a
libbarrett ``moveTo`` that no birdie check has seen. :meth:`~BarrettBackend.read` raises
:class:`~birdie.drivers.wam.errors.BackendError` once Barrett's safety module has left
"active" (an e-stop, a velocity or torque fault), which the driver turns into a fault,
and :meth:`~BarrettBackend.send` then passes nothing on, so the reference stays where the
arm was stopped until the driver homes again after a reset.
:meth:`~BarrettBackend.send` passes position and velocity on and returns exactly those,
with an empty acceleration (the shim takes no feed-forward).
:meth:`~BarrettBackend.close` idles the WAM (gravity-compensated hold).
"""

from __future__ import annotations

import time

import numpy as np

from birdie.drivers.wam.backend import ArmBackend, ArmReading, ArmSetpoint
from birdie.drivers.wam.barrett_binding import BarrettBinding, BarrettWam, import_binding
from birdie.drivers.wam.errors import BackendError

_NO_ACCELERATION = np.zeros(0)
_NO_ACCELERATION.setflags(write=False)


class BarrettBackend(ArmBackend):
    """The real 7-DOF WAM through the libbarrett shim (see the module docstring).

    config_path: libbarrett configuration file ("" or None: libbarrett's default search).
    wait_for_shift_activate: block in :meth:`open` until the pendant activates the WAM.
    binding: the shim module; None imports it at :meth:`open` (tests pass
        :class:`~birdie.drivers.wam.fake_barrett.FakeBarrett`).
    """

    def __init__(
        self,
        config_path: str | None = None,
        *,
        wait_for_shift_activate: bool = True,
        binding: BarrettBinding | None = None,
    ) -> None:
        self.config_path = config_path or ""
        self.wait_for_shift_activate = wait_for_shift_activate
        self._binding = binding
        self._wam: BarrettWam | None = None

    def open(self) -> None:
        """Connect, wait for the WAM, hold the measured position; BackendError on failure."""
        binding = self._binding if self._binding is not None else import_binding()
        try:
            wam = binding.connect(self.config_path, self.wait_for_shift_activate)
            mode = wam.safety_mode()
            if mode != "active":
                raise BackendError(
                    f"the WAM's safety module is {mode!r}, not 'active': activate the arm "
                    "(Shift-Idle, Shift-Activate on the pendant) before starting the driver"
                )
            start = _joints(wam.joint_positions(), "joint positions")
            wam.start_tracking(start.tolist())
        except (AttributeError, RuntimeError, OSError, TypeError) as err:
            raise BackendError(f"libbarrett could not bring up the 7-DOF WAM: {err}") from err
        self._wam = wam

    def close(self) -> None:
        """Idle the WAM (gravity-compensated hold); safe to call more than once."""
        wam, self._wam = self._wam, None
        if wam is not None:
            wam.idle()

    def _require_wam(self) -> BarrettWam:
        if self._wam is None:
            raise BackendError("BarrettBackend is not open; call open() first")
        return self._wam

    def _require_active(self) -> BarrettWam:
        wam = self._require_wam()
        mode = wam.safety_mode()
        if mode != "active":
            raise BackendError(
                f"the WAM's safety module went {mode!r}: the arm no longer follows the "
                "reference (e-stop, or a velocity or torque fault); reset it at the pendant"
            )
        return wam

    def read(self) -> ArmReading:
        """Joint positions, velocities and torques, stamped with the host's monotonic clock;
        BackendError when the safety module is not active."""
        wam = self._require_active()
        return ArmReading(
            q=_joints(wam.joint_positions(), "joint positions"),
            qd=_joints(wam.joint_velocities(), "joint velocities"),
            tau=_joints(wam.joint_torques(), "joint torques"),
            stamp_ns=time.monotonic_ns(),
        )

    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Pass position and velocity to the WAM's reference; return exactly what was passed
        (the acceleration is empty: the shim takes no feed-forward). BackendError, nothing
        passed on, when the safety module is not active."""
        wam = self._require_active()
        position = _joints(setpoint.position, "setpoint position")
        velocity = _joints(setpoint.velocity, "setpoint velocity")
        wam.set_reference(position.tolist(), velocity.tolist())
        return ArmSetpoint(position, velocity, _NO_ACCELERATION)


def _joints(values: object, name: str) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.shape != (ArmBackend.n_joints,) or not np.all(np.isfinite(array)):
        raise BackendError(f"{name} must be 7 finite numbers, got {values!r}")
    return array
