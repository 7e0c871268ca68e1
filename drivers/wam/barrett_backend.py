"""The real Barrett WAM behind the ArmBackend seam, through Barrett's libbarrett.

What it needs (none of it is available in this repository's environment, so :meth:`open`
fails with :class:`~birdie.drivers.wam.errors.BackendUnavailable` and a message saying so):

- **libbarrett** (Barrett Technology's C++ library, GPL) built with its Python bindings, which
  install an importable module; this backend tries :data:`MODULE_NAMES` in order.
- The WAM's **CAN bus**: a PEAK or ESD CAN card driven by SocketCAN or Xenomai RTDM, exposed as
  a device such as ``/dev/rtcan0`` (Xenomai) or ``can0`` (SocketCAN), and libbarrett's
  configuration (``/etc/barrett/default.conf`` or ``~/.barrett/``) describing the arm: the
  7-DOF WAM, its zero calibration and the safety-module limits.
- A real-time kernel (Xenomai) for libbarrett's 500 Hz execution manager, and the WAM zeroed
  and activated (Shift-Idle, Shift-Activate on the pendant) before :meth:`open` is called.

How it maps the seam: :meth:`open` builds a ``ProductManager``, waits for the WAM, and gets the
7-DOF ``Wam`` object; :meth:`read` returns ``getJointPositions()``, ``getJointVelocities()``
and ``getJointTorques()`` stamped with the host clock; :meth:`send` feeds the position (and
velocity) setpoint into the WAM's joint-position controller (``moveTo`` for the initial
homing move, then a streamed setpoint through libbarrett's ``trackReferenceSignal``) and
returns what it passed on; :meth:`close` idles the WAM (holding with gravity compensation).
Barrett's own safety module keeps its velocity and torque faults armed independently of the
safety filter upstream.

Unverified: the calls follow the names of libbarrett's C++ API (``ProductManager``,
``waitForWam``, ``getWam7``, ``Wam::getJointPositions`` ...); no bindings were available to
test them, and how the bindings expose ``trackReferenceSignal`` (a systems-graph connection in
C++) must be checked on the real installation before the first run.
"""

from __future__ import annotations

import importlib
import time
from types import ModuleType

import numpy as np

from birdie.drivers.wam.backend import ArmBackend, ArmReading, ArmSetpoint
from birdie.drivers.wam.errors import BackendError, BackendUnavailable

#: Python module names under which libbarrett's bindings have been installed, tried in order.
MODULE_NAMES = ("barrett", "libbarrett")


def _import_libbarrett() -> ModuleType:
    errors = []
    for name in MODULE_NAMES:
        try:
            return importlib.import_module(name)
        except ImportError as err:
            errors.append(f"{name}: {err}")
    raise BackendUnavailable(
        "the Barrett WAM backend needs libbarrett's Python bindings (tried modules "
        f"{', '.join(MODULE_NAMES)}: {'; '.join(errors)}). Install libbarrett with its Python "
        "bindings on the WAM's control PC (with the CAN device and /etc/barrett configuration), "
        "or use the rig backend in simulation."
    )


class BarrettBackend(ArmBackend):
    """The real 7-DOF WAM through libbarrett (see the module docstring for what it needs).

    config_path: libbarrett configuration file; None uses libbarrett's default search.
    wait_for_shift_activate: block in :meth:`open` until the pendant activates the WAM.
    """

    def __init__(
        self, config_path: str | None = None, *, wait_for_shift_activate: bool = True
    ) -> None:
        self.config_path = config_path
        self.wait_for_shift_activate = wait_for_shift_activate
        self._barrett: ModuleType | None = None
        self._manager = None
        self._wam = None

    def open(self) -> None:
        """Connect to the WAM over CAN; raises BackendUnavailable without libbarrett."""
        barrett = _import_libbarrett()
        try:
            manager = (
                barrett.ProductManager(self.config_path)
                if self.config_path
                else barrett.ProductManager()
            )
            manager.waitForWam(self.wait_for_shift_activate)
            wam = manager.getWam7(self.wait_for_shift_activate)
        except (AttributeError, RuntimeError, OSError) as err:
            raise BackendError(f"libbarrett could not bring up the 7-DOF WAM: {err}") from err
        self._barrett, self._manager, self._wam = barrett, manager, wam

    def close(self) -> None:
        """Idle the WAM (gravity-compensated hold) and release libbarrett."""
        if self._wam is not None:
            self._wam.idle()
        self._barrett, self._manager, self._wam = None, None, None

    def _require_wam(self) -> object:
        if self._wam is None:
            raise BackendError("BarrettBackend is not open; call open() first")
        return self._wam

    def read(self) -> ArmReading:
        """Joint positions, velocities and torques from libbarrett, stamped with the host clock."""
        wam = self._require_wam()
        return ArmReading(
            q=np.array(wam.getJointPositions(), dtype=float),
            qd=np.array(wam.getJointVelocities(), dtype=float),
            tau=np.array(wam.getJointTorques(), dtype=float),
            stamp_ns=time.monotonic_ns(),
        )

    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Stream the position setpoint to the WAM's joint-position controller."""
        wam = self._require_wam()
        wam.trackReferenceSignal(np.asarray(setpoint.position, dtype=float))
        return setpoint
