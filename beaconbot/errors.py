"""The project's error types.

Everything a user can get wrong (a scenario file, a model file, a parameter) raises a
subclass of `BeaconbotError`. The command line prints `error.line()` -- one line naming the
file, the key and the reason -- and exits with status 2, never with a traceback.

Every such error pickles and unpickles to the same line, whatever its constructor takes:
worker processes (`beaconbot layouts`, `sweep`, `montecarlo`) send them back to the parent,
which prints them as if it had raised them itself.
"""

from __future__ import annotations


def _rebuild(cls, args: tuple, kwargs: dict, state: dict):
    """Unpickle an error: call its constructor as it was called, then restore what was
    changed on it since (a line number found later, its message)."""
    err = cls(*args, **kwargs)
    msg = state.pop("args", None)
    err.__dict__.update(state)
    if msg is not None:
        err.args = msg
    return err


class BeaconbotError(Exception):
    """Base class of every error caused by bad input."""

    def __new__(cls, *args, **kwargs):
        err = super().__new__(cls, *args)
        err._made_with = (args, kwargs)       # for pickling: subclasses' own signatures
        return err

    def __reduce__(self):
        state = {k: v for k, v in self.__dict__.items() if k != "_made_with"}
        state["args"] = self.args
        args, kwargs = getattr(self, "_made_with", (self.args, {}))
        return _rebuild, (type(self), args, kwargs, state)

    def line(self) -> str:
        """One line for stderr: what is wrong, where."""
        return str(self)
