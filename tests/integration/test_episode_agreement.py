"""The in-process episode agrees with the lockstep bus: the same policy with the mean action
on the same serves returns the same shuttles, serve by serve (this also guards against
speed-ups of the episode that change the physics)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from birdie.control.default_policy import default_policy, default_stroke
from birdie.harness.episode import EpisodeConfig, EpisodeRunner
from birdie.simrig.config import RigConfig, ServeConfig
from tests.conftest import run_birdie


def agreement(out: Path, *, serves: int, seed: int, mode: str) -> tuple[list[bool], list[bool]]:
    """Serve-by-serve `returned` of a lockstep `birdie rally` and of the in-process episode
    (the rig's sequential serves of ``seed``), both with the shipped policy's mean action."""
    done = run_birdie(
        "rally",
        "--serves",
        str(serves),
        "--seed",
        str(seed),
        "--lockstep",
        "--serve-mode",
        mode,
        "--out",
        str(out),
        timeout=60 + 25 * serves,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    bus = [s["returned"] for s in json.loads((out / "rally.json").read_text())["per_serve"]]
    config = EpisodeConfig(rig=RigConfig(seed=seed, serve=ServeConfig(mode=mode)))
    runner = EpisodeRunner(config, promp=default_stroke())
    policy = default_policy().theta
    local = [runner.play(policy).returned for _ in range(serves)]
    return bus, local


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.timeout(600)
def test_three_fixed_serves_agree_with_the_bus(tmp_path) -> None:
    """Three fixed serves: the lockstep rally and the in-process episode return the same."""
    bus, local = agreement(tmp_path, serves=3, seed=2, mode="fixed")
    assert bus == local


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.timeout(5400)
def test_two_hundred_random_serves_agree_with_the_bus(tmp_path) -> None:
    """200 random serves of rig seed 7 (no fit, tuning or training uses it): return rates
    within 3 points, serve-by-serve agreement ≥ 95 % (printed with both rates)."""
    bus, local = agreement(tmp_path, serves=200, seed=7, mode="random")
    same = sum(a == b for a, b in zip(bus, local, strict=True)) / len(bus)
    rates = sum(bus) / len(bus), sum(local) / len(local)
    print(f"agreement {same:.3f}, bus {rates[0]:.3f}, in process {rates[1]:.3f}")
    assert abs(rates[0] - rates[1]) <= 0.03, rates
    assert same >= 0.95, same
