"""Errors raised by bag reading."""

from __future__ import annotations


class BagError(Exception):
    """A bag cannot be read: the message names the bag (or topic) and what is wrong with it.

    Lower errors (rosbags, sqlite3, OS) are chained as the cause, so a command can print the message as
    one line.
    """
