"""Secure mode on real Zenoh sessions: a router with mutual TLS and the generated access
control, clients with the identities of `birdie keys init`. Who is refused, and whose puts
arrive."""

from __future__ import annotations

import json
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from birdie.bus import keys, pki
from birdie.bus.errors import BusConfigError
from birdie.bus.security import Security
from birdie.bus.session import RouterHost, SessionOptions, free_loopback_port, open_session
from birdie.launch.errors import LaunchFileError
from birdie.launch.spec import parse_launch


@pytest.fixture(scope="module")
def keys_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("keys")
    pki.init_keys(directory)
    return directory


@pytest.fixture
def router(keys_dir: Path) -> Iterator[str]:
    endpoint = f"tls/127.0.0.1:{free_loopback_port()}"
    with RouterHost(endpoint, security=Security(keys_dir=keys_dir, identity="router")):
        yield endpoint


def client(keys_dir: Path, identity: str, endpoint: str) -> zenoh.Session:
    return open_session(
        SessionOptions(connect=(endpoint,), security=Security(keys_dir=keys_dir, identity=identity))
    )


class Inbox:
    """Payloads received on a key, with a wait for a count."""

    def __init__(self) -> None:
        self.payloads: list[bytes] = []
        self._changed = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.payloads.append(sample.payload.to_bytes())
            self._changed.notify_all()

    def wait_for(self, payload: bytes, timeout: float = 10.0) -> bool:
        with self._changed:
            return self._changed.wait_for(lambda: payload in self.payloads, timeout)


def _raw_client(endpoint: str, tls: dict) -> zenoh.Config:
    conf = {
        "mode": "client",
        "connect": {"endpoints": [endpoint], "timeout_ms": 3000},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": tls}},
    }
    return zenoh.Config.from_json5(json.dumps(conf))


@pytest.mark.integration
def test_unauthenticated_clients_cannot_connect(
    router: str, keys_dir: Path, tmp_path: Path
) -> None:
    """The secure router refuses plain TCP on its port, TLS without a client certificate,
    and a client certificate from another CA (the client trusting the router's CA), while
    a certified identity connects to the same endpoint."""
    address = router.removeprefix("tls/")
    with pytest.raises(BusConfigError, match="cannot open zenoh session"):
        open_session(SessionOptions(mode="client", connect=(f"tcp/{address}",)))
    with pytest.raises(zenoh.ZError):
        zenoh.open(_raw_client(router, {"root_ca_certificate": str(keys_dir / "ca.pem")}))
    pki.init_keys(tmp_path, ("viewer",))
    foreign = {
        "root_ca_certificate": str(keys_dir / "ca.pem"),
        "connect_certificate": str(tmp_path / "viewer.pem"),
        "connect_private_key": str(tmp_path / "viewer.key"),
        "enable_mtls": True,
    }
    with pytest.raises(zenoh.ZError):
        zenoh.open(_raw_client(router, foreign))
    with client(keys_dir, "viewer", router) as session:
        assert len(session.info.routers_zid()) == 1


@pytest.mark.integration
def test_only_the_controller_puts_on_the_command_key(router: str, keys_dir: Path) -> None:
    """`viewer` and `learner` put on birdie/wam/command and the driver's subscriber never
    receives either; the controller's put, after theirs, arrives. The viewer's put on
    another key it may use (the e-stop) arrives too."""
    with (
        client(keys_dir, "wam", router) as wam,
        client(keys_dir, "viewer", router) as viewer,
        client(keys_dir, "learner", router) as learner,
        client(keys_dir, "controller", router) as controller,
    ):
        commands, estops = Inbox(), Inbox()
        wam.declare_subscriber(keys.WAM_COMMAND, commands)
        wam.declare_subscriber(keys.WAM_ESTOP, estops)
        time.sleep(0.5)
        for i in range(200):
            viewer.put(keys.WAM_COMMAND, f"viewer {i}".encode())
        learner.put(keys.WAM_COMMAND, b"learner")
        viewer.put(keys.WAM_ESTOP, b"viewer estop")
        controller.put(keys.WAM_COMMAND, b"controller")
        assert commands.wait_for(b"controller")
        assert estops.wait_for(b"viewer estop")
        time.sleep(0.5)
        assert commands.payloads == [b"controller"]


