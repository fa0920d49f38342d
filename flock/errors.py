"""Errors that a user's input can cause: the CLI prints them as one line and exits non-zero."""

from __future__ import annotations


class FlockError(Exception):
    """Bad input or a damaged file; the message says what and where."""
