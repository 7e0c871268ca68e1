"""``birdie compare``: two policies on the same serves, paired, with McNemar's exact test.

    birdie compare out/learn/policy.json [--against default] [--serves 200] [--seed 21]
        [--bus] [--jobs 2] [--noise] [--out DIR]

In process (the default) both policies play the mean action on the same serves of the
evaluation stream of ``seed`` (which no learning run draws from), through
:mod:`birdie.harness.compare`. With ``--bus`` each plays a lockstep rally,
``birdie rally --policy P --lockstep --serves N --seed S`` on a free loopback port, one
after the other: the serve machine draws serve k of rig seed S whatever the arm does, so
serve k is the same serve in both rallies, and their ``per_serve`` outcomes pair by serve. Writes
``DIR/compare.json`` (and each rally's output under ``DIR/first``, ``DIR/second``) and
prints it: both return rates, the discordant pairs and the p-value.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from birdie.bus.session import free_loopback_port
from birdie.harness.compare import mcnemar, returned
from birdie.harness.episode import EpisodeConfig
from birdie.harness.errors import HarnessError
from birdie.harness.policy_file import check_policy_file
from birdie.harness.rollouts import EVALUATION, rollout_seed
from birdie.harness.start_policy import make_start
from birdie.launch.errors import LaunchError
from birdie.launch.outdir import prepare_output_dir

#: The policies a name stands for, besides a file: the shipped IK baseline, and (in
#: process) the demonstrations' start, its mean hit for every serve.
NAMED = ("default", "demo")
#: Default time a --bus rally may take: lockstep runs at 0.06–0.37× real time here
#: (loaded or quiet), a serve every 4 s of rig time.
BUS_SECONDS_PER_SERVE = 120.0
BUS_SETUP_S = 300.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "policy", help="a policy file, default (the shipped IK baseline) or demo (in process)"
    )
    parser.add_argument("--against", default="default", help="the other policy (default)")
    parser.add_argument("--serves", type=int, default=200, help="serves per policy (200)")
    parser.add_argument("--seed", type=int, default=21, help="evaluation (or rig) seed (21)")
    parser.add_argument("--bus", action="store_true", help="play lockstep rallies, not in process")
    parser.add_argument("--noise", action="store_true", help="in process: system noise on")
    parser.add_argument("--jobs", type=int, default=1, help="in process: worker processes")
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"--bus: per rally [s] (default {BUS_SECONDS_PER_SERVE:g} s a serve + {BUS_SETUP_S:g} s)",
    )


def _check(args: argparse.Namespace) -> None:
    if args.serves < 1:
        raise LaunchError(f"`--serves` must be ≥ 1, got {args.serves}")
    if args.jobs < 1:
        raise LaunchError(f"`--jobs` must be ≥ 1, got {args.jobs}")
    if args.bus and args.noise:
        raise LaunchError("`--noise` is for in-process comparisons; the rally's rig sets its own")
    if args.bus and "demo" in (args.policy, args.against):
        raise LaunchError("`demo` is for in-process comparisons; --bus takes policy files")
    for policy in (args.policy, args.against):
        if policy not in NAMED:
            try:
                check_policy_file(policy)
            except HarnessError as error:
                raise LaunchError(str(error)) from error


def in_process(args: argparse.Namespace) -> dict[str, Any]:
    """Both policies' mean action on the evaluation stream's serves, in process."""
    seeds = [rollout_seed(args.seed, EVALUATION, i) for i in range(args.serves)]
    base = EpisodeConfig()
    outcomes = [
        returned(make_start(p, base, seed=0), seeds, noise=args.noise, jobs=args.jobs)
        for p in (args.policy, args.against)
    ]
    return {"mode": "in-process", "stream": "evaluation", **mcnemar(*outcomes)}


def _rally(policy: str, out: Path, args: argparse.Namespace) -> list[bool]:
    """Serve-ordered return flags of one lockstep rally of ``policy``."""
    command = [sys.executable, "-m", "birdie.launch.cli", "rally", "--lockstep"]
    command += ["--serves", str(args.serves), "--seed", str(args.seed), "--out", str(out)]
    command += ["--router", f"tcp/127.0.0.1:{free_loopback_port()}"]
    if policy not in NAMED:
        command += ["--policy", policy]
    timeout = args.timeout
    if timeout is None:
        timeout = BUS_SETUP_S + BUS_SECONDS_PER_SERVE * args.serves
    command += ["--timeout", str(timeout)]
    finished = subprocess.run(command, check=False)
    report = out / "rally.json"
    if not report.exists():
        raise LaunchError(f"the rally of {policy} wrote no {report} (exit {finished.returncode})")
    result = json.loads(report.read_text())
    serves = sorted(result["per_serve"], key=lambda s: s["serve_id"])
    if finished.returncode != 0 or len(serves) != args.serves:
        raise LaunchError(
            f"the rally of {policy} played {len(serves)} of {args.serves} serves"
            f" (exit {finished.returncode}); see {out}"
        )
    return [bool(s["returned"]) for s in serves]


def on_the_bus(args: argparse.Namespace) -> dict[str, Any]:
    """Both policies in lockstep rallies of the same rig seed, paired by serve."""
    first = _rally(args.policy, args.out / "first", args)
    second = _rally(args.against, args.out / "second", args)
    return {"mode": "bus-lockstep", "rig_seed": args.seed, **mcnemar(first, second)}


def run(args: argparse.Namespace) -> int:
    try:
        _check(args)
        prepare_output_dir(args.out)
        result = on_the_bus(args) if args.bus else in_process(args)
    except (LaunchError, HarnessError, OSError) as error:
        print(f"birdie compare: {error}", file=sys.stderr)
        return 2
    result = {"policy": args.policy, "against": args.against, "seed": args.seed, **result}
    (args.out / "compare.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return 0
