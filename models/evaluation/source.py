"""The code an evaluation episode runs, as one content hash, kept in a shard's partial file.

Why: a shard resumed after an upgrade would otherwise hold one code's first episodes and another's last,
and nothing in its file would say so. A partial file of other code is flown again from its first episode.
Finished shards keep only the weights' hashes (:func:`models.evaluation.run.fingerprint`): their figures
stand until the weights change, and docs/results.md dates them.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from models.evaluation.results import Fingerprint

PACKAGES = ("sim", "flight", "models")
"""What an episode runs: the world, the flight logic, the networks and the evaluation itself."""
INSTALLED = Path(__file__).resolve().parents[2]
"""The folder that holds the packages: the checkout, or site-packages."""


@functools.cache
def source_id(root: Path = INSTALLED) -> str:
    """The hash of every ``.py`` file of :data:`PACKAGES` under ``root`` (their paths and bytes), 16 hex digits."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def partial_fingerprint(weights: Fingerprint, code: str | None = None) -> Fingerprint:
    """What a partial file records and must match to be resumed: the shard's weights and the code that flew it
    (``code``; None: this code, :func:`source_id`)."""
    return {**weights, "code": source_id() if code is None else code}
