"""Which pairs of a real recording train and which are held out: by time, by the recording's order, or by
recording -- never by random frame (neighbouring frames of a video are near copies, so a random split would
score the network on frames it has in effect seen).

* ``time:F``: the pairs stamped before ``t0 + F * (t1 - t0)`` (``t0``, ``t1``: the source's first and last
  stamps) train, the rest are held out. The stamps must increase down the source's list; where they do not
  they are not times (e.g. a recorder's per-frame intervals), and the split is refused with a pointer to
  ``order:F``.
* ``order:F``: the first ``round(F * N)`` pairs in the source's own order (the list file's order, names for
  ``pairs:``, stamps for bags) train, the rest are held out.
* ``recording``: every pair of a source is on one side: the sources given to ``train depth`` train, others
  are evaluated (:func:`check_not_trained_on` refuses to score a recording a checkpoint trained on).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from models.depth.errors import DepthInputError
from models.depth.real.camera import Intrinsics
from models.depth.real.kinds import KINDS as SOURCE_KINDS
from models.depth.real.source import RealPair, RealSource
from models.depth.real.spec import parse_source

SPLIT_KINDS = ("time", "order", "recording")
PARTS = ("train", "test")


@dataclass(frozen=True)
class RealSplit:
    """A parsed ``--split``."""

    kind: str
    """One of :data:`SPLIT_KINDS`."""
    fraction: float | None = None
    """The training share for ``time`` and ``order`` (0 < F < 1); None for ``recording``."""

    @property
    def text(self) -> str:
        """The ``--split`` text this split parses from."""
        return self.kind if self.fraction is None else f"{self.kind}:{self.fraction:g}"


def parse_split(text: str) -> RealSplit:
    """``time:F``, ``order:F`` or ``recording``."""
    kind, sep, value = text.partition(":")
    if kind == "recording" and not sep:
        return RealSplit("recording")
    if kind not in ("time", "order") or not sep:
        raise DepthInputError(f"--split {text!r}: expected time:F, order:F (0 < F < 1: the share that trains) or "
                              "recording (never by random frame)")
    try:
        fraction = float(value)
    except ValueError:
        fraction = math.nan
    if not 0.0 < fraction < 1.0:
        raise DepthInputError(f"--split {text!r}: the share F must be a number between 0 and 1, exclusive")
    return RealSplit(kind, fraction)


def _check_increasing(times: Sequence[float], source: RealSource) -> None:
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            where = source.listing or f"{source.kind}:{source.root}"
            raise DepthInputError(
                f"{where}: the colour timestamps do not increase down the list (pair {i + 1}, "
                f"{source.pair_name(i)}, is stamped {times[i]:.6f} after {times[i - 1]:.6f}), so they do not "
                "order the frames in time; split by the list's order instead: --split order:F")


def part_indices(source: RealSource, split: RealSplit, part: str) -> list[int]:
    """The indices of ``source``'s pairs in ``part`` (``train`` or ``test``), in the source's order."""
    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    n = len(source)
    if split.kind == "recording":
        return list(range(n))
    fraction = split.fraction
    if fraction is None:
        raise ValueError(f"split {split.kind} needs a fraction")
    if split.kind == "order":
        cut = round(fraction * n)
        train = list(range(cut))
    else:
        times = source.times()
        if times is None:
            raise DepthInputError(f"{source.kind}:{source.root}: {source.kind} sources record no timestamps; "
                                  "split by order (--split order:F, the names' order) or by recording")
        _check_increasing(times, source)
        t_cut = times[0] + fraction * (times[-1] - times[0])
        train = [i for i, t in enumerate(times) if t < t_cut]
    if not 0 < len(train) < n:
        raise DepthInputError(f"{source.kind}:{source.root}: --split {split.text} leaves {len(train)} of its {n} "
                              "pairs to train; both parts need at least one")
    if part == "train":
        return train
    kept = set(train)
    return [i for i in range(n) if i not in kept]


class SubsetSource(RealSource):
    """The pairs ``indices`` of another source, in that order (one part of a split)."""

    def __init__(self, base: RealSource, indices: Sequence[int], part: str) -> None:
        self.base, self.indices, self.part = base, list(indices), part
        self.kind, self.root, self.options, self.listing = base.kind, base.root, base.options, base.listing

    @property
    def intrinsics(self) -> Intrinsics:
        return self.base.intrinsics

    def __len__(self) -> int:
        return len(self.indices)

    def read(self, index: int) -> RealPair:
        return self.base.read(self.indices[index])

    def times(self) -> list[float] | None:
        t = self.base.times()
        return None if t is None else [t[i] for i in self.indices]

    def pair_name(self, index: int) -> str:
        return self.base.pair_name(self.indices[index])


def split_sources(sources: Sequence[RealSource], split: RealSplit, part: str) -> list[RealSource]:
    """Each source reduced to its ``part`` of ``split`` (every source checked before any is read)."""
    return [SubsetSource(s, part_indices(s, split, part), part) for s in sources]


def trained_recordings(texts: Sequence[str]) -> list[Path]:
    """The folders or files that training source texts name (resolved; nothing is opened)."""
    return [Path(parse_source(t, SOURCE_KINDS).path).resolve() for t in texts]


def check_not_trained_on(sources: Sequence[RealSource], trained: Sequence[Path], trained_split: RealSplit,
                         split: RealSplit | None, part: str, checkpoint: str) -> None:
    """Refuse to score frames ``checkpoint`` trained on: a recording it trained on (``trained``: their resolved
    paths) is scored only as the ``test`` part of the split it was trained with."""
    for src in sources:
        if Path(src.root).resolve() not in trained:
            continue
        where = f"{checkpoint} was fine-tuned on {src.kind}:{src.root}"
        if trained_split.kind == "recording":
            raise DepthInputError(f"{where} (every pair, --split recording): score it on other recordings")
        if split != trained_split or part != "test":
            raise DepthInputError(f"{where} (--split {trained_split.text}); score its held-out pairs only: "
                                  f"--split {trained_split.text} --part test")
