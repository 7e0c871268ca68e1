"""When the controller's policy may change: only between serves, and in lockstep learning
only once the learner has answered a batch.

:class:`ServeGate` holds the rules the controller node follows around its
:class:`~birdie.control.policy.HitPolicy`:

- A serve is open from the commit of its stroke until its episode is published. A policy
  that arrived meanwhile waits (pending); it is swapped in at the serve boundary: right
  after the episode is published, or before the next commit when no stroke is open. A
  stroke and its re-plans therefore use one policy, and the episode reports the version
  the stroke was committed with.
- Learning gate (``learn_batch`` > 0, lockstep): the gate counts the learning episodes of
  the version in use — not evaluations, with a context and θ and a finite reward, the ones
  a learner takes (:func:`~birdie.learning.episode_learner.content_refusal`). After
  ``learn_batch`` of them it closes: no stroke starts, and the node holds its lockstep
  acknowledgement, until a newer version is pending and swapped in (:meth:`release`), or
  the node gives up waiting (:meth:`give_up`).
"""

from __future__ import annotations

from birdie.bus.schemas.birdie_pb2 import Episode
from birdie.control.policy import CONTEXT_DIM, THETA_DIM, HitPolicy
from birdie.learning.episode_learner import content_refusal


class ServeGate:
    """Serve boundaries and the learning gate around ``policy`` (see the module docstring).

    learn_batch: learning episodes per version before the gate closes, ≥ 0 (0: never).
    wait: close the gate at all (lockstep); in real time the count is kept but nothing waits.
    ``counts``: evaluation and learning episodes published, policies swapped in.
    """

    def __init__(self, policy: HitPolicy, *, learn_batch: int = 0, wait: bool = False) -> None:
        self.policy = policy
        self.learn_batch = learn_batch
        self.wait = wait
        self.serve_open = False
        self.commit_version = policy.version
        self.version_episodes = 0
        self.awaiting: int | None = None
        self.counts = dict.fromkeys(
            ("evaluation_episodes", "learning_episodes", "policy_activations"), 0
        )

    @property
    def closed(self) -> bool:
        """True while the gate waits for a newer policy (no stroke may start)."""
        return self.awaiting is not None

    def before_offer(self) -> bool:
        """Before intercepts are offered to the planner: swap a pending policy in when no
        serve is open; True when a stroke may start (the gate is open)."""
        if not self.serve_open:
            self.activate_pending()
        return self.awaiting is None

    def committed(self) -> None:
        """A stroke was committed with the policy in use: the serve is open."""
        self.serve_open = True
        self.commit_version = self.policy.version

    def episode_version(self, has_stroke: bool) -> int:
        """The version to stamp the serve's episode with: the commit's, or the one in use
        when no stroke was committed for the serve."""
        return self.commit_version if has_stroke else self.policy.version

    def serve_over(self, episode: Episode) -> None:
        """The serve's episode was published: count it, swap a pending policy in, close the
        gate after ``learn_batch`` learning episodes of the version, start the next serve."""
        self.serve_open = False
        if episode.evaluation:
            self.counts["evaluation_episodes"] += 1
        elif episode.policy_version == self.policy.version and (
            content_refusal(episode, context_dim=CONTEXT_DIM, theta_dim=THETA_DIM) is None
        ):
            self.counts["learning_episodes"] += 1
            self.version_episodes += 1
        self.activate_pending()
        if self.wait and self.learn_batch and self.version_episodes >= self.learn_batch:
            self.awaiting = self.policy.version + 1
        self.policy.new_serve()

    def activate_pending(self) -> bool:
        """Swap a pending policy in (between serves only); True if one was."""
        if self.policy.activate_pending() is None:
            return False
        self.counts["policy_activations"] += 1
        self.version_episodes = 0
        self.awaiting = None
        return True

    def release(self) -> bool:
        """Gate closed: swap in the pending policy if one has come; True when open again."""
        if self.awaiting is None:
            return True
        return self.activate_pending()

    def give_up(self) -> str:
        """Open the closed gate without a new policy (the wait timed out): count afresh for
        the version in use; returns what happened, for the fault report."""
        awaited = self.awaiting
        self.awaiting = None
        self.version_episodes = 0
        return (
            f"no policy v{awaited} after {self.learn_batch} learning episodes of "
            f"v{self.policy.version}; playing on with v{self.policy.version} (is a learner "
            f"running with batch = {self.learn_batch}?)"
        )
