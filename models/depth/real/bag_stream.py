"""Colour-depth pairs served from one forward pass over a bag (no bag access of its own).

A bag is read front to back, not by index, so pair ``k`` (the ``i``-th colour and ``j``-th depth
message, as matched by stamp) is found by reading on until both have come; a message of a later pair
that comes early waits in a buffer, and a message no pair uses is dropped at once. Reading the pairs in
order is one pass over the bag; asking for an earlier pair starts the pass again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from models.depth.errors import DepthDatasetError

Messages = Iterator[tuple[str, int, Any]]
"""``(topic, log time ns, message)`` of the colour and depth topics, in the order the pairs were matched on."""


class PairStream:
    """Pair ``k``'s two messages from :data:`Messages` that ``start()`` opens afresh for each pass."""

    def __init__(self, start: Callable[[], Messages], colour: str, depth: str,
                 pairs: Sequence[tuple[int, int]], where: str) -> None:
        self.start, self.colour, self.depth, self.where = start, colour, depth, where
        self.pairs = list(pairs)
        self._colour_pair = {i: k for k, (i, _) in enumerate(self.pairs)}
        self._depth_pair = {j: k for k, (_, j) in enumerate(self.pairs)}
        self._it: Messages | None = None
        self._seen = {colour: 0, depth: 0}
        self._waiting: dict[str, dict[int, Any]] = {colour: {}, depth: {}}
        self._next = 0
        self.passes = 0
        """How many times the bag was opened (1 for pairs read in order)."""

    def _restart(self) -> None:
        self.close()
        self._it = self.start()
        self.passes += 1
        self._seen = {self.colour: 0, self.depth: 0}
        self._waiting = {self.colour: {}, self.depth: {}}

    def _keep(self, topic: str, msg: Any, from_pair: int) -> None:
        ordinal = self._seen[topic]
        self._seen[topic] = ordinal + 1
        owner = (self._colour_pair if topic == self.colour else self._depth_pair).get(ordinal)
        if owner is not None and owner >= from_pair:
            self._waiting[topic][owner] = msg

    def pair(self, k: int) -> tuple[Any, Any]:
        """The colour and depth messages of pair ``k``."""
        if not 0 <= k < len(self.pairs):
            raise IndexError(f"pair {k} of {len(self.pairs)}")
        if self._it is None or k < self._next:
            self._restart()
        self._next = k + 1
        for waiting in self._waiting.values():
            for stale in [p for p in waiting if p < k]:
                del waiting[stale]
        colour, depth = self._waiting[self.colour], self._waiting[self.depth]
        assert self._it is not None
        while k not in colour or k not in depth:
            try:
                topic, _, msg = next(self._it)
            except StopIteration:
                raise DepthDatasetError(f"{self.where}: the bag ended before pair {k} (colour message "
                                        f"{self.pairs[k][0]}, depth message {self.pairs[k][1]}): it changed "
                                        "since it was opened") from None
            if topic in self._seen:
                self._keep(topic, msg, k)
        return colour.pop(k), depth.pop(k)

    def close(self) -> None:
        """End the current pass (closes the bag its generator opened); idempotent."""
        it, self._it = self._it, None
        close = getattr(it, "close", None)
        if close is not None:
            close()
