"""Output folders that appear only once there is something to put in them.

A command that fails before it writes anything (a bad argument, no vehicle, no camera) must leave no
empty folder behind; a folder the user already had is used as it is and never deleted. So a command
checks up front that its folder *could* be created (:func:`folder_problem`, which creates nothing) and
creates it with its first file.
"""

from __future__ import annotations

import os
from pathlib import Path


def folder_problem(path: Path) -> str | None:
    """Why the folder ``path`` could not be created or written into, or None; nothing is created.

    The nearest existing ancestor decides: it must be a directory this process may write into (an
    existing ``path`` itself must be a writable directory).
    """
    probe = Path(os.path.abspath(path))
    while not probe.exists():
        if probe.parent == probe:
            return f"no existing folder above {path}"
        probe = probe.parent
    if not probe.is_dir():
        return f"{probe} is not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{probe} is not writable"
    return None
