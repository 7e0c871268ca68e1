"""The start order of a launch: topological in ``after``, stable on file order."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import TYPE_CHECKING

from birdie.launch.errors import LaunchFileError

if TYPE_CHECKING:
    from birdie.launch.spec import NodeSpec


def start_order(nodes: Sequence[NodeSpec], source: str) -> tuple[NodeSpec, ...]:
    """The nodes in start order: Kahn's algorithm, always taking the earliest node in file
    order whose dependencies are placed. Raises :class:`LaunchFileError` (naming the file,
    the node and `after`) for an unknown dependency or a cycle."""
    by_name = {n.name: n for n in nodes}
    for node in nodes:
        for dep in node.after:
            if dep not in by_name:
                close = difflib.get_close_matches(dep, list(by_name), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise LaunchFileError(
                    f"{source}: [[node]] {node.name!r}: `after` names unknown node {dep!r}{hint}"
                )
    placed: list[NodeSpec] = []
    done: set[str] = set()
    while len(placed) < len(nodes):
        ready = next(
            (n for n in nodes if n.name not in done and all(d in done for d in n.after)), None
        )
        if ready is None:
            cycle = find_cycle([n for n in nodes if n.name not in done])
            raise LaunchFileError(
                f"{source}: [[node]] {cycle[0]!r}: `after` forms a dependency cycle: "
                + " -> ".join(cycle)
            )
        placed.append(ready)
        done.add(ready.name)
    return tuple(placed)


def find_cycle(blocked: Sequence[NodeSpec]) -> list[str]:
    """A cycle among nodes none of which can start (each waits on another blocked node)."""
    by_name = {n.name: n for n in blocked}
    path: list[str] = []
    current = blocked[0].name
    while current not in path:
        path.append(current)
        current = next(d for d in by_name[current].after if d in by_name)
    return [*path[path.index(current) :], current]
