"""The Typer app of ``gaitcycle``: find, continue and analyse walking gaits from the command line.

Each command lives in its own module under ``gaitcycle.cli`` and registers itself
through ``register(app)``; ``COMMAND_MODULES`` lists them in help order. The script's entry
point is ``gaitcycle.cli.main:main``, which hands a call to a running ``gaitcycle serve``
or runs it here.

The app's group is the CLI's one error boundary (``common.run_command``): parse errors,
``GaitcycleError``\\ s, a model's ``ValueError``, Ctrl-C and unexpected exceptions all end
as one ``error:`` line (plus ``hint:``) and a documented exit code, in the installed
script, under ``typer.testing.CliRunner`` and in ``gaitcycle serve`` alike.
"""

from __future__ import annotations

import importlib
import sys
from typing import Annotated, Optional

import typer
from typer.core import TyperGroup

from . import common

COMMAND_MODULES = ("gaitcycle.cli.basic", "gaitcycle.cli.continuation", "gaitcycle.cli.report", "gaitcycle.cli.melnikov", "gaitcycle.cli.reproduce", "gaitcycle.cli.torso3", "gaitcycle.cli.basin", "gaitcycle.cli.vhc", "gaitcycle.cli.design", "gaitcycle.cli.prove", "gaitcycle.cli.serve")


class _Group(TyperGroup):
    """The root group: every parse error and every command's exception passes here."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        args = common.legacy_range_args(list(sys.argv[1:] if args is None else args))
        common.STATE.debug, common.STATE.command, common.STATE.interrupt_note = False, "", ""
        common.STATE.interrupted = False
        common.STATE.json = "--json" in args
        clicks, exits, aborts = common.click_classes()
        try:
            rv = super().main(args, prog_name or "gaitcycle", complete_var, standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
        except exits as e:
            code = e.exit_code
        except clicks as e:
            code = common.handle(e)
        except aborts:
            code = common.handle(KeyboardInterrupt())
        except (Exception, KeyboardInterrupt) as e:  # raised outside a command (e.g. while resolving it)
            code = common.handle(e)
        if not standalone_mode:
            return code
        sys.exit(code)

    def invoke(self, ctx):
        return common.run_command(lambda: super(_Group, self).invoke(ctx))


app = typer.Typer(
    name="gaitcycle",
    cls=_Group,
    help="Walking limit cycles of hybrid mechanical systems: gaits, stability, continuation, basins.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    # click's plain help, not typer's rich panels: rendering through rich (and importing its
    # markdown reader) was about half of `gaitcycle --help` (benchmarks/RESULTS.md, session 5)
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _show_version(value: bool) -> None:
    if value:
        print(f"gaitcycle {common.version()}")
        raise typer.Exit(0)


@app.callback()
def _root(
    ctx: typer.Context,
    debug: Annotated[bool, typer.Option("--debug", help="On an internal error, print the full traceback (or set GAITCYCLE_DEBUG=1).")] = False,
    version: Annotated[
        Optional[bool],
        typer.Option("--version", "-V", help="Print the version and exit.", is_eager=True, callback=_show_version),
    ] = None,
):
    """Walking limit cycles of hybrid mechanical systems: gaits, stability, continuation, basins.

    Exit codes: 0 ok; 1 the computation failed, or an internal error; 2 usage error; 130 interrupted.
    """
    common.STATE.debug = debug
    common.STATE.command = ctx.invoked_subcommand or ""


for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app)
