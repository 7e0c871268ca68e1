"""Secure launches: ``[launch] security = "mtls"``, each node's identity, and their checks.

A launch file turns secure mode on in its ``[launch]`` table and may name each node's
identity (default: the node's name)::

    [launch]
    security = "mtls"                     # default "none"
    keys = "${HOME}/birdie-keys"          # from `birdie keys init DIR`; relative to the file
    access_control = "access_control.json5"   # default: launch/files/access_control.json5
    router = "tls/127.0.0.1:7447"         # secure mode needs a tls/ endpoint

    [[node]]
    name = "controller"
    identity = "controller"               # the certificate it presents (its CN)

The launcher then hosts the router on that ``tls/`` endpoint with mutual authentication
and the policy file's access control, and starts every node as a client presenting its
identity's certificate (:mod:`birdie.bus.security`). Before any process starts,
:func:`check_launch_security` checks every node's certificate (expiry, chain, key, CN,
EKU), the router's, and the policy file (it must name only identities with a certificate
and only keys of the registry).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from birdie.bus import access_control, pki
from birdie.bus.errors import BusConfigError
from birdie.bus.security import MODE, TLS, Security
from birdie.launch.errors import LaunchFileError
from birdie.launch.fields import TomlTable

SECURITY_MODES = ("none", MODE)
LAUNCH_FIELDS = ("security", "keys", "access_control")


@dataclass(frozen=True, kw_only=True)
class LaunchSecurity:
    """Secure mode of a launch.

    keys_dir: the keys directory (``birdie keys init``).
    access_control: the router's policy file.
    """

    keys_dir: Path
    access_control: Path = access_control.DEFAULT_PATH

    def security(self, identity: str) -> Security:
        """The security of one process of the launch."""
        return Security(
            keys_dir=self.keys_dir, identity=identity, access_control=self.access_control
        )

    def router(self) -> Security:
        """The security of the router the launcher hosts."""
        return self.security(pki.ROUTER_IDENTITY)


def parse_security(launch: TomlTable, base: Path) -> LaunchSecurity | None:
    """The ``security``, ``keys`` and ``access_control`` fields of ``[launch]``."""
    mode = launch.string("security", "none")
    if mode not in SECURITY_MODES:
        launch.fail("security", f"must be one of {SECURITY_MODES}, got {mode!r}")
    if mode == "none":
        for name in ("keys", "access_control"):
            if name in launch.raw:
                launch.fail(name, f'needs security = "{MODE}"')
        return None
    if "keys" not in launch.raw:
        launch.fail("keys", f'security = "{MODE}" needs the keys directory (birdie keys init DIR)')
    keys_dir = Path(launch.substituted("keys", launch.string("keys"))).expanduser()
    policy = access_control.DEFAULT_PATH
    if "access_control" in launch.raw:
        policy = Path(launch.substituted("access_control", launch.string("access_control")))
    return LaunchSecurity(
        keys_dir=keys_dir if keys_dir.is_absolute() else base / keys_dir,
        access_control=policy if policy.is_absolute() else base / policy,
    )


def check_launch_security(
    security: LaunchSecurity, *, source: str, router: str, identities: Iterable[tuple[str, str]]
) -> None:
    """Refuse a secure launch that could not run securely, before any process starts.

    identities: (node name, identity) of every node. Raises LaunchFileError naming the
    file and the node, certificate or rule at fault.
    """
    if not router.startswith(TLS):
        raise LaunchFileError(
            f"{source}: [launch] `router`: secure mode needs a tls/ endpoint, got {router!r}"
        )
    if not security.keys_dir.is_dir():
        raise LaunchFileError(
            f"{source}: [launch] `keys`: {security.keys_dir} is not a directory "
            "(make it with birdie keys init DIR)"
        )
    try:
        pki.check_identity(security.router().files)
        for node, identity in identities:
            try:
                pki.check_identity(security.security(identity).files)
            except BusConfigError as exc:
                raise LaunchFileError(
                    f"{source}: node {node!r} (identity {identity!r}): {exc}"
                ) from exc
        security.router().policy()
    except LaunchFileError:
        raise
    except BusConfigError as exc:
        raise LaunchFileError(f"{source}: {exc}") from exc
