"""Baseline policies of the paper that need no network: straight and random."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from flight.actions import Action


class Policy(Protocol):
    """Anything that picks an action from an observation; ``reset`` starts an episode."""

    def reset(self) -> None: ...

    def act(self, observation: object) -> Action: ...


class StraightPolicy:
    """Always "go straight"."""

    def reset(self) -> None:
        return None

    def act(self, observation: object) -> Action:
        return Action.STRAIGHT


class RandomPolicy:
    """Each action with probability 1/3, from its own seeded generator."""

    def __init__(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def reset(self) -> None:
        return None

    def act(self, observation: object) -> Action:
        return Action(int(self._rng.integers(0, 3)))


def make_baseline(name: str, seed: int | None = None) -> Policy:
    """A baseline policy by name (``straight`` or ``random``)."""
    if name == "straight":
        return StraightPolicy()
    if name == "random":
        return RandomPolicy(seed)
    raise ValueError(f"unknown baseline policy {name!r}; choose 'straight' or 'random'")
