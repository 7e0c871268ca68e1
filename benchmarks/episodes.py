"""In-process learning episodes per second per core, beside the bare rig physics of the same serves.

The episode (:mod:`birdie.harness.episode`: simulated cameras and triangulation, the
estimator, the stroke planner, the driver's safety filter, the rig) plays seeded serves of
the shipped policy with the mean action; per core is per CPU second of this process. The
per-stage breakdown is the episode's own accounting (``EpisodeRunner.stage_seconds``), per
episode. Peers on the same serves, in the same run:

* ``rig_physics``: the rig alone — ``Rig.step`` with the arm held, for as many ticks as
  the episode moved the arm, and the rest of the serve at rest (``Rig.step_at_rest``);
  the floor any episode on this rig pays;
* ``rig_every_tick``: ``Rig.step`` for every tick from launch to landing, the arm held —
  what the physics alone costs without the episode's cuts;
* ``pool_2_jobs``: the same episodes on the rollout pool with two worker processes
  (wall clock; the figure a learning run with ``--jobs 2`` gets).
"""

from __future__ import annotations

import time

import numpy as np

from birdie.control.default_policy import default_policy, default_stroke
from birdie.harness.episode import STAGES, EpisodeConfig, EpisodeRunner
from birdie.harness.rollouts import EVALUATION, RolloutPool, play_one, rollout_seed
from birdie.simrig.rig import Rig, ServoCommand

NAME = "episodes"
GOAL_PER_CORE = 12.0
GOAL_TWO_JOBS = 20.0


def run(*, quick: bool) -> dict:
    """Episodes per second per core, the stage breakdown, and the physics peers."""
    n = 6 if quick else 40
    seeds = [rollout_seed(0, EVALUATION, i) for i in range(n)]
    config = EpisodeConfig()
    policy = default_policy().policy
    runner = EpisodeRunner(config, promp=default_stroke())
    play_one(runner, policy, rollout_seed(1, 0, 0), mean_action=True)  # warm the kernels
    runner.stage_seconds = dict.fromkeys(STAGES, 0.0)
    wall, cpu = time.perf_counter(), time.process_time()
    results = [play_one(runner, policy, s, mean_action=True) for s in seeds]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    ticks = [r.ticks for r in results]

    rig = Rig(config.rig)
    rest = runner.rest_position
    serve_ticks = []
    physics_cpu = every_tick_cpu = 0.0
    for seed, moving in zip(seeds, ticks, strict=True):
        rig.reseed(seed)
        rig.reset(arm_position=rest, clock_s=0.0)
        hold = ServoCommand.hold(rest)
        count = 0
        while not rig.done:
            rig.step(hold)
            count += 1
        serve_ticks.append(count)
        rig.reseed(seed)
        rig.reset(arm_position=rest, clock_s=0.0)
        start = time.process_time()
        for _ in range(count - moving):
            rig.step_at_rest()
        for _ in range(moving):
            rig.step(hold)
        physics_cpu += time.process_time() - start
        rig.reseed(seed)
        rig.reset(arm_position=rest, clock_s=0.0)
        start = time.process_time()
        for _ in range(count):
            rig.step(hold)
        every_tick_cpu += time.process_time() - start

    with RolloutPool(config, default_stroke(), jobs=2) as pool:
        pool.play(policy, seeds[:2], mean_action=True)  # start and warm the workers
        start = time.perf_counter()
        pool_results = pool.play(policy, seeds * 2, mean_action=True)
        pool_wall = time.perf_counter() - start
    per_core = n / cpu
    two_jobs = len(pool_results) / pool_wall
    return {
        "episodes": n,
        "episodes_per_s_per_core": round(per_core, 2),
        "episodes_per_s_wall": round(n / wall, 2),
        "ms_per_episode_by_stage": {
            k: round(1e3 * v / n, 2) for k, v in runner.stage_seconds.items()
        },
        "ms_per_episode_other": round(1e3 * (wall - sum(runner.stage_seconds.values())) / n, 2),
        "moving_ticks_per_episode": float(np.median(ticks)),
        "ticks_per_serve": float(np.median(serve_ticks)),
        "returned": sum(r.returned for r in results),
        "peers": {
            "rig_physics_episodes_per_s_per_core": round(n / physics_cpu, 2),
            "rig_every_tick_episodes_per_s_per_core": round(n / every_tick_cpu, 2),
            "pool_2_jobs_episodes_per_s": round(two_jobs, 2),
        },
        "goal": {
            "per_core": GOAL_PER_CORE,
            "two_jobs": GOAL_TWO_JOBS,
            "met": bool(per_core >= GOAL_PER_CORE and two_jobs >= GOAL_TWO_JOBS),
        },
    }
