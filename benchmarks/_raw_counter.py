"""Peer of the recorder benchmark: a raw zenoh-python subscriber that only counts.

``python -m birdie.benchmarks._raw_counter ENDPOINT`` prints "count rate_per_s" at the end marker.
"""

from __future__ import annotations

import sys
import time

import zenoh

from birdie.benchmarks._recorder_source import KEY
from birdie.bus.session import SessionOptions, open_session


def main() -> int:
    with open_session(SessionOptions(connect=(sys.argv[1],))) as session:
        sub = session.declare_subscriber(KEY, zenoh.handlers.FifoChannel(200_000))
        end = session.declare_subscriber(KEY + "/end", zenoh.handlers.FifoChannel(4))
        count, first, last = 0, 0.0, 0.0
        finished = False
        while True:
            sample = sub.try_recv()
            if sample is not None:
                now = time.perf_counter()
                first = first or now
                last = now
                count += 1
                continue
            if finished:
                break
            if end.try_recv() is not None:
                finished = True
                continue
            time.sleep(0.0002)
        rate = (count - 1) / (last - first) if count > 1 else 0.0
        print(f"{count} {rate:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
