"""``birdie learn``: risk-sensitive policy search on the WAM in process (or from a log).

    birdie learn --algorithm ppo --gamma 1 --start demo --rollouts-per-iteration 35 \\
        --iterations 150 --seed 0 --out out/learn [--jobs 2] [--resume]

writes ``DIR/learn.json``, ``DIR/policy.json`` (with its stroke), ``DIR/learn.png`` and a
checkpoint each iteration (:mod:`birdie.harness.learn`). A progress bar goes to stderr.

    birdie learn --from F.mcap --start FILE --algorithm ... --gamma ... --batch N --seed S --out DIR

feeds the Episodes of a ``birdie rally --learn`` log, in their order, through the learner
node's own learner (with the algorithm options ``birdie rally --learn`` gives it) (:class:`birdie.learning.episode_learner.EpisodeLearner`) and writes
each policy it publishes to ``DIR/policies/v<version>.pb`` and the last to
``DIR/policy.json``.

Bad settings (an unknown algorithm, |γ| > 1000, a missing or mismatched start file, an
output directory that cannot be written) stop it before any rollout with a one-line error.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from birdie.harness.errors import HarnessError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``birdie learn``."""
    parser.add_argument("--algorithm", default="ppo", help="ppo, pg, npg, reps or rwr (ppo)")
    parser.add_argument("--gamma", type=float, default=0.0, help="risk factor γ (0: neutral)")
    parser.add_argument(
        "--start", default="demo", help="demo, default or a policy file (default: demo)"
    )
    parser.add_argument("--rollouts-per-iteration", type=int, default=35)
    parser.add_argument("--iterations", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/learn"))
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--resume", action="store_true", help="continue from DIR's checkpoint")
    parser.add_argument("--reward", default="paper", help="paper or tradeoff (default paper)")
    parser.add_argument("--serve-mode", default="random", help="random or fixed (random)")
    parser.add_argument(
        "--noise", action="store_true", help="the rig's unobservable system noise on"
    )
    parser.add_argument("--features", type=int, default=50, help="demo start: RFF count (50)")
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an option of the algorithm's class, e.g. kl_bound=0.5 (repeatable)",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=0,
        help="every K iterations and after the last, the mean action on evaluation serves (0: off)",
    )
    parser.add_argument("--eval-serves", type=int, default=50, help="serves per evaluation (50)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--from", dest="log", type=Path, default=None, help="learn from a log")
    parser.add_argument("--batch", type=int, default=35, help="--from: episodes per update")


def run(args: argparse.Namespace) -> int:
    """Run the learning (or the replay of a log) and say where the files went."""
    if args.log is not None:
        return _from_log(args)
    from birdie.harness.learn import LearningRun, LearnSettings

    settings = LearnSettings(
        algorithm=args.algorithm,
        gamma=args.gamma,
        start=args.start,
        rollouts_per_iteration=args.rollouts_per_iteration,
        iterations=args.iterations,
        seed=args.seed,
        reward=args.reward,
        serve_mode=args.serve_mode,
        noise=args.noise,
        n_features=args.features,
        jobs=args.jobs,
        options=parse_options(args.option),
        eval_every=args.eval_every,
        eval_serves=args.eval_serves,
    )
    if settings.start not in ("demo", "default"):
        from birdie.harness.policy_file import check_policy_file

        check_policy_file(settings.start)
    report = LearningRun(settings, args.out, resume=args.resume).run(progress=not args.no_progress)
    last = report["iterations"][-1]
    evaluated = (
        f", mean action {last['evaluation']['return_rate']:.1%} of"
        f" {last['evaluation']['serves']} evaluation serves"
        if "evaluation" in last
        else ""
    )
    print(
        f"learn: {report['algorithm']} γ={report['gamma']:g} from {report['start']}, "
        f"{last['rollouts']} rollouts: last batch returned {last['return_rate']:.1%}, "
        f"mean R {last['mean_return']:.3f}{evaluated}; wrote {args.out / 'learn.json'}, "
        f"{args.out / 'policy.json'}, {args.out / 'learn.png'}"
    )
    return 0


def parse_options(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings as {name: number}; raises HarnessError naming a bad one."""
    options = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.isidentifier():
                raise ValueError(item)
            options[name] = float(value)
        except ValueError as error:
            raise HarnessError(f"--option must be NAME=NUMBER, got {item!r}") from error
    return options


def _from_log(args: argparse.Namespace) -> int:
    from birdie.harness.learn import ALGORITHM_OPTIONS, check_writable
    from birdie.harness.policy_file import load_policy_file
    from birdie.learning.episode_learner import policies_from_log
    from birdie.learning.policy import ContextualGaussianPolicy

    if args.start in ("demo", "default"):
        raise HarnessError("--from needs --start FILE: the policy the live learner started from")
    if not args.log.is_file():
        raise HarnessError(f"log {args.log} does not exist")
    if args.algorithm not in ALGORITHM_OPTIONS:
        raise HarnessError(
            f"unknown algorithm {args.algorithm!r}; choose one of {sorted(ALGORITHM_OPTIONS)}"
        )
    start = load_policy_file(args.start).policy
    check_writable(args.out)
    policies = policies_from_log(
        args.log,
        start,
        algorithm=args.algorithm,
        gamma=args.gamma,
        batch=args.batch,
        seed=args.seed,
        options=ALGORITHM_OPTIONS[args.algorithm],
    )
    out: Path = args.out
    (out / "policies").mkdir(parents=True, exist_ok=True)
    for message in policies:
        (out / "policies" / f"v{message.version}.pb").write_bytes(message.SerializeToString())
    if policies:
        ContextualGaussianPolicy.from_proto(policies[-1]).save(out / "policy.json")
    print(
        json.dumps(
            {"log": str(args.log), "policies": len(policies), "out": str(out)}, ensure_ascii=False
        )
    )
    return 0
