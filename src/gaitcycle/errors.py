"""The expected failures of gaitcycle: one base class, each with a reason and a hint.

Two kinds, told apart by what the user should do next:

- ``UsageError`` (also a ``ValueError``): the input is wrong (an unknown model or
  parameter, a value out of range, a malformed option). The CLI exits 2.
- ``ComputationError`` (also a ``RuntimeError``): the input is fine but the computation
  failed or its result failed its own checks (no gait, a fall, a lost branch, a
  degenerate solution, a solver failure). The CLI exits 1.

``kind`` is the short name written into the CLI's JSON error object
``{"error": reason, "hint": hint, "kind": kind}``.

    >>> from gaitcycle.errors import ComputationError
    >>> e = ComputationError("the reduced family was lost at slope = 0.07", "start closer to a known cycle")
    >>> e.exit_code, e.kind
    (1, 'computation')
"""

from __future__ import annotations

__all__ = ["ComputationError", "GaitcycleError", "RefusedResult", "UsageError"]


class GaitcycleError(Exception):
    """An expected failure: ``reason`` (one line) and ``hint`` (what to try next)."""

    kind = "error"
    exit_code = 1

    def __init__(self, reason: str, hint: str = ""):
        super().__init__(f"{reason}. {hint}" if hint else reason)
        self.reason, self.hint = reason, hint

    def __reduce__(self) -> tuple[type[GaitcycleError], tuple[str, str], dict[str, object]]:
        # rebuilt from reason and hint (and any attribute a subclass adds) when it crosses a
        # process (a paper of `reproduce all`, a Dask task), not from the joined message
        return type(self), (self.reason, self.hint), self.__dict__


class UsageError(GaitcycleError, ValueError):
    """The input is wrong: bad option, bad value, unknown model or parameter (CLI exit 2)."""

    kind = "usage"
    exit_code = 2


class ComputationError(GaitcycleError, RuntimeError):
    """A computation failed: no gait, a fall, a lost branch, a solver failure (CLI exit 1)."""

    kind = "computation"
    exit_code = 1


class RefusedResult(ComputationError):
    """A result failed its own checks (residual, period, finiteness) and is refused (CLI exit 1)."""

    kind = "refused"
