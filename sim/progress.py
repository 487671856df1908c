"""Progress of the slow steps of loading a large world, on stderr.

A world near the size caps of :mod:`sim.world_io` takes seconds to parse and check, and without a word
the user cannot tell it from a hang. :mod:`sim` must not import the ground station's console (imports go
flight <- sim <- models <- gcs_plugin), so the slow steps report through a plain callback and this module
supplies the default one: a tqdm bar on stderr, as the evaluation's episode loops draw theirs.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any, Protocol, TextIO

if TYPE_CHECKING:
    from tqdm import tqdm


class Progress(Protocol):
    """``progress(stage, done, total)``: ``done`` of the ``total`` units of ``stage`` are finished."""

    def __call__(self, stage: str, done: int, total: int) -> None: ...


class StderrProgress:
    """One tqdm bar per stage on stderr (a new stage closes the last one's bar, as does ``done == total``)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream
        self._stage: str | None = None
        self._bar: tqdm[Any] | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self._stage:
            self.close()
            self._stage = stage
            self._bar = self._open(stage, total)
        if self._bar is None:
            return
        self._bar.update(done - self._bar.n)
        if done >= total:
            self.close()

    def _open(self, stage: str, total: int) -> tqdm[Any]:
        from tqdm import tqdm  # imported on use: most commands never load a world this large

        return tqdm(total=total, desc=stage, file=self.stream if self.stream is not None else sys.stderr,
                    unit="", unit_scale=True, leave=False, mininterval=0.5)

    def close(self) -> None:
        """Close the open bar, if any (tqdm clears it from a terminal)."""
        if self._bar is not None:
            self._bar.close()
        self._bar = None
        self._stage = None
