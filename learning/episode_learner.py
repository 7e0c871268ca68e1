"""The learner's core, without a bus: ``birdie.Episode`` messages in, a new policy every batch.

:class:`EpisodeLearner` is what the ``birdie learner`` node runs on each Episode it gets
from ``birdie/episode``, and what :func:`policies_from_log` runs on the Episodes of an
MCAP log, so learning from a recorded run again gives the policies the live learner
published (the same start policy, algorithm, γ, batch and seed assumed).

:meth:`EpisodeLearner.offer` sorts each episode into one of:

- ``accepted``: ``evaluation`` false, ``policy_version`` the current version, context and θ
  of the policy's sizes (6 and 14 for the hitting policy) and finite, a finite reward, an
  episode id not offered before. It joins the batch.
- ``evaluation``: played with the mean action; it carries no exploration to learn from.
- ``stale``: of an older policy version. Dropped, not importance-weighted: a controller in
  lockstep waits for each batch's policy before it plays on, so there stale episodes only
  appear around restarts (in real time: the serves played while an update was on its way),
  and keeping them would make a batch off-policy — PPO's ratio π_new(θ)/π_old(θ) takes
  π_old as the version θ was drawn from, and every learner's gradient or fit assumes one
  sampling distribution per batch.
- refusals, counted per reason and logged once per reason, never learned from:
  ``wrong_type`` (not a birdie.Episode), ``duplicate`` (an episode id seen before: a
  replayed history after a restart), ``future_version`` (newer than the current version:
  the episode was played with a policy this learner never published), ``no_stroke`` (no
  context and θ: no stroke was committed for that serve), ``wrong_dimensions`` (context or
  θ of the wrong size or not finite), ``non_finite_reward``.

When ``batch`` episodes are accepted the learner is told them at once — θ (n, 14), rewards
(n,), contexts (n, 6), in the order they were offered — the version goes up by one and
the new policy comes back as a ``birdie.Policy`` carrying the algorithm, γ, the learner's
iteration, the id of the batch's last episode and that episode's stamp. The message is a
function of the episodes, bit for bit: the update runs with BLAS on one thread, because a
multi-threaded BLAS sums in an order that depends on its thread count, and the policy's
last bits would then depend on the process's environment. An update that fails (a
:class:`LearningError` from the algorithm, e.g. a fit on a degenerate batch) drops the
batch, keeps the version and is counted as ``update_failed``.

:meth:`EpisodeLearner.save` writes a checkpoint of everything :meth:`offer` depends on —
the algorithm object (search distribution, generator state, optimizer state, iteration),
the pending batch, the ids seen, the counters and the version — atomically (a temporary
file, then ``os.replace``), and :meth:`EpisodeLearner.load` continues from it bit for bit.
The checkpoint is a pickle: load only files this class wrote.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import pickle
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from google.protobuf.message import DecodeError
from threadpoolctl import threadpool_limits

from birdie.bus import keys
from birdie.bus.mcap_read import iter_messages
from birdie.bus.schemas import birdie_pb2
from birdie.learning.algorithms import make_learner
from birdie.learning.errors import CheckpointError, InvalidParameterError, LearningError
from birdie.learning.policy import ContextualGaussianPolicy

log = logging.getLogger("birdie.learning.episodes")

ACCEPTED = "accepted"
EVALUATION = "evaluation"
STALE = "stale"
#: Refusal reasons, in the order :meth:`EpisodeLearner.offer` checks them.
REFUSALS = (
    "wrong_type",
    "duplicate",
    "future_version",
    "no_stroke",
    "wrong_dimensions",
    "non_finite_reward",
)
STATUSES = (ACCEPTED, EVALUATION, STALE, *REFUSALS)
#: Outcomes that are part of normal operation: logged (once) at INFO, the rest at WARNING.
_EXPECTED = frozenset({EVALUATION, STALE, "duplicate", "no_stroke"})
CHECKPOINT_FORMAT = "birdie.EpisodeLearner/1"
_EPISODE_TYPE = "birdie.Episode"


@dataclass(frozen=True)
class OfferResult:
    """What :meth:`EpisodeLearner.offer` did with one episode.

    status: one of :data:`STATUSES`. detail: why, for a status other than accepted.
    policy: the new ``birdie.Policy`` when this episode completed a batch, else None.
    """

    status: str
    detail: str = ""
    policy: birdie_pb2.Policy | None = None

    @property
    def accepted(self) -> bool:
        """True when the episode joined the batch."""
        return self.status == ACCEPTED

    @property
    def refused(self) -> bool:
        """True for a refusal (see :data:`REFUSALS`)."""
        return self.status in REFUSALS


class _Sample(NamedTuple):
    episode_id: int
    stamp_ns: int
    context: np.ndarray
    theta: np.ndarray
    reward: float


def content_refusal(
    episode: birdie_pb2.Episode, *, context_dim: int, theta_dim: int
) -> tuple[str, str] | None:
    """Why an episode's content cannot be learned from — ``(reason, detail)`` with reason
    ``no_stroke``, ``wrong_dimensions`` or ``non_finite_reward`` — or None when it can.

    context_dim, theta_dim: the policy's context and θ sizes (6 and 14 for the hitting
    policy). The controller uses the same test to count the episodes a learner will take.
    """
    context = np.asarray(episode.context, dtype=float)
    theta = np.asarray(episode.theta, dtype=float)
    if context.size == 0 and theta.size == 0:
        return "no_stroke", f"episode {episode.episode_id} has no context and θ (no stroke)"
    for name, values, size in (("context", context, context_dim), ("θ", theta, theta_dim)):
        if values.shape != (size,) or not np.isfinite(values).all():
            return (
                "wrong_dimensions",
                f"episode {episode.episode_id}: {name} must be {size} finite numbers, "
                f"got {values.size} ({np.count_nonzero(~np.isfinite(values))} non-finite)",
            )
    if not math.isfinite(episode.reward):
        return (
            "non_finite_reward",
            f"episode {episode.episode_id}: reward must be finite, got {episode.reward!r}",
        )
    return None


class EpisodeLearner:
    """Batches of on-policy episodes → ask/tell learner → versioned policies (see the module
    docstring).

    start: the policy to start from; its ``info.version`` is the current version.
    algorithm: a learner name of :data:`birdie.learning.algorithms.LEARNERS`.
    gamma: risk factor γ of the entropic risk. batch: episodes per update, an integer ≥ 1.
    seed: seed of the learner's generator, an integer ≥ 0.
    options: the algorithm's own settings (e.g. ``kl_bound``, ``learning_rate``).

    ``counts`` holds how many episodes got each status, ``updates`` and ``update_failed``;
    ``last_failure`` says why the last update failed ("" once an update succeeds).
    """

    def __init__(
        self,
        start: ContextualGaussianPolicy,
        *,
        algorithm: str,
        gamma: float,
        batch: int,
        seed: int,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(start, ContextualGaussianPolicy):
            raise InvalidParameterError(
                f"`start` must be a ContextualGaussianPolicy, got {type(start).__name__}"
            )
        for name, value, low in (("batch", batch, 1), ("seed", seed, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidParameterError(f"`{name}` must be an integer ≥ {low}, got {value!r}")
        self.algorithm = algorithm
        self.gamma = float(gamma)
        self.batch = batch
        self.seed = seed
        self.options = dict(options or {})
        try:
            self._learner = make_learner(
                algorithm, start, gamma=gamma, rng=np.random.default_rng(seed), **self.options
            )
        except TypeError as exc:
            raise InvalidParameterError(
                f"options {sorted(self.options)} do not fit algorithm {algorithm!r}: {exc}"
            ) from exc
        self._policy = start
        self._pending: list[_Sample] = []
        self._seen: set[int] = set()
        self._logged: set[str] = set()
        self.counts: dict[str, int] = dict.fromkeys((*STATUSES, "updates", "update_failed"), 0)
        self.last_failure = ""

    # --- state ---
    @property
    def version(self) -> int:
        """The current policy version (episodes of this version are learned from)."""
        return self._policy.info.version

    @property
    def policy(self) -> ContextualGaussianPolicy:
        """The current policy, with its provenance."""
        return self._policy

    @property
    def pending(self) -> int:
        """Episodes accepted into the batch in progress."""
        return len(self._pending)

    def policy_message(self) -> birdie_pb2.Policy:
        """The current policy as a ``birdie.Policy`` message."""
        return self._policy.to_proto()

    # --- episodes ---
    def offer(self, episode: object) -> OfferResult:
        """Take one episode (any object: a non-Episode is refused as ``wrong_type``)."""
        if not isinstance(episode, birdie_pb2.Episode):
            return self._count(
                "wrong_type", f"expected a {_EPISODE_TYPE}, got {type(episode).__name__}"
            )
        episode_id = int(episode.episode_id)
        if episode_id in self._seen:
            return self._count("duplicate", f"episode {episode_id} was offered before")
        self._seen.add(episode_id)
        version = int(episode.policy_version)
        if version > self.version:
            return self._count(
                "future_version",
                f"episode {episode_id} was played with policy version {version}, newer than "
                f"the current {self.version}",
            )
        if episode.evaluation:
            return self._count(EVALUATION, f"episode {episode_id} is an evaluation (mean action)")
        if version < self.version:
            return self._count(
                STALE,
                f"episode {episode_id} was played with policy version {version}, older than "
                f"the current {self.version}",
            )
        policy = self._policy
        problem = content_refusal(
            episode, context_dim=policy.features.input_dim, theta_dim=policy.theta_dim
        )
        if problem is not None:
            return self._count(*problem)
        self._pending.append(
            _Sample(
                episode_id=episode_id,
                stamp_ns=int(episode.stamp_ns),
                context=np.array(episode.context, dtype=float),
                theta=np.array(episode.theta, dtype=float),
                reward=float(episode.reward),
            )
        )
        self.counts[ACCEPTED] += 1
        if len(self._pending) < self.batch:
            return OfferResult(ACCEPTED)
        return OfferResult(ACCEPTED, policy=self._update())

    def _count(self, status: str, detail: str) -> OfferResult:
        self.counts[status] += 1
        if status not in self._logged:
            self._logged.add(status)
            level = logging.INFO if status in _EXPECTED else logging.WARNING
            log.log(level, "episode %s (logged once per reason): %s", status, detail)
        return OfferResult(status, detail)

    def _update(self) -> birdie_pb2.Policy | None:
        """Tell the learner the full batch; the new policy message, or None if it failed."""
        samples, self._pending = self._pending, []
        candidate = copy.deepcopy(self._learner)
        try:
            with threadpool_limits(limits=1, user_api="blas"):
                candidate.tell(
                    np.array([s.theta for s in samples]),
                    np.array([s.reward for s in samples]),
                    np.array([s.context for s in samples]),
                )
        except LearningError as exc:
            self.counts["update_failed"] += 1
            first, last = samples[0].episode_id, samples[-1].episode_id
            self.last_failure = (
                f"update of version {self.version} on episodes {first}..{last} failed: {exc}"
            )
            log.error("%s; the batch is dropped, the version stays", self.last_failure)
            return None
        self._learner = candidate
        self.last_failure = ""
        last = samples[-1]
        info = replace(
            self._policy.info,
            version=self.version + 1,
            gamma=self.gamma,
            algorithm=self.algorithm,
            stamp_ns=last.stamp_ns,
            iteration=candidate.iteration,
            last_episode_id=last.episode_id,
        )
        self._policy = candidate.distribution.with_info(info)
        self.counts["updates"] += 1
        return self._policy.to_proto()

    # --- checkpoint ---
    def save(self, path: str | Path) -> Path:
        """Write a checkpoint atomically (``path``.tmp, then ``os.replace``); returns path."""
        target = Path(path)
        tmp = target.with_name(target.name + ".tmp")
        try:
            with tmp.open("wb") as handle:
                pickle.dump(
                    {"format": CHECKPOINT_FORMAT, "learner": self},
                    handle,
                    protocol=pickle.HIGHEST_PROTOCOL,
                )
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            raise CheckpointError(f"cannot write the checkpoint {target}: {exc}") from exc
        return target

    @classmethod
    def load(cls, path: str | Path) -> EpisodeLearner:
        """The learner saved at ``path`` by :meth:`save`; raises CheckpointError otherwise."""
        source = Path(path)
        try:
            with source.open("rb") as handle:
                data = pickle.load(handle)
        except OSError as exc:
            raise CheckpointError(f"cannot read the checkpoint {source}: {exc}") from exc
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
            raise CheckpointError(f"{source} is not a learner checkpoint: {exc}") from exc
        if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"{source} is not a {CHECKPOINT_FORMAT} checkpoint")
        learner = data.get("learner")
        if not isinstance(learner, cls):
            raise CheckpointError(f"{source} holds no {cls.__name__}")
        learner._logged = set()  # a new process logs each reason once again
        return learner


def replay_log(mcap_path: str | Path, learner: EpisodeLearner) -> list[birdie_pb2.Policy]:
    """Offer ``learner`` every message on ``birdie/episode`` of an MCAP log, in log order;
    returns the policies it produced. A message there that does not decode as a
    birdie.Episode is offered as its bytes (refused as ``wrong_type``)."""
    policies = []
    for schema, channel, message in iter_messages(mcap_path):
        if channel.topic != keys.EPISODE:
            continue
        item: object = message.data
        if schema is not None and schema.name == _EPISODE_TYPE:
            episode = birdie_pb2.Episode()
            try:
                episode.ParseFromString(message.data)
                item = episode
            except DecodeError as exc:
                log.warning("undecodable message on %s in %s: %s", channel.topic, mcap_path, exc)
        result = learner.offer(item)
        if result.policy is not None:
            policies.append(result.policy)
    return policies


def policies_from_log(
    mcap_path: str | Path,
    start_policy: ContextualGaussianPolicy | str | Path,
    algorithm: str,
    gamma: float,
    batch: int,
    seed: int,
    *,
    options: Mapping[str, Any] | None = None,
) -> list[birdie_pb2.Policy]:
    """The policies an :class:`EpisodeLearner` (start policy or its file, algorithm, γ,
    batch, seed, algorithm options) produces from the Episodes of an MCAP log."""
    start = (
        start_policy
        if isinstance(start_policy, ContextualGaussianPolicy)
        else ContextualGaussianPolicy.load(start_policy)
    )
    learner = EpisodeLearner(
        start, algorithm=algorithm, gamma=gamma, batch=batch, seed=seed, options=options
    )
    return replay_log(mcap_path, learner)
