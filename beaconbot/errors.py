"""The project's error types.

Everything a user can get wrong (a scenario file, a model file, a parameter) raises a
subclass of `BeaconbotError`. The command line prints `error.line()` -- one line naming the
file, the key and the reason -- and exits with status 2, never with a traceback.
"""

from __future__ import annotations


class BeaconbotError(Exception):
    """Base class of every error caused by bad input."""

    def line(self) -> str:
        """One line for stderr: what is wrong, where."""
        return str(self)
