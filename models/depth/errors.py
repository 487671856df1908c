"""Errors raised by :mod:`models.depth`."""

from __future__ import annotations


class DepthError(Exception):
    """Base class of every error raised by :mod:`models.depth`."""


class DepthCheckpointError(DepthError, ValueError):
    """A checkpoint is missing, unreadable, or holds something other than a depth network."""


class DepthInputError(DepthError, ValueError):
    """An image of the wrong size, shape or dtype, or an image file that cannot be read."""


class DepthDatasetError(DepthError, ValueError):
    """A dataset folder that is missing, incomplete, or not in this package's format."""
