"""Errors raised by the ground-station plugin."""

from __future__ import annotations


class PluginError(Exception):
    """Base class of every error raised by :mod:`gcs_plugin`."""


class VideoError(PluginError):
    """The video input cannot be opened or has stopped: bad URL, open timeout, stream ended or dropped.

    The message names the URL; it is also the attribute :attr:`url`.
    """

    def __init__(self, url: object, problem: str) -> None:
        self.url = str(url)
        self.problem = problem
        super().__init__(f"video {self.url}: {problem}")


class LinkError(PluginError):
    """The vehicle link failed: no autopilot, a refused command, a lost connection.

    MAVSDK's own errors (``ActionError``, ``OffboardError``, ...) are chained as the cause.
    """


class PilotTookOverError(LinkError):
    """The pilot (or PX4 itself) changed the mode away from the plugin's: it commands nothing any more."""
