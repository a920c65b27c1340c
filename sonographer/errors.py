"""User-facing errors.

Raise :class:`SonographerError` (or a subclass) for anything a user can fix: a bad file, a bad
config value, an unreachable pose.  The CLI turns it into one line on stderr and exit code 2, with no
traceback.  Messages name the offending thing (file, key, frame number) and say how to fix it.
"""


class SonographerError(Exception):
    """An error caused by user input, reported as one line without a traceback."""


class ConfigError(SonographerError):
    """A scenario or config file is malformed or holds an invalid value."""


class DataError(SonographerError):
    """An input data file (sequence, volume, checkpoint, demonstrations) is unreadable or inconsistent."""
