"""Secure mode's access control: the Zenoh ``access_control`` block, generated from the registry.

Who may put on a key is what :mod:`birdie.bus.registry` declares; this module turns it
into the ``access_control`` block of the router's Zenoh config, written next to the launch
files so a person can read it::

    python -m birdie.bus.access_control --write launch/files/access_control.json5
    python -m birdie.bus.access_control --check launch/files/access_control.json5

Secure mode runs every node as a Zenoh *client* of the one router (no node has a
listener), so every sample crosses the router, and the router's access control sees the
identity that put it: the CN of the client's certificate. Under ``default_permission:
"deny"`` the block allows, per identity:

- every identity: declare subscribers and liveliness subscribers, query and liveliness-query
  anything under ``birdie/`` (everyone may read), receive whatever the router forwards
  (every egress message), and announce its own advanced subscribers (``…/@adv/sub/**``);
- the producers of a key (the registry's ``producers``, mapped to identities by
  :data:`IDENTITY_OF`): put on it, and run its advanced publisher (cache queryable,
  replies, heartbeat puts and token under ``KEY/@adv/pub/**``);
- the nodes: declare their liveliness token ``birdie/node/*``;
- every identity: put on the keys in :data:`OPEN_KEYS` (the e-stop).

Nothing else is allowed: no ``delete`` on any key, no queryable outside a producer's
advanced publisher, no key outside ``birdie/``. The router's own session (the launcher
and ``birdie rally``, which host it) is not behind a transport, so access control does not
apply to it: that process is the enforcer.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import json5
import zenoh

from birdie.bus import keys, pki, registry
from birdie.bus.errors import BusConfigError
from birdie.bus.generated import write_or_check

#: The registry's process names and the certificate identity each runs as. Processes not
#: listed (the launcher and the rally, inside the router's process; the demo nodes, replay
#: and benchmarks, which secure mode does not run) get no rights.
IDENTITY_OF: dict[str, str] = {
    **{name: name for name in pki.NODE_IDENTITIES},
    registry.OPERATOR: "operator",
    registry.FOXGLOVE: "viewer",
}
#: Identities with rights (every certificate ``birdie keys init`` makes but the router's).
IDENTITIES: tuple[str, ...] = tuple(n for n in pki.DEFAULT_IDENTITIES if n != pki.ROUTER_IDENTITY)
#: Keys every authenticated identity may put on: anyone may stop the arm.
OPEN_KEYS = (keys.WAM_ESTOP,)
DEFAULT_PATH = Path(__file__).resolve().parents[1] / "launch" / "files" / "access_control.json5"
ADV = "@adv"
_READ = ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query")
_DELIVER = ("put", "delete", "reply", "declare_queryable", "liveliness_token")
_PRODUCE = ("put", "reply", "declare_queryable", "liveliness_token")
_EVERYWHERE = (keys.ALL, f"{keys.ALL}/{ADV}/**")


def _rule(rule_id: str, messages: Iterable[str], flows: Iterable[str],
          key_exprs: Iterable[str]) -> dict[str, Any]:  # fmt: skip
    return {"id": rule_id, "messages": list(messages), "flows": list(flows),
            "permission": "allow", "key_exprs": list(key_exprs)}  # fmt: skip


def identities_of(processes: Iterable[str]) -> list[str]:
    """The certificate identities of registry process names (sorted; unknown ones left out)."""
    return sorted({IDENTITY_OF[p] for p in processes if p in IDENTITY_OF})


def policy_rules() -> list[tuple[dict[str, Any], list[str], str]]:
    """(rule, identities, comment) for every grant of the block, in the document's order."""
    everyone = list(IDENTITIES)
    grants = [
        (_rule("read", _READ, ("ingress", "egress"), _EVERYWHERE), everyone,
         "everyone may subscribe and query under birdie/"),
        (_rule("deliver", _DELIVER, ("egress",), _EVERYWHERE), everyone,
         "the router forwards to everyone what was allowed in"),
        (_rule("advanced subscribers", ("liveliness_token",), ("ingress",),
               (f"{keys.ALL}/{ADV}/sub/**",)), everyone,
         "an advanced subscriber's token (history of late publishers)"),
    ]  # fmt: skip
    for info in registry.REGISTRY:
        if info.kind == registry.LIVELINESS:
            who = identities_of(info.producers)
            rule = _rule(f"token {info.key}", ("liveliness_token",), ("ingress",), (info.key,))
            grants.append((rule, who, f"{info.summary}: {', '.join(who)}"))
            continue
        who = everyone if info.key in OPEN_KEYS else identities_of(info.producers)
        if not who:
            continue
        rule = _rule(f"put {info.key}", _PRODUCE, ("ingress",),
                     (info.key, f"{info.key}/{ADV}/pub/**"))  # fmt: skip
        grants.append((rule, who, f"{info.key} ({info.message_name}): {', '.join(who)}"))
    return grants


