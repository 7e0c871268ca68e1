"""Golden serve-by-serve outcomes of lockstep rallies: extract, compare, re-baseline.

A lockstep rally is deterministic (same seed, same commands, same outcome however loaded
the machine), so its per-serve outcome and reward are fixed by the code. The golden files
in ``tests/golden/`` hold them; a change of behaviour shows up as a difference there.

Re-baseline after an intended change of behaviour (a new default policy, a new reward):
run the golden tests with ``BIRDIE_REBASELINE=1`` — each writes its file from the run
instead of comparing — and commit the files, saying why in the commit message::

    BIRDIE_REBASELINE=1 .venv/bin/pytest tests/integration/test_rally.py \
        tests/integration/test_rally_golden.py -m "integration or slow" -k golden
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from birdie.bus import keys
from birdie.bus.schemas.birdie_pb2 import Episode, Outcome, ServeOutcome

GOLDEN_DIR = Path(__file__).resolve().parents[1] / "golden"
REBASELINE_ENV = "BIRDIE_REBASELINE"
#: Relative and absolute tolerance of the floats. On one machine a lockstep rally repeats
#: bit for bit; the margin absorbs another CPU's or BLAS build's last bits.
REL_TOL, ABS_TOL = 1e-6, 1e-9


def _vec(v: Any) -> list[float]:
    return [v.x, v.y, v.z]


def serve_outcomes(mcap: Path) -> list[dict[str, Any]]:
    """Per serve of a rally's recording, in serve order: the rig's outcome, landing point
    [m], closest approach [m] and racket speed at the hit [m/s], and the controller's
    episode reward and hit time [s]."""
    truth: dict[int, ServeOutcome] = {}
    episodes: dict[int, Episode] = {}
    with mcap.open("rb") as stream:
        topics = [keys.SIMRIG_TRUTH_OUTCOME, keys.EPISODE]
        for _, channel, record in make_reader(stream).iter_messages(topics=topics):
            if channel.topic == keys.SIMRIG_TRUTH_OUTCOME:
                message = ServeOutcome()
                message.ParseFromString(record.data)
                truth[message.serve_id] = message
            else:
                episode = Episode()
                episode.ParseFromString(record.data)
                episodes[episode.serve_id] = episode
    serves = []
    for serve_id in sorted(truth):
        outcome, episode = truth[serve_id], episodes.get(serve_id)
        serves.append(
            {
                "serve_id": serve_id,
                "outcome": Outcome.Name(outcome.outcome),
                "landing_point": _vec(outcome.landing_point),
                "min_distance_m": outcome.min_distance_m,
                "racket_speed_at_hit": outcome.racket_speed_at_hit,
                "reward": episode.reward if episode is not None else None,
                "hit_time_s": episode.hit_time_s if episode is not None else None,
            }
        )
    return serves


def _differences(name: str, want: Any, got: Any, path: str = "") -> list[str]:
    if isinstance(want, dict) and isinstance(got, dict):
        if set(want) != set(got):
            return [f"{name}{path}: fields {sorted(got)} instead of {sorted(want)}"]
        return [d for k in want for d in _differences(name, want[k], got[k], f"{path}.{k}")]
    if isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            return [f"{name}{path}: {len(got)} items instead of {len(want)}"]
        return [d for i, (w, g) in enumerate(zip(want, got, strict=True)) for d in _differences(name, w, g, f"{path}[{i}]")]  # fmt: skip
    if isinstance(want, float) and isinstance(got, float | int):
        if math.isclose(want, got, rel_tol=REL_TOL, abs_tol=ABS_TOL):
            return []
    elif want == got:
        return []
    return [f"{name}{path}: {got!r} instead of {want!r}"]


def check_golden(name: str, serves: list[dict[str, Any]]) -> None:
    """Compare ``serves`` with ``tests/golden/<name>.json`` (AssertionError listing every
    difference); with ``$BIRDIE_REBASELINE`` set, write the file instead."""
    path = GOLDEN_DIR / f"{name}.json"
    if os.environ.get(REBASELINE_ENV):
        GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"serves": serves}, indent=1) + "\n", encoding="utf-8")
        return
    assert path.exists(), f"{path} is missing: run with {REBASELINE_ENV}=1 to write it"
    want = json.loads(path.read_text(encoding="utf-8"))["serves"]
    differences = _differences(name, want, serves)
    assert not differences, (
        "the rally's serves differ from the golden outcomes (re-baseline with "
        f"{REBASELINE_ENV}=1 only for an intended change):\n" + "\n".join(differences)
    )
