"""The binding to the real WAM that birdie needs: a thin shim over Barrett's libbarrett.

libbarrett is C++; its systems graph (``ProductManager``, ``Wam<7>``, ``ExposedOutput``,
``trackReferenceSignal``) is not something to drive from Python once per cycle. birdie
needs only the calls below, which a thin pybind11 module (importable as one of
:data:`MODULE_NAMES`) implements on the control PC. Everything birdie does to the arm goes
through them, so this page is the whole contract, and
:class:`~birdie.drivers.wam.fake_barrett.FakeBarrett` implements the same one for tests.

Module function
    ``connect(config_path: str, wait_for_shift_activate: bool) -> wam``: build libbarrett's
    ``ProductManager`` (``config_path`` "" = libbarrett's default search:
    ``~/.barrett/default.conf``, then ``/etc/barrett/default.conf``), ``waitForWam``, then
    ``getWam7``. With ``wait_for_shift_activate`` it blocks until the pendant's
    Shift-Activate. Raises ``RuntimeError`` (or ``OSError`` for the CAN device) on failure.

The ``wam`` object
    - ``joint_positions()`` [rad], ``joint_velocities()`` [rad/s], ``joint_torques()``
      [N·m]: 7 floats each, as libbarrett's 500 Hz execution-manager thread last sampled
      them (``Wam::getJointPositions`` ...).
    - ``start_tracking(position)``: set the shim's reference to ``position`` [rad] (7,)
      with zero velocity, then connect it once to the WAM's joint-position controller
      (``Wam::trackReferenceSignal`` of the shim's reference output). Called once, right
      after ``connect``, with the measured position, so the arm holds where it is.
    - ``set_reference(position, velocity)``: the next reference [rad] (7,) and [rad/s] (7,),
      taken by the real-time thread at its next tick. The shim's controller is a joint PD
      law on both, ``τ = Kp (q_ref − q) + Kd (q̇_ref − q̇) + gravity``, with libbarrett's
      gains and gravity compensation. No acceleration feed-forward is passed: libbarrett
      models gravity, not the arm's inertia.
    - ``safety_mode()``: the safety module's mode, one of :data:`SAFETY_MODES`; anything but
      ``"active"`` means the arm is not under control (an e-stop, a velocity or torque fault
      of Barrett's safety module, or the pendant idled it).
    - ``idle()``: disconnect the reference and hold with gravity compensation only.

Threads
    Every call comes from one thread, the driver's control loop (normal Python, not real
    time). The shim takes the execution manager's mutex (``BARRETT_SCOPED_LOCK``) in
    ``set_reference`` and in the readings, so the 500 Hz real-time thread never sees half a
    reference; nothing in the contract blocks longer than that lock.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from types import ModuleType
from typing import Protocol

from birdie.drivers.wam.errors import BackendUnavailable

#: Python module names under which the shim may be installed, tried in order.
MODULE_NAMES = ("birdie_barrett", "barrett_shim")

#: What ``safety_mode()`` returns; only "active" means the arm follows the reference.
SAFETY_MODES = ("active", "idle", "estop")


class BarrettWam(Protocol):
    """The ``wam`` object of the contract (see the module docstring)."""

    def joint_positions(self) -> Sequence[float]: ...
    def joint_velocities(self) -> Sequence[float]: ...
    def joint_torques(self) -> Sequence[float]: ...
    def start_tracking(self, position: Sequence[float]) -> None: ...
    def set_reference(self, position: Sequence[float], velocity: Sequence[float]) -> None: ...
    def safety_mode(self) -> str: ...
    def idle(self) -> None: ...


class BarrettBinding(Protocol):
    """The module of the contract: one function, ``connect``."""

    def connect(self, config_path: str, wait_for_shift_activate: bool) -> BarrettWam: ...


def import_binding() -> ModuleType:
    """The installed shim module; raises BackendUnavailable naming what to install."""
    errors = []
    for name in MODULE_NAMES:
        try:
            return importlib.import_module(name)
        except ImportError as err:
            errors.append(f"{name}: {err}")
    raise BackendUnavailable(
        "the Barrett WAM backend needs birdie's libbarrett shim (tried modules "
        f"{', '.join(MODULE_NAMES)}: {'; '.join(errors)}). Build it against libbarrett on the "
        "WAM's control PC (with the CAN device and the /etc/barrett configuration); "
        "birdie.drivers.wam.barrett_binding lists the calls it must provide. In simulation "
        "use the rig backend."
    )