def block() -> dict[str, Any]:
    """The ``access_control`` block as a dict (what the router's config gets)."""
    grants = policy_rules()
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [rule for rule, _, _ in grants],
        "subjects": [{"id": name, "cert_common_names": [name]} for name in IDENTITIES],
        "policies": [
            {"id": rule["id"], "rules": [rule["id"]], "subjects": who} for rule, who, _ in grants
        ],
    }


def render() -> str:
    """The policy file: the block as JSON5, each rule and policy under a comment."""
    grants = policy_rules()
    data = block()
    out = [
        "// Who may put on which key of a secure birdie bus: the router's Zenoh",
        "// `access_control` block. Generated from birdie/bus/registry.py by",
        "//   python -m birdie.bus.access_control --write launch/files/access_control.json5",
        "// (edit the registry, not this file). Subjects are certificate CNs made by",
        "// `birdie keys init`; anything not allowed here is denied.",
        "{",
        '  "enabled": true,',
        '  "default_permission": "deny",',
        '  "subjects": [',
        *(f"    {json.dumps(s)}," for s in data["subjects"]),
        "  ],",
        '  "rules": [',
    ]
    for rule, _, comment in grants:
        out += [f"    // {comment}", f"    {json.dumps(rule, ensure_ascii=False)},"]
    out += ["  ],", '  "policies": [']
    out += [f"    {json.dumps(p, ensure_ascii=False)}," for p in data["policies"]]
    out += ["  ],", "}", ""]
    return "\n".join(out)


def _known_key(expr: str) -> bool:
    base = expr.split(f"/{ADV}/", 1)[0]
    try:
        wanted = zenoh.KeyExpr(base)
    except zenoh.ZError:
        return False
    return any(zenoh.KeyExpr(info.key).intersects(wanted) for info in registry.REGISTRY)


def check_block(data: Mapping[str, Any], identities: Iterable[str], *, source: str) -> None:
    """Refuse an ``access_control`` block that would not do what secure mode promises.

    identities: the identities that have certificates (a keys directory's). Raises
    BusConfigError naming ``source`` when access control is off or allows by default, or a
    subject names an identity without a certificate, or a rule names a key expression that
    is not under a registry key, or a policy names an unknown rule or subject.
    """
    if data.get("enabled") is not True or data.get("default_permission") != "deny":
        raise BusConfigError(
            f'{source}: secure mode needs `enabled: true` and `default_permission: "deny"`'
        )
    known = set(identities)
    subjects = {}
    for subject in data.get("subjects") or []:
        names = subject.get("cert_common_names") or []
        unknown = sorted(set(names) - known)
        if not names or unknown:
            raise BusConfigError(
                f"{source}: subject {subject.get('id')!r} names "
                f"{unknown or 'no cert_common_names'}; identities with a certificate: "
                f"{', '.join(sorted(known))}"
            )
        subjects[subject.get("id")] = subject
    rules = {}
    for rule in data.get("rules") or []:
        for expr in rule.get("key_exprs") or []:
            if not _known_key(expr):
                raise BusConfigError(
                    f"{source}: rule {rule.get('id')!r} names key {expr!r}, which is not "
                    "under any key of birdie.bus.registry"
                )
        rules[rule.get("id")] = rule
    for policy in data.get("policies") or []:
        for kind, ids, table in (("rule", "rules", rules), ("subject", "subjects", subjects)):
            missing = [name for name in policy.get(ids, []) if name not in table]
            if missing:
                raise BusConfigError(
                    f"{source}: policy {policy.get('id')!r} names unknown {kind} {missing[0]!r}"
                )


def load_block(path: str | Path, identities: Iterable[str]) -> dict[str, Any]:
    """Read and check a policy file (see :func:`check_block`)."""
    try:
        data = json5.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise BusConfigError(f"cannot read the access-control file {path}: {exc.strerror}") from exc
    except ValueError as exc:
        raise BusConfigError(f"access-control file {path} is not valid JSON5: {exc}") from exc
    if not isinstance(data, dict):
        raise BusConfigError(f"access-control file {path} must hold an object")
    check_block(data, identities, source=str(path))
    return data


def main(argv: list[str] | None = None) -> int:
    """Write or check the generated policy file; return the exit code."""
    return write_or_check("birdie.bus.access_control", render, argv, what="policy file")


if __name__ == "__main__":
    sys.exit(main())
