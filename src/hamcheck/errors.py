"""Exceptions that mean "the input is wrong", as opposed to a bug.

The CLI turns an :class:`InputError` into one line on stderr and exit code 2.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown name, wrong shapes, NaNs."""


class RegistryError(InputError):
    """An unknown name, a name clash, or a plugin that fails to import."""
