"""Which birdie nodes hold a liveliness token, as seen by one Zenoh session.

The launcher's readiness check: a node is ready once its token ``birdie/node/<name>``
appears *after* the process was spawned. Comparing times, not just presence, means a token
left by an earlier instance (or an unrelated process of the same name) never passes for the
new one. The subscriber uses ``history=True``, so tokens present before it was declared are
reported too.
"""

from __future__ import annotations

import threading
import time

import zenoh

from birdie.bus import keys


class LivelinessWatch:
    """Tracks the appearance and disappearance of node tokens (a context manager).

    session: the Zenoh session to watch through (the launcher's router session, or a peer).
    """

    def __init__(self, session: zenoh.Session) -> None:
        self._lock = threading.Lock()
        self._appeared: dict[str, float] = {}
        self._vanished: dict[str, float] = {}
        self._subscriber = session.liveliness().declare_subscriber(
            keys.NODES_LIVELINESS, self._on_sample, history=True
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            name = keys.node_name_from_liveliness(str(sample.key_expr))
        except ValueError:
            return
        now = time.monotonic()
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._appeared[name] = now
            else:
                self._vanished[name] = now

    def alive(self, name: str) -> bool:
        """Whether node ``name``'s token is currently present."""
        with self._lock:
            appeared = self._appeared.get(name)
            return appeared is not None and appeared > self._vanished.get(name, -1.0)

    def appeared_since(self, name: str, since: float) -> bool:
        """Whether the token is present and appeared at or after ``since`` (monotonic [s])."""
        with self._lock:
            appeared = self._appeared.get(name)
            return (
                appeared is not None
                and appeared >= since
                and appeared > self._vanished.get(name, -1.0)
            )

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._subscriber.undeclare()

    def __enter__(self) -> LivelinessWatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
