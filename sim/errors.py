"""Errors that are the user's input, not a bug: one line on stderr, exit code 2."""


class UsageError(Exception):
    """A problem with a command-line option; str() is the line shown."""
