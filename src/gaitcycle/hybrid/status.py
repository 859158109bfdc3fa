"""Status codes that carry their messages, in the manner of optimistix's ``RESULTS``.

A numerical outcome (a stride that fell, a corrector that did not converge) is a result,
carried as an integer array so that a batch never raises; the message that explains it
to a user belongs to the code, in one place. Each member is declared as
``NAME = code, "message"``:

    >>> from gaitcycle.hybrid.status import Status
    >>> class Outcome(Status):
    ...     OK = 0, "done"
    ...     LOST = 1, "the walker was lost"
    >>> Outcome(1).describe(), int(Outcome.LOST), Outcome.of(1.0) is Outcome.LOST
    ('the walker was lost', 1, True)

The members are ``IntEnum`` members, so ``jnp.where(ok, Outcome.OK, status)`` and
``int(status) == Outcome.OK`` work as with plain integers.
"""

from __future__ import annotations

import enum

__all__ = ["Status"]


class Status(enum.IntEnum):
    """Base of gaitcycle's status enumerations: each member is an int code with its message."""

    def __new__(cls, code: int, message: str = ""):
        obj = int.__new__(cls, code)
        obj._value_ = code
        obj._message = message
        return obj

    @property
    def message(self) -> str:
        """The user-facing message of this outcome."""
        return self._message

    def describe(self) -> str:
        """The user-facing message of this outcome (``message``)."""
        return self._message

    @classmethod
    def of(cls, code) -> "Status":
        """The member for ``code``: an int, or a scalar array returned by a compiled computation."""
        return cls(int(code))
