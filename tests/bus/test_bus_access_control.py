"""The access-control policy file: current with the registry, says what the issue asks of
each key, and a file naming an unknown identity or key is refused."""

from __future__ import annotations

import copy

import pytest
import zenoh

from birdie.bus import access_control, keys, registry
from birdie.bus.access_control import IDENTITIES, block, check_block
from birdie.bus.errors import BusConfigError


def _may_put(data: dict, key: str) -> set[str]:
    """The identities whose ingress ``put`` on ``key`` some allow rule covers."""
    rules = {
        rule["id"]: rule
        for rule in data["rules"]
        if "put" in rule["messages"] and "ingress" in rule["flows"]
    }
    subjects = {s["id"]: s["cert_common_names"] for s in data["subjects"]}
    who: set[str] = set()
    for policy in data["policies"]:
        for rule_id in policy["rules"]:
            rule = rules.get(rule_id)
            if rule and any(
                zenoh.KeyExpr(expr).includes(zenoh.KeyExpr(key)) for expr in rule["key_exprs"]
            ):
                for subject in policy["subjects"]:
                    who |= set(subjects[subject])
    return who


def test_policy_file_is_current() -> None:
    """launch/files/access_control.json5 is what the registry generates."""
    assert access_control.main(["--check", str(access_control.DEFAULT_PATH)]) == 0
    assert access_control.DEFAULT_PATH.read_text() == access_control.render()


@pytest.mark.parametrize(
    ("key", "owners"),
    [
        (keys.WAM_COMMAND, {"controller"}),
        (keys.SIMRIG_WAM_COMMAND, {"wam"}),
        (keys.WAM_SENT, {"wam"}),
        (keys.POLICY, {"learner"}),
        (keys.WAM_RESET, {"operator"}),
        (keys.WAM_ESTOP, set(IDENTITIES)),
        (keys.SIMRIG_CLOCK, {"simrig"}),
        (keys.lockstep_ack("tracker"), {"tracker", "estimator", "controller", "wam"}),
        (keys.node_heartbeat("record"), set(access_control.identities_of(registry.NODES))),
        ("birdie/elsewhere", set()),
    ],
)
def test_who_may_put(key: str, owners: set[str]) -> None:
    """Only the owners the issue names may put on each key (the estop: everyone), and the
    policy file read back gives the same answer as the block it was generated from."""
    assert _may_put(block(), key) == owners
    assert _may_put(access_control.load_block(access_control.DEFAULT_PATH, IDENTITIES), key) == (
        owners
    )


def test_every_identity_may_subscribe_and_nobody_may_delete() -> None:
    """One rule lets every identity subscribe and query under birdie/; no ingress rule
    allows ``delete``; liveliness tokens under birdie/node/ are for node identities only."""
    data = block()
    read = next(rule for rule in data["rules"] if rule["id"] == "read")
    assert {"declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"} <= set(
        read["messages"]
    )
    assert next(p for p in data["policies"] if p["id"] == "read")["subjects"] == list(IDENTITIES)
    for rule in data["rules"]:
        if "ingress" in rule["flows"]:
            assert "delete" not in rule["messages"], rule
    tokens = next(p for p in data["policies"] if p["id"] == f"token {keys.NODES_LIVELINESS}")
    assert "viewer" not in tokens["subjects"] and "operator" not in tokens["subjects"]
    assert "controller" in tokens["subjects"]


def test_every_published_key_has_a_rule() -> None:
    """Every registry key that a secure identity produces has its put rule: the clock,
    acks, heartbeats, statuses and reset included."""
    data = block()
    for info in registry.REGISTRY:
        owners = set(access_control.identities_of(info.producers))
        if info.kind == registry.PUT and owners:
            concrete = info.key.replace("*", "x")
            assert owners <= _may_put(data, concrete), info.key


def test_unknown_identity_or_key_is_refused() -> None:
    """A subject naming an identity without a certificate, a rule naming a key outside the
    registry, or access control left open, is refused with the offending name."""
    with pytest.raises(BusConfigError, match=r"names \['stranger'\]"):
        bad = copy.deepcopy(block())
        bad["subjects"][0]["cert_common_names"] = ["stranger"]
        check_block(bad, IDENTITIES, source="f.json5")
    with pytest.raises(BusConfigError, match="birdie/wam/comand"):
        bad = copy.deepcopy(block())
        bad["rules"][-1]["key_exprs"] = ["birdie/wam/comand"]
        check_block(bad, IDENTITIES, source="f.json5")
    with pytest.raises(BusConfigError, match="default_permission"):
        check_block({**block(), "default_permission": "allow"}, IDENTITIES, source="f.json5")
    with pytest.raises(BusConfigError, match="unknown rule"):
        bad = copy.deepcopy(block())
        bad["policies"][0]["rules"] = ["nope"]
        check_block(bad, IDENTITIES, source="f.json5")
    check_block(block(), IDENTITIES, source="f.json5")
