"""``gaitcycle``: find, continue and analyse walking gaits from the command line.

Each command lives in its own module under ``gaitcycle.cli`` and registers itself
through ``register(app)``; ``COMMAND_MODULES`` lists them in help order.
"""

from __future__ import annotations

import importlib

import typer

COMMAND_MODULES = ("gaitcycle.cli.basic", "gaitcycle.cli.continuation", "gaitcycle.cli.report", "gaitcycle.cli.melnikov", "gaitcycle.cli.reproduce", "gaitcycle.cli.torso3", "gaitcycle.cli.basin", "gaitcycle.cli.vhc")

app = typer.Typer(
    name="gaitcycle",
    help="Walking limit cycles of hybrid mechanical systems: gaits, stability, continuation, basins.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
