"""Errors raised by the sim package."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error raised by :mod:`sim`."""


class WorldFileError(SimError, ValueError):
    """A world file cannot be read: unreadable, not TOML, or not our schema.

    The message names the file, the entry (``boxes[3]``, ``spawn``, ``(top level)``), the field
    (``size``, ``material.texture``) and what is wrong; the parts are also attributes.
    """

    def __init__(self, path: str, entry: str, field: str, problem: str) -> None:
        self.path = path
        self.entry = entry
        self.field = field
        self.problem = problem
        where = ": ".join(part for part in (path, entry, field) if part)
        super().__init__(f"{where}: {problem}")


class UnknownWorldError(SimError, LookupError):
    """A world name that is not in the catalog or not shipped; the message lists the known names."""
