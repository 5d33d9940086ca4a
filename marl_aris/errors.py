"""User-facing errors.

Every problem a user can cause (a bad config key, a value out of range, a missing or corrupt file,
a checkpoint that does not fit the config) raises a :class:`UserError`. The CLI prints its message
as one line and exits with status 2, without a traceback (docs/design.md, "At the command line").
"""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input; the message names the key or file and what is allowed."""


class ConfigError(UserError, ValueError):
    """A config key is unknown, has the wrong type, or holds a value outside its allowed range."""


class CheckpointError(UserError):
    """A checkpoint is missing, corrupt, or does not match the config it is loaded with."""
