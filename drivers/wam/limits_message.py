"""What the driver enforces, as a message: the ``birdie/wam/limits`` the recorder keeps.

The driver publishes :func:`limits_message` when it starts and once a second after (a
recorder that subscribes late still gets it), so every recording of ``birdie/wam/sent``
carries the joint limits, control period, watchdog and keep-out geometry that stream was
made under. ``birdie audit`` (:mod:`birdie.drivers.wam.audit`) checks the log against
them without importing the filter; ``docs/decisions/safety-audit.md`` says why a key and
not the recorder's metadata.
"""

from __future__ import annotations

import dataclasses
import json

from birdie.bus.schemas.birdie_pb2 import WamLimits
from birdie.drivers.wam.keepout import SEGMENTS, ZONES
from birdie.drivers.wam.kinematics import LINK_POINTS
from birdie.drivers.wam.node_config import WamNodeConfig


def keepout_json(config: WamNodeConfig) -> str:
    """The keep-out zones' geometry as JSON ("" when the driver does not check them):
    every field of :class:`~birdie.drivers.wam.keepout.KeepOutConfig` (lengths [m]) plus
    the zone names, the link points' order and the capsules as ``[name, start, end]``."""
    keepout = config.safety().keepout
    if keepout is None:
        return ""
    geometry = dataclasses.asdict(keepout)
    geometry.update(
        zones=list(ZONES),
        link_points=list(LINK_POINTS),
        segments=[list(segment) for segment in SEGMENTS],
    )
    return json.dumps(geometry, sort_keys=True)


def limits_message(config: WamNodeConfig, driver: str, stamp_ns: int) -> WamLimits:
    """The limits of a driver configured by ``config``, named ``driver``, at ``stamp_ns`` [ns]."""
    safety = config.safety()
    limits = safety.limits
    return WamLimits(
        stamp_ns=stamp_ns,
        rate_hz=config.rate_hz,
        position_min=limits.position_min,
        position_max=limits.position_max,
        velocity=limits.velocity,
        acceleration=limits.acceleration,
        jerk=limits.jerk,
        watchdog_timeout_s=safety.watchdog_timeout,
        max_command_age_s=safety.max_age,
        keepout_json=keepout_json(config),
        driver=driver,
    )
