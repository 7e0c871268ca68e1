"""Launch files: the schema, the start order, and one clear error per bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from birdie.launch.errors import LaunchError, LaunchFileError
from birdie.launch.spec import NodeSpec, load_launch_file, parse_launch
from tests.launch.launch_testkit import birdie_argv, fake_node, launch_text

FILES = Path(__file__).resolve().parents[2] / "launch" / "files"


def _node(name: str, **fields: object) -> dict:
    return {"name": name, "command": ["true"], **fields}


def test_start_order_is_topological_and_stable_on_file_order() -> None:
    """Nodes start after what they name in `after`; ties keep file order."""
    text = launch_text(
        [
            _node("d", after=["b"]),
            _node("a"),
            _node("b", after=["c"]),
            _node("e"),
            _node("c", after=["a"]),
        ]
    )
    assert parse_launch(text).start_order == ("a", "e", "c", "b", "d")


def test_program_forms_defaults_and_params(tmp_path: Path) -> None:
    """`birdie`, `module` and `command` build the documented argv with the launcher's
    interpreter; [launch] timeouts are node defaults; params are JSON; ${PYTHON} and
    ${LAUNCH_DIR} substitute."""
    text = """
[launch]
name = "forms"
router = "tcp/127.0.0.1:7999"
readiness_timeout_s = 4
stop_signal_timeout_s = 1.5

[[node]]
name = "talker"
birdie = ["demo-talker"]
args = ["--x", "${LAUNCH_DIR}/y"]
params = { rate_hz = 500, joints = ["j1", "j2"] }
env = { OMP_NUM_THREADS = "1" }

[[node]]
name = "mod"
module = "json.tool"
readiness_timeout_s = 2
restart = "always"

