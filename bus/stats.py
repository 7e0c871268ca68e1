"""The one percentile summary of a sample (latencies, errors, loop lateness)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def percentile_summary(
    values: Iterable[float] | np.ndarray,
    percentiles: Sequence[float] = (50, 99),
    *,
    unit: str = "",
    prefix: str = "",
    digits: int | None = None,
    maximum: bool = False,
    count: bool = True,
    empty: float | None = None,
) -> dict[str, float | int | None]:
    """Percentiles of the finite values, as ``{"p50": ..., "p99": ..., "n": ...}``.

    values: the sample (any iterable of numbers; NaN and ±inf are left out).
    percentiles: which, in [0, 100]; key ``p<q>`` (``p99.9`` for 99.9).
    unit: appended to each value's key (``"us"`` → ``p50_us``); prefix: put before it
        (``"cpu_"`` → ``cpu_p50_us``).
    digits: round each value to this many decimals (None: as computed).
    maximum: add ``max`` (the largest finite value); count: add ``n`` (finite values).
    empty: each value's entry when no value is finite.
    """
    array = np.asarray(values if isinstance(values, np.ndarray) else list(values), dtype=float)
    array = array[np.isfinite(array)]
    suffix = f"_{unit}" if unit else ""
    names = [f"{prefix}p{q:g}{suffix}" for q in percentiles]
    if maximum:
        names.append(f"{prefix}max{suffix}")
    if array.size:
        found = [float(v) for v in np.percentile(array, list(percentiles))]
        if maximum:
            found.append(float(array.max()))
        if digits is not None:
            found = [round(v, digits) for v in found]
    else:
        found = [empty] * len(names)
    out: dict[str, float | int | None] = dict(zip(names, found, strict=True))
    if count:
        out["n"] = int(array.size)
    return out
