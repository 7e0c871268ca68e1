"""Which frames of different cameras are triangulated together.

* :class:`FrameSynchronizer` (synchronised cameras, the default): groups per-camera items
  whose mid-exposure stamps lie within a tolerance (cameras deliver in order; a camera
  that has moved past a group, or a group older than ``max_wait_ns``, closes it
  incomplete).
* :class:`InterpolatingAssociator` (free-running cameras with phase offsets): each frame
  of a reference camera is paired with every other camera's candidates interpolated to
  its stamp between that camera's frames just before and just after, which costs up to
  one frame period of latency.

Both return :class:`SyncGroup` objects, oldest first; every reference (or, for the
synchroniser, every) frame ends up in exactly one group.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from birdie.drivers.camera.detect import DetectionResult
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.triangulate import PixelObservation

Item = TypeVar("Item")


@dataclass
class SyncGroup(Generic[Item]):
    """Per-camera items whose stamps lie within the tolerance of ``stamp_ns`` [ns].

    items: camera id -> item; stamps: camera id -> that item's stamp [ns];
    complete: every expected camera is present.
    """

    stamp_ns: int
    items: dict[str, Item] = field(default_factory=dict)
    stamps: dict[str, int] = field(default_factory=dict)
    complete: bool = False


class FrameSynchronizer(Generic[Item]):
    """Groups per-camera items by stamp; every item ends up in exactly one emitted group.

    camera_ids: the cameras expected in a complete group.
    tolerance_ns: largest stamp difference within a group [ns], >= 0.
    max_wait_ns: a group is closed, incomplete, once any camera delivers an item this much
        newer [ns] (a camera that stopped does not stall the others), > tolerance_ns.
    """

    def __init__(self, camera_ids: Sequence[str], *, tolerance_ns: int, max_wait_ns: int) -> None:
        if tolerance_ns < 0 or max_wait_ns <= tolerance_ns:
            raise CameraConfigError(
                f"synchronizer needs tolerance_ns >= 0 and max_wait_ns > tolerance_ns, "
                f"got {tolerance_ns} and {max_wait_ns}"
            )
        self.camera_ids = frozenset(camera_ids)
        self.tolerance_ns = tolerance_ns
        self.max_wait_ns = max_wait_ns
        self._pending: list[SyncGroup[Item]] = []
        self._latest: dict[str, int] = {}

    @property
    def pending(self) -> int:
        """Groups still waiting for cameras."""
        return len(self._pending)

    def add(self, camera_id: str, stamp_ns: int, item: Item) -> list[SyncGroup[Item]]:
        """Add one camera's item; returns the groups this closes, oldest first.

        A stamp more than ``max_wait_ns`` older than the camera's previous one means the
        clock was reset (a new sim run): every pending group is closed first.
        """
        reset: list[SyncGroup[Item]] = []
        previous = self._latest.get(camera_id)
        if previous is not None and stamp_ns < previous - self.max_wait_ns:
            reset = self.flush()
            self._latest.clear()
        self._latest[camera_id] = stamp_ns
        target = None
        for group in self._pending:
            if camera_id not in group.items and abs(group.stamp_ns - stamp_ns) <= self.tolerance_ns:
                target = group
                break
        if target is None:
            target = SyncGroup(stamp_ns=stamp_ns)
            self._pending.append(target)
            self._pending.sort(key=lambda g: g.stamp_ns)
        target.items[camera_id] = item
        target.stamps[camera_id] = stamp_ns
        return reset + self._close(newest_ns=stamp_ns)

    def flush(self) -> list[SyncGroup[Item]]:
        """Close every pending group (end of stream), oldest first."""
        closed, self._pending = self._pending, []
        for group in closed:
            group.complete = self.camera_ids <= group.items.keys()
        return closed

    def _close(self, *, newest_ns: int) -> list[SyncGroup[Item]]:
        last_final = -1
        for index, group in enumerate(self._pending):
            missing = self.camera_ids - group.items.keys()
            passed = all(
                self._latest.get(c, -(2**62)) > group.stamp_ns + self.tolerance_ns for c in missing
            )
            if not missing or passed or newest_ns - group.stamp_ns > self.max_wait_ns:
                last_final = index
        # Cameras deliver in order: once a group closes, every older group is final too.
        closed, self._pending = self._pending[: last_final + 1], self._pending[last_final + 1 :]
        for group in closed:
            group.complete = self.camera_ids <= group.items.keys()
        return closed


class InterpolatingAssociator:
    """Pairs each frame of ``reference`` with the other cameras' candidates at its stamp.

    camera_ids: all cameras (including the reference). tolerance_ns: a frame this close to
    the reference stamp is used as it is [ns]. max_wait_ns: a reference frame waits at
    most this long (in stamps) for a camera to deliver a frame after it [ns].
    max_pair_px: candidates of consecutive frames are paired only if this close [px]
    (a marker moves less than this in one frame period). max_pairs: interpolated
    candidates kept per camera, best scores first.
    """

    def __init__(
        self,
        camera_ids: Sequence[str],
        *,
        reference: str,
        tolerance_ns: int,
        max_wait_ns: int,
        max_pair_px: float = 40.0,
        max_pairs: int = 4,
    ) -> None:
        if reference not in camera_ids:
            raise CameraConfigError(f"reference camera {reference!r} is not in {list(camera_ids)}")
        if tolerance_ns < 0 or max_wait_ns <= tolerance_ns or max_pair_px <= 0 or max_pairs < 1:
            raise CameraConfigError(
                "InterpolatingAssociator needs tolerance_ns >= 0, max_wait_ns > tolerance_ns, "
                f"max_pair_px > 0 and max_pairs >= 1, got {tolerance_ns}, {max_wait_ns}, "
                f"{max_pair_px}, {max_pairs}"
            )
        self.camera_ids = frozenset(camera_ids)
        self.reference = reference
        self.tolerance_ns = tolerance_ns
        self.max_wait_ns = max_wait_ns
        self.max_pair_px = max_pair_px
        self.max_pairs = max_pairs
        self._others = sorted(self.camera_ids - {reference})
        self._references: deque[tuple[int, DetectionResult]] = deque()
        self._history: dict[str, deque[tuple[int, DetectionResult]]] = {
            c: deque(maxlen=16) for c in self._others
        }
        self._newest = -(2**62)

    @property
    def pending(self) -> int:
        """Reference frames still waiting for other cameras."""
        return len(self._references)

    def add(self, camera_id: str, stamp_ns: int, item: DetectionResult) -> list[SyncGroup]:
        """Add one camera's result; returns the groups this completes, oldest first."""
        closed: list[SyncGroup] = []
        if stamp_ns < self._newest - self.max_wait_ns:
            closed = self.flush()
            for history in self._history.values():
                history.clear()
            self._newest = stamp_ns
        self._newest = max(self._newest, stamp_ns)
        if camera_id == self.reference:
            self._references.append((stamp_ns, item))
        else:
            self._history[camera_id].append((stamp_ns, item))
        return closed + self._resolve(final=False)

    def flush(self) -> list[SyncGroup]:
        """Close every waiting reference frame with what is known (end of stream)."""
        return self._resolve(final=True)

    def _resolve(self, *, final: bool) -> list[SyncGroup]:
        closed = []
        while self._references:
            stamp, result = self._references[0]
            group = SyncGroup(
                stamp_ns=stamp, items={self.reference: result}, stamps={self.reference: stamp}
            )
            waiting = False
            for camera_id in self._others:
                found = self._at(camera_id, stamp)
                if found is None:
                    waiting = True
                elif found is not _MISSING:
                    group.items[camera_id] = found
                    group.stamps[camera_id] = stamp
            if waiting and not final and self._newest - stamp <= self.max_wait_ns:
                break
            self._references.popleft()
            group.complete = len(group.items) == len(self.camera_ids)
            closed.append(group)
        return closed

    def _at(self, camera_id: str, stamp: int) -> DetectionResult | object | None:
        """The camera's candidates at ``stamp``; None: wait for a later frame; _MISSING: none."""
        history = self._history[camera_id]
        before = after = None
        for entry in history:
            if abs(entry[0] - stamp) <= self.tolerance_ns:
                return entry[1]
            if entry[0] < stamp:
                before = entry
            elif after is None:
                after = entry
        if after is None:
            return None
        if before is None or after[0] - before[0] > self.max_wait_ns:
            return _MISSING
        (t0, first), (t1, second) = before, after
        if first.mode == "learning" or second.mode == "learning":
            return DetectionResult((), "learning", 0)
        weight = (stamp - t0) / (t1 - t0)
        pairs = []
        for a in first.candidates:
            for b in second.candidates:
                if np.hypot(b.u - a.u, b.v - a.v) <= self.max_pair_px:
                    interpolated = PixelObservation(
                        u=a.u + weight * (b.u - a.u),
                        v=a.v + weight * (b.v - a.v),
                        sigma_px=float(np.hypot((1 - weight) * a.sigma_px, weight * b.sigma_px)),
                        coverage_px=(1 - weight) * a.coverage_px + weight * b.coverage_px,
                    )
                    pairs.append((a.score * b.score, interpolated))
        pairs.sort(key=lambda pair: pair[0], reverse=True)
        candidates = tuple(p for _, p in pairs[: self.max_pairs])
        return DetectionResult(candidates, "interpolated", 0)


_MISSING = object()
