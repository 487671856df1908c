"""The TUM RGB-D list files, parsed, and colour frames matched to depth frames by timestamp (no file access).

``rgb.txt`` / ``depth.txt``: lines ``timestamp path``; ``associations.txt``: ``rgb_time rgb_path
depth_time depth_path`` (further columns ignored); ``#`` starts a comment line. Unmatched frames are
dropped, as TUM's ``associate.py`` does: a colour frame is paired with the nearest depth frame within
the tolerance, one to one, the closest pairs first.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import NamedTuple

from models.depth.errors import DepthDatasetError

DEFAULT_TOLERANCE_S = 0.02
"""Largest colour-depth time difference (s) of a match: TUM's ``associate.py`` default."""


class Stamped(NamedTuple):
    """One frame of a list file."""

    time: float
    path: str


def _rows(text: str, columns: int, where: str, layout: str) -> list[tuple[int, list[str]]]:
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) < columns:
            raise DepthDatasetError(f"{where} line {n}: expected {layout!r}, got {s!r}")
        rows.append((n, parts))
    return rows


def _time(text: str, where: str, n: int) -> float:
    try:
        return float(text)
    except ValueError:
        raise DepthDatasetError(f"{where} line {n}: {text!r} is not a timestamp") from None


def parse_list(text: str, where: str) -> list[Stamped]:
    """A ``rgb.txt`` / ``depth.txt`` body (``where``: its file, for errors)."""
    return [Stamped(_time(p[0], where, n), p[1]) for n, p in _rows(text, 2, where, "timestamp path")]


def parse_associations(text: str, where: str) -> list[tuple[Stamped, Stamped]]:
    """An ``associations.txt`` body -> (colour, depth) frames in file order."""
    layout = "rgb_time rgb_path depth_time depth_path"
    return [(Stamped(_time(p[0], where, n), p[1]), Stamped(_time(p[2], where, n), p[3]))
            for n, p in _rows(text, 4, where, layout)]


def match_nearest(rgb_times: Sequence[float], depth_times: Sequence[float],
                  tolerance_s: float = DEFAULT_TOLERANCE_S) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``|rgb_times[i] - depth_times[j]| <= tolerance_s``, each frame used once.

    Candidates are taken closest first (ties: the earlier colour frame, then the earlier depth frame), so
    a depth frame between two colour frames goes to the nearer one. Sorted by colour index.
    """
    if tolerance_s < 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance_s}")
    order = sorted(range(len(depth_times)), key=lambda j: depth_times[j])
    sorted_times = [depth_times[j] for j in order]
    candidates = []
    for i, t in enumerate(rgb_times):
        lo = bisect.bisect_left(sorted_times, t - tolerance_s)
        hi = bisect.bisect_right(sorted_times, t + tolerance_s)
        candidates += [(abs(sorted_times[k] - t), i, order[k]) for k in range(lo, hi)]
    used_rgb: set[int] = set()
    used_depth: set[int] = set()
    pairs = []
    for _, i, j in sorted(candidates):
        if i not in used_rgb and j not in used_depth:
            used_rgb.add(i)
            used_depth.add(j)
            pairs.append((i, j))
    return sorted(pairs)
