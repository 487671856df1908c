"""Errors raised by :mod:`models.control`."""

from __future__ import annotations


class ControlError(Exception):
    """Base class of every error raised by :mod:`models.control`."""


class CheckpointError(ControlError):
    """A checkpoint is missing, corrupt, or holds another network than the one asked for."""
