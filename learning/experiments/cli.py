"""``birdie experiment portfolio|exploration|toy-badminton [--out DIR] [--seeds N] [--jobs J]``.

Each experiment writes DIR/<name>.json (every number behind its figure) and DIR/<name>.png
(the paper's figure, regenerated), and prints a one-line summary.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

NAMES = ("portfolio", "exploration", "toy-badminton")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The experiment's options."""
    parser.add_argument("name", choices=NAMES, help="which of the paper's experiments")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("experiments"),
        help="output directory (default ./experiments)",
    )
    parser.add_argument(
        "--seeds", type=int, default=10, help="random seeds per setting (default 10)"
    )
    parser.add_argument(
        "--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (default 2)"
    )
    parser.add_argument(
        "--iterations", type=int, default=None, help="learning iterations (default: per experiment)"
    )
    parser.add_argument(
        "--methods",
        default=None,
        help="portfolio only: comma-separated methods among pg, npg, ppo, reps, rwr, npg-separated, "
        "npg-separated-crn (default: pg,npg,npg-separated,npg-separated-crn)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the chosen experiment and print where its files went."""
    from birdie.learning.errors import InvalidParameterError
    from birdie.learning.experiments import exploration, portfolio, toy_badminton

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    if args.methods is not None and args.name != "portfolio":
        raise InvalidParameterError("--methods applies to the portfolio experiment only")
    if args.name == "portfolio":
        methods = (
            portfolio.DEFAULT_METHODS if args.methods is None else tuple(args.methods.split(","))
        )
        data = portfolio.run(
            out,
            seeds=args.seeds,
            jobs=args.jobs,
            iterations=args.iterations or portfolio.DEFAULT_ITERATIONS,
            methods=methods,
            progress=progress,
        )
        for entry in data["results"]:
            print(
                f"γ={entry['gamma']:<5g} {entry['method']:<14} gap to optimum "
                f"{100 * entry['relative_gap']['mean']:.2f} % ± {100 * entry['relative_gap']['std']:.2f}, "
                f"L1 {entry['l1_to_optimum']['mean']:.3f}"
            )
        print(
            f"portfolio: {data['wall_s']:.1f} s; wrote {out / 'portfolio.json'} and {out / 'portfolio.png'}"
        )
    elif args.name == "exploration":
        data = exploration.run(out)
        for name, field in data["fields"].items():
            print(
                f"{name:<8} γ={field['gamma']:<4g} σ shrinks on {100 * field['fraction_sigma_shrinks']:.0f} % "
                f"of the grid, grows on {100 * field['fraction_sigma_grows']:.0f} %"
            )
        print(f"exploration: wrote {out / 'exploration.json'} and {out / 'exploration.png'}")
    else:
        data = toy_badminton.run(
            out,
            seeds=args.seeds,
            jobs=args.jobs,
            iterations=args.iterations or toy_badminton.DEFAULT_ITERATIONS,
            progress=progress,
        )
        print(
            f"toy-badminton: Spearman(speed, γ) = {data['spearman_velocity_gamma']:.3f}, smallest mean "
            f"undershoot for γ ≥ 10: {data['min_undershoot_gamma_ge_10']:.3f} m; {data['wall_s']:.1f} s; "
            f"wrote {out / 'toy_badminton.json'} and {out / 'toy_badminton.png'}"
        )
    return 0
