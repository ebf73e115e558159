"""Errors a user can cause. The CLI prints them as one line, never a traceback."""


class WnchlError(Exception):
    """A user-facing error: bad input, bad file, bad configuration."""


class PolicyFileError(WnchlError):
    """A policy file that cannot be read (missing, truncated, foreign, too new)."""


class ConfigError(WnchlError):
    """A bad command-line value or configuration key."""
