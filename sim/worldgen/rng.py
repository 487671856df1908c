"""Version-stable random draws and the rounding that makes a world the same on every machine.

Every random number of a world comes from :class:`Rng`, built on ``random.Random.random`` (whose
sequence Python guarantees across versions); every coordinate is rounded (:func:`r3`), so the same
seed and parameters give the same world, byte for byte, anywhere.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import TypeVar

T = TypeVar("T")
Span = float | tuple[float, float]
"""A number, or a ``(low, high)`` range drawn uniformly from the seed."""


class Rng:
    """A small, version-stable random source (only ``random.Random.random`` is used)."""

    def __init__(self, seed: int, stream: str = "layout") -> None:
        self._r = random.Random(f"{stream}:{seed}")

    def random(self) -> float:
        """Uniform in [0, 1)."""
        return self._r.random()

    def uniform(self, lo: float, hi: float) -> float:
        """Uniform in [lo, hi)."""
        return lo + (hi - lo) * self._r.random()

    def span(self, value: Span) -> float:
        """``value`` itself, or a draw from the ``(low, high)`` range."""
        if isinstance(value, tuple | list):
            return self.uniform(float(value[0]), float(value[1]))
        return float(value)

    def integer(self, lo: int, hi: int) -> int:
        """Uniform integer in lo..hi inclusive."""
        return lo + min(int(self._r.random() * (hi - lo + 1)), hi - lo)

    def choice(self, seq: Sequence[T]) -> T:
        """One element."""
        return seq[self.integer(0, len(seq) - 1)]

    def weighted(self, items: Sequence[tuple[T, float]]) -> T:
        """One element of ``(item, weight)`` pairs, by weight."""
        total = sum(w for _, w in items)
        u = self._r.random() * total
        for item, w in items:
            u -= w
            if u < 0.0:
                return item
        return items[-1][0]

    def chance(self, p: float) -> bool:
        """True with probability ``p``."""
        return self._r.random() < p

    def shuffle(self, items: list[T]) -> None:
        """Fisher-Yates, in place."""
        for i in range(len(items) - 1, 0, -1):
            j = self.integer(0, i)
            items[i], items[j] = items[j], items[i]


def r3(v: float) -> float:
    """``v`` rounded to 3 decimals (1 mm), ``-0.0`` written as ``0.0``."""
    return round(float(v), 3) + 0.0  # + 0.0 turns -0.0 into 0.0
