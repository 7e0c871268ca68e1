"""``birdie experiment NAME``: the paper's experiments.

``portfolio``, ``exploration`` and ``toy-badminton`` need no rig and live in
``birdie.learning.experiments``; ``wam-badminton`` learns the hit in the rig
(:mod:`birdie.harness.wam_badminton`), so the command is registered here, above both.

    birdie experiment wam-badminton [--gammas -1,0,0.5,1,2,5] [--seeds 3] [--rollouts 35]
        [--iterations 150] [--serve-mode fixed|random] [--reward paper|tradeoff] [--noise]
        [--algorithm ppo] [--start demo|default|FILE] [--eval-serves 500] [--jobs J]
        [--ray ADDRESS|local] [--quick] [--resume] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from birdie.harness.errors import HarnessError
from birdie.learning.experiments import cli as paper_cli

NAMES = (*paper_cli.NAMES, "wam-badminton")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The experiments' options (the paper's toys take the first block)."""
    parser.add_argument("name", choices=NAMES, help="which of the paper's experiments")
    parser.add_argument("--out", type=Path, default=Path("experiments"), help="output directory")
    parser.add_argument("--seeds", type=int, default=None, help="seeds (10; wam-badminton 3)")
    parser.add_argument(
        "--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (2)"
    )
    parser.add_argument("--iterations", type=int, default=None, help="learning iterations")
    parser.add_argument("--methods", default=None, help="portfolio only: comma-separated methods")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    wam = parser.add_argument_group("wam-badminton")
    wam.add_argument("--gammas", default=None, help="comma-separated γ (-1,0,0.5,1,2,5)")
    wam.add_argument("--rollouts", type=int, default=35, help="rollouts per iteration (35)")
    wam.add_argument("--serve-mode", default="fixed", help="fixed (the paper's) or random")
    wam.add_argument("--reward", default="paper", help="paper or tradeoff")
    wam.add_argument("--noise", action="store_true", help="the rig's unobservable noise on")
    wam.add_argument("--algorithm", default="ppo", help="ppo (the paper's), pg, npg, reps, rwr")
    wam.add_argument("--start", default="demo", help="demo, default or a policy file")
    wam.add_argument("--eval-serves", type=int, default=500, help="mean-action serves per run")
    wam.add_argument("--ray", default=None, help="run on a Ray cluster (ADDRESS, or local)")
    wam.add_argument("--quick", action="store_true", help="a tiny sweep (under a minute)")
    wam.add_argument("--resume", action="store_true", help="continue the runs in DIR")


def run(args: argparse.Namespace) -> int:
    """Run the chosen experiment."""
    if args.name != "wam-badminton":
        args.seeds = 10 if args.seeds is None else args.seeds
        return paper_cli.run(args)
    from birdie.harness.learn import LearnSettings
    from birdie.harness.wam_badminton import PAPER_GAMMAS, SweepSettings, quick_settings, run_sweep

    try:
        gammas = (
            PAPER_GAMMAS
            if args.gammas is None
            else tuple(float(g) for g in args.gammas.split(",") if g.strip())
        )
    except ValueError as error:
        raise HarnessError(
            f"--gammas must be comma-separated numbers, got {args.gammas!r}"
        ) from error
    base = LearnSettings(
        algorithm=args.algorithm,
        start=args.start,
        rollouts_per_iteration=args.rollouts,
        iterations=150 if args.iterations is None else args.iterations,
        reward=args.reward,
        serve_mode=args.serve_mode,
        noise=args.noise,
    )
    if args.quick:
        sweep = quick_settings(base)
    else:
        sweep = SweepSettings(
            gammas=gammas,
            seeds=3 if args.seeds is None else args.seeds,
            base=base,
            eval_serves=args.eval_serves,
            jobs=args.jobs,
        )
    if args.ray is not None:
        from dataclasses import replace

        sweep = replace(sweep, ray=args.ray)
    data = run_sweep(sweep, args.out, resume=args.resume, progress=not args.no_progress)
    for entry in data["results"]:
        final = entry["final"]
        print(
            f"γ={entry['gamma']:<5g} seed {entry['seed']}: E[R] {final['mean_return']:.3f},"
            f" Var[R] {final['var_return']:.4f}, returned {final['return_rate']:.1%} of"
            f" {final['serves']}, v_hit {final['racket_speed_at_hit']:.2f} m/s"
        )
    print(
        f"wam-badminton: {data['wall_s']:.1f} s; wrote {args.out / 'wam_badminton.json'} and"
        f" {args.out / 'wam_badminton.png'}"
    )
    return 0
