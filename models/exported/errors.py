"""Errors raised by :mod:`models.exported`."""

from __future__ import annotations


class ExportError(Exception):
    """Exported networks that cannot be flown: no manifest, another format or version, a missing file, a file
    whose hash or inputs differ from what the manifest says. The message names the file."""
