"""``birdie bench [NAME ...] [--quick]``: run benchmarks and print one JSON object.

Every module in ``birdie.benchmarks`` that defines ``NAME`` and
``run(*, quick: bool) -> dict`` is a benchmark; each result holds the measured figures
next to the peer it is compared with in the same run (medians, percentiles, ratios).
The report also says which revision ran (``git_revision``, "+dirty" when modified) and,
per benchmark, the 1-minute load average before and after it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import platform
import sys
import time
from types import ModuleType

import birdie.benchmarks as package
from birdie import BirdieError, __version__
from birdie.bus.provenance import git_revision


class BenchmarkError(BirdieError):
    """A benchmark was asked for that does not exist, or failed to run."""


def discover() -> dict[str, ModuleType]:
    """All benchmark modules by their NAME."""
    found: dict[str, ModuleType] = {}
    for info in pkgutil.iter_modules(package.__path__):
        if info.name.startswith("_") or info.name == "cli":
            continue
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        name = getattr(module, "NAME", None)
        if name is not None and callable(getattr(module, "run", None)):
            found[name] = module
    return found


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    parser.add_argument(
        "--quick", action="store_true", help="short runs (smoke test, noisy figures)"
    )
    parser.add_argument("--list", action="store_true", help="list benchmark names and exit")
    parser.add_argument("-o", "--output", help="also write the JSON to this file")


def run(args: argparse.Namespace) -> int:
    modules = discover()
    if args.list:
        for name, module in sorted(modules.items()):
            doc = (module.__doc__ or "").strip().splitlines()
            print(f"{name:<16} {doc[0] if doc else ''}")
        return 0
    names = args.names or sorted(modules)
    unknown = [n for n in names if n not in modules]
    if unknown:
        raise BenchmarkError(f"unknown benchmark(s) {unknown}; available: {sorted(modules)}")
    report: dict[str, object] = {
        "birdie": __version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "git_revision": git_revision(),
        "cpus": os.cpu_count(),
        "quick": bool(args.quick),
        "results": {},
    }
    for name in names:
        start = time.perf_counter()
        load_before = os.getloadavg()[0]
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        result = modules[name].run(quick=bool(args.quick))
        result["wall_s"] = round(time.perf_counter() - start, 2)
        # The 1-minute load average before and after: on a shared machine a figure says
        # little without it.
        result["load_average_1min_around"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
        report["results"][name] = result
    text = json.dumps(report, indent=2)
    print(text)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as handle:
            handle.write(text + "\n")
    return 0