@pytest.mark.integration
def test_operator_may_reset_the_driver_and_viewer_may_not(router: str, keys_dir: Path) -> None:
    """Only `operator` may put on birdie/wam/reset: the viewer's reset is dropped at the
    router, the operator's reaches the driver."""
    with (
        client(keys_dir, "wam", router) as wam,
        client(keys_dir, "viewer", router) as viewer,
        client(keys_dir, "operator", router) as operator,
    ):
        resets = Inbox()
        wam.declare_subscriber(keys.WAM_RESET, resets)
        time.sleep(0.5)
        viewer.put(keys.WAM_RESET, b"viewer")
        operator.put(keys.WAM_RESET, b"operator")
        assert resets.wait_for(b"operator")
        time.sleep(0.5)
        assert resets.payloads == [b"operator"]


@pytest.mark.integration
def test_liveliness_and_advanced_publishers_work_through_the_acl(
    router: str, keys_dir: Path
) -> None:
    """What the launcher and the learning loop need passes the deny-by-default block: a
    node's liveliness token is seen by another identity, and a late subscriber gets the
    learner's cached policy from its advanced publisher (queryable, reply); the viewer
    cannot declare a node's token."""
    from birdie.bus.pubsub import Publisher, Subscriber
    from birdie.bus.schemas.birdie_pb2 import Policy
    from birdie.control.policy import DEFAULT_POLICY_PATH
    from birdie.learning.policy_io import load_policy, policy_to_proto

    message = policy_to_proto(load_policy(DEFAULT_POLICY_PATH))
    message.version = 3
    message.stamp_ns = time.time_ns()

    with (
        client(keys_dir, "learner", router) as learner,
        client(keys_dir, "controller", router) as controller,
        client(keys_dir, "viewer", router) as viewer,
    ):
        token = learner.liveliness().declare_token(keys.node_liveliness("learner"))
        fake = viewer.liveliness().declare_token(keys.node_liveliness("controller"))
        time.sleep(0.5)
        alive = {str(r.ok.key_expr) for r in controller.liveliness().get("birdie/node/*") if r.ok}
        assert alive == {keys.node_liveliness("learner")}
        publisher = Publisher(learner, keys.POLICY, Policy, cache=1)
        publisher.put(message)
        time.sleep(0.3)
        late = Subscriber(controller, keys.POLICY, Policy, history=1, queue_size=4)
        received = late.recv(timeout=10.0)
        assert received is not None and received.message.version == 3
        late.close()
        publisher.close()
        token.undeclare()
        fake.undeclare()


def test_secure_sessions_refuse_plain_endpoints_and_listeners(keys_dir: Path) -> None:
    """In secure mode a node's session is a client without a listener and connects over
    tls only; a tcp endpoint is refused before Zenoh is asked."""
    security = Security(keys_dir=keys_dir, identity="tracker")
    conf = SessionOptions(connect=("tls/127.0.0.1:7447",), security=security).to_dict()
    assert conf["mode"] == "client" and conf["listen"]["endpoints"] == []
    assert conf["transport"]["link"]["tls"]["enable_mtls"] is True
    with pytest.raises(BusConfigError, match="only tls/ endpoints"):
        SessionOptions(connect=("tcp/127.0.0.1:7447",), security=security).to_dict()
    router = SessionOptions(mode="router", listen=("tls/127.0.0.1:7447",), security=security)
    assert router.to_dict()["access_control"]["default_permission"] == "deny"


def _secure_launch(keys_dir: Path, router: str = "tls/127.0.0.1:7447", **node: str) -> str:
    extra = "".join(f'{k} = "{v}"\n' for k, v in node.items())
    return (
        f'[launch]\nsecurity = "mtls"\nkeys = "{keys_dir}"\nrouter = "{router}"\n'
        f'[[node]]\nname = "controller"\nbirdie = ["controller"]\n{extra}'
    )


def test_secure_launch_files_are_checked_before_any_process_starts(
    keys_dir: Path, tmp_path: Path
) -> None:
    """A secure launch file is refused when a node's identity has no valid certificate, its
    router is not tls/, or its policy file names an identity without a certificate."""
    spec = parse_launch(_secure_launch(keys_dir), source="s.toml")
    assert spec.security is not None and spec.node("controller").secure_identity == "controller"
    with pytest.raises(LaunchFileError, match=r"node 'controller' \(identity 'pilot'\)"):
        parse_launch(_secure_launch(keys_dir, identity="pilot"), source="s.toml")
    with pytest.raises(LaunchFileError, match="needs a tls/ endpoint"):
        parse_launch(_secure_launch(keys_dir, router="tcp/127.0.0.1:7447"), source="s.toml")
    partial = tmp_path / "partial"
    partial.mkdir()
    for name in ("ca.pem", "router.pem", "router.key", "controller.pem", "controller.key"):
        shutil.copy(keys_dir / name, partial / name)
    with pytest.raises(LaunchFileError, match="identities with a certificate: controller, router"):
        parse_launch(_secure_launch(partial), source="s.toml")
