"""Shared plumbing of the paper's experiments: seeds in parallel, {mean, std} summaries, output files.

Trials run in worker processes started with "spawn" and one BLAS thread each: the arrays
here are small, and multi-threaded BLAS on a loaded 2-core machine costs more than it gains.
Each process also raises glibc's mmap threshold: the learners allocate many short-lived
arrays of a few hundred kB, which by default are mmap'ed and unmapped every time, and the
page faults then cost over ten times the arithmetic (measured: 0.34 ms vs 0.02 ms for one
(1000, 30) elementwise product).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from birdie.learning.errors import InvalidParameterError

_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


#: glibc mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_allocator() -> bool:
    """Keep arrays up to 64 MB on the heap (glibc only); returns whether it applied."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    return bool(mallopt(_M_MMAP_THRESHOLD, 64 << 20)) and bool(
        mallopt(_M_TRIM_THRESHOLD, 256 << 20)
    )


def summary(values: Sequence[float]) -> dict[str, float]:
    """{mean, std} over seeds (population std; 0 for one value)."""
    array = np.asarray(values, dtype=float)
    return {"mean": float(array.mean()), "std": float(array.std())}


def check_count(value: int, name: str) -> int:
    """Return `value` after checking it is an integer ≥ 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidParameterError(f"`{name}` must be an integer ≥ 1, got {value!r}")
    return value


def run_trials(
    trial: Callable[..., Any],
    tasks: Sequence[dict],
    *,
    jobs: int,
    description: str,
    progress: bool = True,
) -> list[Any]:
    """trial(**task) for every task, in order, on `jobs` worker processes, with a progress bar.

    trial: a module-level function (it is pickled to the workers). jobs: ≥ 1; 1 runs in this
    process.
    """
    check_count(jobs, "jobs")
    from tqdm import tqdm

    bar = tqdm(
        total=len(tasks), desc=description, disable=not progress, file=sys.stderr, leave=False
    )
    try:
        if jobs == 1:
            tune_allocator()
            results = []
            for task in tasks:
                results.append(trial(**task))
                bar.update()
            return results
        previous = {name: os.environ.get(name) for name in _BLAS_THREAD_VARIABLES}
        os.environ.update(dict.fromkeys(_BLAS_THREAD_VARIABLES, "1"))
        try:
            with ProcessPoolExecutor(
                max_workers=jobs, mp_context=get_context("spawn"), initializer=tune_allocator
            ) as pool:
                futures = [pool.submit(trial, **task) for task in tasks]
                for future in futures:
                    future.add_done_callback(lambda _: bar.update())
                return [future.result() for future in futures]
        finally:
            for name, value in previous.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
    finally:
        bar.close()


def write_json(path: Path, data: dict) -> Path:
    """Write `data` as indented JSON (numbers stay numbers; NaN is refused)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation of two equally long sequences (average ranks for ties)."""
    from scipy.stats import spearmanr

    value = spearmanr(np.asarray(x, dtype=float), np.asarray(y, dtype=float)).statistic
    return float(value) if math.isfinite(value) else 0.0
