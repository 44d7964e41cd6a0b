"""Exceptions of the application layer."""


class GearbenchError(Exception):
    """Root of the app layer's errors; the CLI prints them as one line and exits 2."""


class UsageError(GearbenchError, ValueError):
    """A command was given an invalid combination of arguments or a bad config file."""
