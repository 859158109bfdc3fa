"""Shared CLI plumbing: parameter parsing, JSON output, and errors without tracebacks."""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from functools import wraps

import typer

__all__ = ["CliError", "cli_errors", "parse_sets", "parse_vector", "emit_json", "console"]


class CliError(Exception):
    """A user-facing failure: one-line reason and a hint."""

    def __init__(self, reason: str, hint: str = ""):
        super().__init__(reason)
        self.reason, self.hint = reason, hint


def console():
    from rich.console import Console

    return Console(stderr=True)


def cli_errors(fn: Callable) -> Callable:
    """Turn CliError, ValueError and numerical failures into ``error: ...`` + ``hint: ...``, exit 2."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        from ..cycles.gait import GaitNotFound

        try:
            return fn(*args, **kwargs)
        except CliError as e:
            _fail(e.reason, e.hint)
        except GaitNotFound as e:
            _fail(f"no gait found: {e.reason}", e.hint)
        except ValueError as e:
            _fail(str(e), "see `gaitcycle models` for models, parameters and valid ranges")

    return wrapper


def _fail(reason: str, hint: str) -> None:
    print(f"error: {reason}", file=sys.stderr)
    if hint:
        print(f"hint: {hint}", file=sys.stderr)
    raise typer.Exit(2)


_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(deg|rad)?\s*$")


def parse_number(text: str, *, what: str, angle_ok: bool = True) -> float:
    """A float with an optional ``deg``/``rad`` suffix (deg converted to rad)."""
    m = _NUM.match(text)
    if not m:
        raise CliError(f"{what}: {text!r} is not a number", "write e.g. 0.009, 1e-3 or 2.87deg")
    value, unit = float(m.group(1)), m.group(2)
    if unit == "deg":
        if not angle_ok:
            raise CliError(f"{what}: a 'deg' suffix is only allowed on angles", "give the value in its unit")
        value = math.radians(value)
    return value


def parse_sets(model, sets: Sequence[str] | None) -> dict[str, float]:
    """``NAME=VALUE`` pairs for ``model``'s parameters (validated later by the model)."""
    out: dict[str, float] = {}
    for item in sets or ():
        if "=" not in item:
            raise CliError(f"--set expects NAME=VALUE, got {item!r}", "e.g. --set slope=0.009")
        name, text = item.split("=", 1)
        name = name.strip()
        try:
            param = model.param(name)
        except ValueError as e:
            raise CliError(str(e), "see `gaitcycle models`") from None
        out[name] = parse_number(text, what=f"parameter {name}", angle_ok=param.angle)
    return out


def parse_vector(text: str, n: int, *, what: str, names: Sequence[str] = ()) -> list[float]:
    """Comma-separated numbers, exactly n of them."""
    parts = [s for s in text.replace(" ", "").split(",") if s != ""]
    vals = [parse_number(s, what=what) for s in parts]
    if len(vals) != n:
        listed = f" ({', '.join(names)})" if names else ""
        raise CliError(f"{what} needs {n} values{listed}, got {len(vals)}", f"e.g. {what} " + ",".join(["0.1"] * n))
    return vals


def emit_json(obj) -> None:
    print(json.dumps(obj, indent=None, allow_nan=True))