[[node]]
name = "cmd"
command = ["${PYTHON}", "-c", "pass"]
ready = "started"
required = false
"""
    spec = parse_launch(text, base_dir=tmp_path)
    talker, module, command = (spec.node(n) for n in ("talker", "mod", "cmd"))
    assert spec.name == "forms" and spec.router == "tcp/127.0.0.1:7999" and spec.host_router
    assert talker.argv == (
        sys.executable,
        "-m",
        "birdie.launch.cli",
        "demo-talker",
        "--x",
        f"{tmp_path}/y",
    )
    assert json.loads(talker.params_json()) == {"rate_hz": 500, "joints": ["j1", "j2"]}
    assert talker.env == {"OMP_NUM_THREADS": "1"}
    assert (talker.readiness_timeout_s, talker.stop_signal_timeout_s) == (4.0, 1.5)
    assert (talker.ready, talker.restart, talker.required) == ("liveliness", "never", True)
    assert module.argv == (sys.executable, "-m", "json.tool")
    assert (module.readiness_timeout_s, module.restart) == (2.0, "always")
    assert command.argv == (sys.executable, "-c", "pass")
    assert (command.ready, command.required) == ("started", False)


def test_backoff_doubles_up_to_its_cap() -> None:
    """The k-th restart waits min(initial * 2**(k-1), max)."""
    node = NodeSpec(
        name="n", argv=("true",), program="true", backoff_initial_s=0.25, backoff_max_s=1.5
    )
    assert [node.backoff_s(k) for k in range(1, 6)] == [0.25, 0.5, 1.0, 1.5, 1.5]


def test_recorder_starts_first_and_everyone_waits_for_it(tmp_path: Path) -> None:
    """--record adds `birdie record -o FILE` as the first node, which every other node waits
    for (so it is also stopped last); a node already named "record" is a clear error."""
    spec = parse_launch(launch_text([_node("b", after=["a"]), _node("a")]))
    recorded = spec.with_recorder(tmp_path / "out.mcap")
    assert recorded.start_order == ("record", "a", "b")
    record = recorded.node("record")
    assert record.argv[1:] == (
        "-m",
        "birdie.launch.cli",
        "record",
        "-o",
        str(tmp_path / "out.mcap"),
    )
    assert recorded.node("a").after == ("record",)
    assert recorded.node("b").after == ("record", "a")
    clash = parse_launch(launch_text([_node("record")]))
    with pytest.raises(LaunchFileError, match="already has one"):
        clash.with_recorder(tmp_path / "out.mcap")


@pytest.mark.parametrize(
    ("nodes", "launch", "expected"),
    [
        (
            [_node("a", retsart="never")],
            {},
            r"\[\[node\]\] #1 'a': `retsart` is not a known field; did you mean `restart`\?",
        ),
        (
            [{"name": "a", "module": "birdie.no_such_module"}],
            {},
            r"'a': `module` module 'birdie.no_such_module' cannot be found",
        ),
        (
            [{"name": "a", "birdie": ["simrg"]}],
            {},
            r"'a': `birdie` 'simrg' is not a birdie command \(did you mean 'simrig'\?\)",
        ),
        (
            [_node("a", after=["c"]), _node("b", after=["a"]), _node("c", after=["b"])],
            {},
            r"'a': `after` forms a dependency cycle: a -> c -> b -> a",
        ),
        ([_node("a", after=["a"])], {}, r"'a': `after` forms a dependency cycle: a -> a"),
        ([_node("a"), _node("a")], {}, r"#2 'a': `name` duplicates the name of an earlier node"),
        ([_node("a", after=["b"])], {}, r"'a': `after` names unknown node 'b'"),
        ([_node("a", max_restarts="3")], {}, r"'a': `max_restarts` must be an integer, got str"),
        ([_node("a", required=1)], {}, r"'a': `required` must be true or false, got int"),
        (
            [_node("a", realtime_priority=100)],
            {},
            r"'a': `realtime_priority` must be 0 \(normal scheduling\) or a SCHED_FIFO "
            r"priority 1–99, got 100",
        ),
        ([_node("a", realtime_priority=1.5)], {}, r"'a': `realtime_priority` must be an integer"),
        ([_node("a", nice=-21)], {}, r"'a': `nice` must be in -20–19, got -21"),
        ([_node("a", restart="sometimes")], {}, r"'a': `restart` must be one of"),
        ([_node("a", readiness_timeout_s=0)], {}, r"'a': `readiness_timeout_s` must be a finite"),
        (
            [_node("a", backoff_initial_s=2.0, backoff_max_s=1.0)],
            {},
            r"'a': `backoff_max_s` must be finite and >= `backoff_initial_s`",
        ),
        ([_node("a", module="json")], {}, r"'a': `birdie/module/command` exactly one of"),
        ([{"name": "a"}], {}, r"'a': `birdie/module/command` exactly one of .* got none"),
        ([{"command": ["true"]}], {}, r"#1: `name` is required"),
        ([_node("a b")], {}, r"'a b': `name`: node name 'a b' is not a valid key part"),
        ([_node("a", env={"N": 1})], {}, r"'a': `env` value of N must be a string"),
        ([_node("a", env={"BIRDIE_NODE_NAME": "x"})], {}, r"'a': `env` must not set"),
        ([_node("a", args=["${NO_SUCH_VAR_HERE}"])], {}, r"'a': `args` uses \$\{NO_SUCH_VAR"),
        ([{"name": "a", "command": ["no-such-program-x"]}], {}, r"'a': `command` program"),
        ([_node("a")], {"rooter": "x"}, r"\[launch\]: `rooter` is not a known field"),
        ([_node("a")], {"router": "localhost"}, r"\[launch\]: `router` must be an endpoint"),
        (
            [_node("a")],
            {"cpu_dma_latency_us": -1},
            r"\[launch\]: `cpu_dma_latency_us` must be an integer number of µs in \[0, ",
        ),
        (
            [_node("a")],
            {"cpu_dma_latency_us": 1.5},
            r"\[launch\]: `cpu_dma_latency_us` must be an integer",
        ),
        ([], {}, r"top level: `node` the launch file has no \[\[node\]\] tables"),
    ],
)
def test_bad_launch_files_give_one_error_naming_file_node_and_field(
    tmp_path: Path, nodes: list[dict], launch: dict, expected: str
) -> None:
    """Each kind of bad launch file raises one LaunchFileError that names the file, the
    node and the field, and says what is allowed."""
    path = tmp_path / "bad.toml"
    path.write_text(launch_text(nodes, **launch))
    with pytest.raises(LaunchFileError, match=f"^{path}: .*" + expected):
        load_launch_file(path)


def test_unreadable_and_malformed_files_are_clear_errors(tmp_path: Path) -> None:
    """A missing file and invalid TOML both name the file."""
    with pytest.raises(LaunchFileError, match="cannot read the launch file"):
        load_launch_file(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[node]\nname = 1\n")
    with pytest.raises(LaunchFileError, match=f"^{bad}: not valid TOML"):
        load_launch_file(bad)


def test_node_spec_checks_its_own_fields() -> None:
    """NodeSpec built in code validates like a launch file (field named, range given)."""
    with pytest.raises(LaunchError, match="`max_restarts` must be >= 0"):
        NodeSpec(name="n", argv=("true",), program="true", max_restarts=-1)
    with pytest.raises(LaunchError, match="`params` must be JSON-representable"):
        NodeSpec(name="n", argv=("true",), program="true", params={"x": float("nan")})


def test_bad_launch_file_starts_no_process(tmp_path: Path) -> None:
    """`birdie launch` on a file with a dependency cycle prints one error line naming the
    file, node and field, exits 1, and none of its (otherwise valid) nodes ever starts."""
    events = tmp_path / "events"
    path = tmp_path / "cycle.toml"
    path.write_text(
        launch_text(
            [
                fake_node("ok", events),
                fake_node("x", events, after=["y"]),
                fake_node("y", events, after=["x"]),
            ]
        )
    )
    done = subprocess.run(
        birdie_argv("launch", str(path)), capture_output=True, text=True, timeout=30
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        f"birdie launch: error: {path}: [[node]] 'x': `after` forms a dependency cycle: x -> y -> x"
    ]
    assert not events.exists()


@pytest.mark.parametrize("path", sorted(FILES.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_launch_files_are_valid(path: Path) -> None:
    """Every launch file shipped in birdie/launch/files validates."""
    assert load_launch_file(path).nodes
