"""``birdie learner``: the live learner node.

Subscribes the controller's ``Episode`` (``birdie/episode``), runs each through an
:class:`~birdie.learning.episode_learner.EpisodeLearner` (which episodes it learns from,
and why the others are refused or skipped, is described there), and publishes every new
policy as a ``birdie.Policy`` on ``birdie/policy`` (reliable, versioned). At start-up it
publishes its current policy once — the ``start`` file's, or the checkpoint's when it
resumes — so the controller sees which version the learner is at. A ``DriverStatus`` goes
to ``birdie/learner/status`` at ``status_hz`` and after each update: counters (accepted,
evaluation, stale, ``refused_<reason>`` per refusal, ``malformed`` payloads, updates,
failed updates, version, pending), the last refusal's reason, and a failed update as a
fault.

Nothing lost, nothing used twice, across a learner that is killed and restarted:

- ``checkpoint``: the learner's whole state is written (atomically) after every episode
  that changed it and after every update, before the policy is published. A checkpoint
  that exists at start-up is resumed from (its algorithm, γ, batch, seed and options must
  be the parameters'; ``start`` is then not used), and one is written at once otherwise.
- Episodes published while the learner was down: the controller's episode publisher keeps
  a Zenoh cache of its last episodes and this node's subscriber asks for it (``history``
  episodes) when it starts (``zenoh.ext`` advanced publisher and subscriber; see
  ``docs/decisions/learner-episode-delivery.md``). Episodes the checkpoint already holds
  come back as duplicates (by episode id) and are not learned from again.
- The policy publisher keeps its last policy cached in the same way, so a controller that
  starts or restarts later gets the current policy.

Episodes are learned from on the node's own thread in arrival order (the subscription's
callback only queues them). Parameters: :class:`~birdie.learning.learner_config.LearnerConfig`.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import deque
from pathlib import Path

from birdie.bus import keys
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Counter, DriverState, DriverStatus, Episode, Policy
from birdie.learning.episode_learner import (
    ACCEPTED,
    EVALUATION,
    REFUSALS,
    STALE,
    EpisodeLearner,
    OfferResult,
)
from birdie.learning.errors import LearningError
from birdie.learning.learner_config import LearnerConfig, LearnerConfigError
from birdie.learning.policy import ContextualGaussianPolicy

#: Offers that leave the learner as it was (nothing to checkpoint).
_UNCHANGED = frozenset({"duplicate", "wrong_type"})


def initial_learner(config: LearnerConfig) -> tuple[EpisodeLearner, bool]:
    """The learner to run — resumed from ``config.checkpoint`` when that file exists, else
    new from ``config.start`` — and whether it was resumed. Raises LearnerConfigError (one
    line) for an unreadable start policy, an unreadable checkpoint, or a checkpoint made
    with other settings."""
    if config.checkpoint and Path(config.checkpoint).exists():
        try:
            learner = EpisodeLearner.load(config.checkpoint)
        except LearningError as exc:
            raise LearnerConfigError(f"`checkpoint`: {exc}") from exc
        wanted = {
            "algorithm": config.algorithm,
            "gamma": float(config.gamma),
            "batch": config.batch,
            "seed": config.seed,
            "options": dict(config.options),
        }
        held = {name: getattr(learner, name) for name in wanted}
        if held != wanted:
            differ = sorted(name for name in wanted if held[name] != wanted[name])
            raise LearnerConfigError(
                f"`checkpoint` {config.checkpoint} was made with "
                + ", ".join(f"{n}={held[n]!r}" for n in differ)
                + "; the parameters say "
                + ", ".join(f"{n}={wanted[n]!r}" for n in differ)
                + ": use the same settings or another checkpoint path"
            )
        return learner, True
    path = Path(config.start)
    try:
        start = ContextualGaussianPolicy.load(path)
    except (LearningError, OSError, ValueError) as exc:
        raise LearnerConfigError(f"`start`: cannot load a policy from {path}: {exc}") from exc
    try:
        learner = EpisodeLearner(
            start,
            algorithm=config.algorithm,
            gamma=config.gamma,
            batch=config.batch,
            seed=config.seed,
            options=config.options,
        )
    except LearningError as exc:
        raise LearnerConfigError(str(exc)) from exc
    return learner, False


class LearnerNode(Node):
    """The learner node (see the module docstring)."""

    def __init__(self, config: LearnerConfig) -> None:
        self.config = config
        self.learner, self.resumed = initial_learner(config)
        self.name = "learner"
        self._cond = threading.Condition()
        self._queue: deque[Episode] = deque()
        self._received = 0
        self._checkpoints = 0
        self._last_refusal = ""
        self._episodes: Subscriber[Episode] | None = None

    def configure(self, runtime: NodeRuntime) -> None:
        """Write the first checkpoint (its directory made if need be, so an unwritable path
        fails at start), declare the policy and status publishers and the episode
        subscription."""
        self.name = runtime.name
        if self.config.checkpoint:
            try:
                Path(self.config.checkpoint).parent.mkdir(parents=True, exist_ok=True)
                self._checkpoint()
            except (LearningError, OSError) as exc:
                raise LearnerConfigError(f"`checkpoint`: {exc}") from exc
        self.policy_pub = runtime.publisher(keys.POLICY, Policy, cache=1)
        self.status_pub = runtime.publisher(keys.LEARNER_STATUS, DriverStatus)
        self._episodes = runtime.subscriber(
            keys.EPISODE, Episode, self._on_episode, history=self.config.history
        )
        runtime.add_counters(self.counters)

    def _on_episode(self, received: Received[Episode]) -> None:
        with self._cond:
            self._queue.append(received.message)
            self._received += 1
            self._cond.notify()

    def run(self, runtime: NodeRuntime) -> None:
        """Publish the current policy, then learn from episodes until stopped."""
        self.policy_pub.put(self.learner.policy_message())
        period = 1.0 / self.config.status_hz
        next_status = time.monotonic()
        while not runtime.stopping.is_set():
            with self._cond:
                if not self._queue:
                    self._cond.wait(min(period, 0.1))
                episode = self._queue.popleft() if self._queue else None
            if episode is not None:
                result = self._offer(episode)
                if result.policy is not None:
                    next_status = 0.0
            now = time.monotonic()
            if now >= next_status:
                self.status_pub.put(self.status_message())
                next_status = now + period
            runtime.loop_iterations += 1

    def _offer(self, episode: Episode) -> OfferResult:
        """Offer one episode; checkpoint what changed, then publish a new policy."""
        result = self.learner.offer(episode)
        if result.refused:
            self._last_refusal = result.detail
        if self.config.checkpoint and result.status not in _UNCHANGED:
            self._checkpoint()
        if result.policy is not None:
            self.policy_pub.put(result.policy)
        return result

    def _checkpoint(self) -> None:
        self.learner.save(self.config.checkpoint)
        self._checkpoints += 1

    # --- status ---
    def counters(self) -> dict[str, int]:
        """The learner's counters by name (see the module docstring)."""
        counts = self.learner.counts
        values = {name: counts[name] for name in (ACCEPTED, EVALUATION, STALE)}
        values.update({f"refused_{reason}": counts[reason] for reason in REFUSALS})
        if self._episodes is not None:
            values["refused_wrong_type"] += self._episodes.total("wrong_type")
            values["malformed"] = self._episodes.total("malformed")
        with self._cond:
            values["received"] = self._received
        values.update(
            updates=counts["updates"],
            update_failed=counts["update_failed"],
            version=self.learner.version,
            pending=self.learner.pending,
            checkpoints=self._checkpoints,
        )
        return values

    def status_message(self) -> DriverStatus:
        """The learner's current DriverStatus."""
        learner = self.learner
        faults = [learner.last_failure] if learner.last_failure else []
        return DriverStatus(
            stamp_ns=time.time_ns(),
            node=self.name,
            state=DriverState.DRIVER_FAULT if faults else DriverState.DRIVER_RUNNING,
            faults=faults,
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            last_rejection_reason=self._last_refusal,
            message=(
                f"policy v{learner.version} ({learner.algorithm}, γ={learner.gamma:g}); "
                f"{learner.pending}/{learner.batch} episodes of v{learner.version}"
                + ("; resumed from the checkpoint" if self.resumed else "")
            ),
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags: name, parameters and Zenoh session."""
    add_node_arguments(parser, "learner")


def run(args: argparse.Namespace) -> int:
    """Run the learner node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(LearnerNode(LearnerConfig.from_params(options.params)), options)
