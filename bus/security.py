"""Secure mode for a session: Zenoh TLS with mutual authentication, and the router's ACL.

A :class:`Security` names a keys directory (``birdie keys init``) and the identity the
process runs as. :meth:`Security.apply` layers it over a session's configuration:

- a router listens only on ``tls/`` endpoints with its own certificate, requires a
  client certificate signed by the directory's CA (``enable_mtls``), and enforces the
  ``access_control`` block of the policy file (:mod:`birdie.bus.access_control`);
- every other session is a *client* of that router, presenting its identity's
  certificate, verifying the router's name (SAN ``IP:127.0.0.1``/``DNS:localhost``), and
  listening nowhere. With no listener on any node, gossip has no direct peer link to
  make, so every sample crosses the router and its access control sees the identity of
  the process that put it (Zenoh's ACL sees only the previous hop).

The launcher hands a node its security through the environment (:meth:`Security.env`,
read back by :meth:`Security.from_env`), as it hands it the router endpoint. Certificates
are checked with ``cryptography`` before a session opens (:func:`birdie.bus.pki.
check_identity`): rustls would report a bad one only in Zenoh's log.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from birdie.bus import access_control, pki
from birdie.bus.errors import BusConfigError

KEYS_ENV = "BIRDIE_ZENOH_KEYS"
IDENTITY_ENV = "BIRDIE_ZENOH_IDENTITY"
ACCESS_CONTROL_ENV = "BIRDIE_ZENOH_ACCESS_CONTROL"
MODE = "mtls"
TLS = "tls/"


@dataclass(frozen=True, kw_only=True)
class Security:
    """Secure mode of one process.

    keys_dir: the directory of ``ca.pem`` and ``NAME.pem``/``NAME.key``.
    identity: the certificate this process presents (its CN names it to access control).
    access_control: the router's policy file (used in router mode only).
    """

    keys_dir: Path
    identity: str
    access_control: Path = access_control.DEFAULT_PATH

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Security | None:
        """The security the launcher gave this process, or None (plain mode)."""
        env = os.environ if environ is None else environ
        keys_dir = env.get(KEYS_ENV)
        if not keys_dir:
            return None
        identity = env.get(IDENTITY_ENV)
        if not identity:
            raise BusConfigError(f"${KEYS_ENV} is set but ${IDENTITY_ENV} names no identity")
        policy = env.get(ACCESS_CONTROL_ENV)
        return cls(
            keys_dir=Path(keys_dir),
            identity=identity,
            access_control=Path(policy) if policy else access_control.DEFAULT_PATH,
        )

    def env(self) -> dict[str, str]:
        """The environment variables that give a child this security."""
        return {
            KEYS_ENV: str(Path(self.keys_dir).resolve()),
            IDENTITY_ENV: self.identity,
            ACCESS_CONTROL_ENV: str(Path(self.access_control).resolve()),
        }

    @property
    def files(self) -> pki.IdentityFiles:
        """The identity's certificate files."""
        return pki.IdentityFiles.in_dir(self.keys_dir, self.identity)

    def policy(self) -> dict[str, Any]:
        """The checked ``access_control`` block of the policy file."""
        return access_control.load_block(self.access_control, pki.identities_in(self.keys_dir))

    def apply(self, config: Mapping[str, Any], mode: str) -> dict[str, Any]:
        """``config`` with this security's TLS settings (and, for a router, its ACL).

        A peer becomes a client with no listener (see the module's docstring).
        """
        files = self.files
        pki.check_identity(files)
        out = copy.deepcopy(dict(config))
        tls: dict[str, Any] = {
            "root_ca_certificate": str(files.ca),
            "enable_mtls": True,
            "verify_name_on_connect": True,
        }
        if mode == "router":
            tls.update(listen_certificate=str(files.certificate), listen_private_key=str(files.key))
            out["access_control"] = self.policy()
        else:
            tls.update(
                connect_certificate=str(files.certificate), connect_private_key=str(files.key)
            )
            out["mode"] = "client"
            out["listen"] = {**out.get("listen", {}), "endpoints": []}
            out.setdefault("scouting", {})["gossip"] = {"enabled": False}
        link = out.setdefault("transport", {}).setdefault("link", {})
        link["tls"] = {**link.get("tls", {}), **tls}
        return out

    def check(self, config: Mapping[str, Any]) -> None:
        """Refuse a final configuration that would accept or make a plain connection."""
        for side in ("listen", "connect"):
            for endpoint in config.get(side, {}).get("endpoints", []):
                if not str(endpoint).startswith(TLS):
                    raise BusConfigError(
                        f"secure mode ({MODE}) allows only tls/ endpoints; {side} endpoint "
                        f"{endpoint!r} is not one (use tls/127.0.0.1:PORT)"
                    )
        if config.get("mode") == "peer" and config.get("listen", {}).get("endpoints"):
            raise BusConfigError(
                "secure mode runs nodes as clients of the router: a peer's listener would "
                "take direct links the router's access control never sees"
            )
        if config.get("scouting", {}).get("multicast", {}).get("enabled"):
            raise BusConfigError("secure mode keeps multicast scouting off")


def to_tls(endpoint: str) -> str:
    """``tcp/HOST:PORT`` as ``tls/HOST:PORT`` (a tls endpoint is returned as it is)."""
    proto, _, address = endpoint.partition("/")
    if proto not in ("tcp", "tls") or not address:
        raise BusConfigError(f"cannot secure endpoint {endpoint!r}: expected tcp/ or tls/HOST:PORT")
    return TLS + address
