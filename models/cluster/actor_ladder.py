"""The pure rules of actor training (:mod:`models.cluster.actor_training`): each actor's epsilon, when the
learner publishes weights, how many updates the replay ratio owes, and which episodes the curriculum counts.

Epsilon ladder (Ape-X, Horgan et al. 2018, "Distributed Prioritized Experience Replay", ICLR): actor ``i`` of
``N`` explores with the constant ``eps_i = eps ** (1 + alpha * i / (N - 1))``, ``eps = 0.4``, ``alpha = 7``
(one actor: ``eps``). With 2 actors: 0.4 and 0.4 ** 8 = 0.00066; with 8: 0.4, 0.16, ..., 0.00066. A replaced
actor takes its slot's epsilon.

Weights: the learner publishes its online weights every ``sync_every`` (K) updates; an actor takes the newest
published weights at the start of each chunk of ``chunk_steps`` env steps (and of each episode).

Replay ratio: the learner does one update per ``replay_ratio`` env steps that reached the replay, counted as
the single-process trainer counts them (an update at every multiple of the ratio from ``learning_starts`` on),
so 4 env steps per update whatever the number of actors.
"""

from __future__ import annotations

from dataclasses import dataclass

APEX_EPSILON = 0.4
"""Ape-X's base epsilon."""
APEX_ALPHA = 7.0
"""Ape-X's exponent spread."""
DEFAULT_SYNC_EVERY = 100
"""K: learner updates between weight publications (100 updates x 4 env steps = Ape-X's 400 frames)."""
DEFAULT_CHUNK_STEPS = 100
"""Env steps an actor flies before it reports and picks up newer weights."""
DEFAULT_REPLAY_RATIO = 4
"""Env steps per learner update (the single-process trainer's ``train_frequency``)."""


def actor_epsilon(index: int, actors: int, eps: float = APEX_EPSILON, alpha: float = APEX_ALPHA) -> float:
    """Ape-X's epsilon of actor ``index`` of ``actors`` (see the module)."""
    if actors < 1:
        raise ValueError(f"actors must be >= 1, got {actors}")
    if not 0 <= index < actors:
        raise ValueError(f"actor index must lie in [0, {actors}), got {index}")
    if not 0.0 < eps <= 1.0 or alpha < 0:
        raise ValueError(f"the ladder needs 0 < eps <= 1 and alpha >= 0, got {eps}, {alpha}")
    if actors == 1:
        return eps
    return float(eps ** (1.0 + alpha * index / (actors - 1)))


def epsilon_ladder(actors: int, eps: float = APEX_EPSILON, alpha: float = APEX_ALPHA) -> list[float]:
    """Every actor's epsilon, actor 0 first."""
    return [actor_epsilon(i, actors, eps, alpha) for i in range(actors)]


def updates_owed(env_step: int, learning_from: int, replay_ratio: int) -> int:
    """Updates the single-process trainer has done after ``env_step`` steps: one at every multiple of
    ``replay_ratio`` that is >= ``learning_from`` (pure)."""
    if replay_ratio < 1:
        raise ValueError(f"the replay ratio must be >= 1 env step per update, got {replay_ratio}")
    first = max(learning_from, 1)
    if env_step < first:
        return 0
    return env_step // replay_ratio - (first - 1) // replay_ratio


@dataclass
class WeightSync:
    """When the learner publishes weights: every ``sync_every`` updates (and once at the start)."""

    sync_every: int = DEFAULT_SYNC_EVERY
    version: int = 0
    """Publications so far."""
    published_at: int = -1
    """Learner updates at the latest publication (-1: none yet)."""

    def __post_init__(self) -> None:
        if self.sync_every < 1:
            raise ValueError(f"--sync-every must be >= 1 update, got {self.sync_every}")

    def due(self, updates: int) -> bool:
        """The weights should be published now."""
        return self.published_at < 0 or updates - self.published_at >= self.sync_every

    def publish(self, updates: int) -> int:
        """Record a publication at ``updates``; returns its version."""
        self.version += 1
        self.published_at = updates
        return self.version


def counts_for_curriculum(episode_world: str, stage: int, curriculum: tuple[str, ...]) -> bool:
    """An episode counts toward the promotion rule only when it flew the current stage's world (an episode
    dispatched before a promotion and finished after it is logged but not counted); in the final mixing
    stage nothing is counted (pure)."""
    return stage < len(curriculum) and episode_world == curriculum[stage]


__all__ = [
    "APEX_ALPHA",
    "APEX_EPSILON",
    "DEFAULT_CHUNK_STEPS",
    "DEFAULT_REPLAY_RATIO",
    "DEFAULT_SYNC_EVERY",
    "WeightSync",
    "actor_epsilon",
    "counts_for_curriculum",
    "epsilon_ladder",
    "updates_owed",
]
