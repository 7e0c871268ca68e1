"""``birdie bench``: discovery and a quick run of the in-process benchmarks through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import birdie.benchmarks as package
from birdie.benchmarks.cli import discover
from tests.conftest import run_birdie


def test_every_benchmark_module_is_discovered() -> None:
    """Each public module of birdie.benchmarks (not ``_helpers``, not the CLI) is a
    benchmark with a NAME and a run(), so none is silently left out of ``birdie bench``."""
    modules = {
        p.stem for p in Path(package.__path__[0]).glob("*.py") if not p.stem.startswith("_")
    } - {"cli"}
    found = discover()
    assert {m.__name__.rsplit(".", 1)[1] for m in found.values()} == modules
    for module in found.values():
        assert module.__doc__, f"{module.__name__} needs a docstring (birdie bench --list)"


def test_quick_run_prints_and_writes_measured_figures(tmp_path: Path) -> None:
    """``birdie bench --quick promp safety_filter simrig_physics -o F`` prints one JSON
    object equal to F, with figures each benchmark measured next to its peer: a ProMP
    speed-up over movement_primitives with matching results, every filter cycle accepted,
    a real-time factor above 1."""
    out = tmp_path / "bench.json"
    names = ("promp", "safety_filter", "simrig_physics")
    done = run_birdie("bench", "--quick", *names, "-o", str(out), timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    stdout = done.stdout
    printed = json.loads(stdout)
    assert printed == json.loads(out.read_text())
    assert printed["quick"] is True
    assert printed["git_revision"] != "" and printed["cpus"] >= 1
    results = printed["results"]
    assert set(results) == {"promp", "safety_filter", "simrig_physics"}
    for result in results.values():
        before, after = result["load_average_1min_around"]
        assert before >= 0 and after >= 0
    promp = results["promp"]
    assert promp["speedup_p50"] > 0 and promp["max_abs_diff_rad"] < 1e-9
    assert promp["ours"]["p50_us"] > 0 and promp["theirs"]["p50_us"] > 0
    step = results["safety_filter"]["filter_step"]
    assert step["accepted"] == results["safety_filter"]["cycles"] and step["rejected"] == 0
    assert 0 < step["p50_us"] <= step["p99_us"]
    # The per-cycle minimum over three passes can only be at or below the first pass.
    work = results["safety_filter"]["work"]
    assert work["passes"] == 3
    assert 0 < work["p50_us"] <= step["p50_us"] and work["p99_us"] <= step["p99_us"]
    assert results["safety_filter"]["busy_python_same_median"]["p50_us"] > 0
    assert results["simrig_physics"]["rig_step_rtf"] > 1.0
