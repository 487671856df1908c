"""Errors raised by the flight package."""


class FlightError(Exception):
    """Base class of every error raised by :mod:`flight`."""


class ConfigError(FlightError, ValueError):
    """A configuration value is out of range or of the wrong kind; the message names the field."""
