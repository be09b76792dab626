"""Exceptions that are part of the user interface.

A :class:`UserError` is raised for bad input (a file that does not parse, an out-of-range argument, an unreachable
IK target). The CLI turns it into one line on stderr and exit code 2; library callers can catch it.
"""


class UserError(ValueError):
    """Bad input from a user or a caller. The message is one clear line naming the offending value."""


class ConfigError(UserError):
    """A configuration file is missing, malformed, or holds an out-of-range value."""
