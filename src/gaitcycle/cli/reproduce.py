"""``reproduce``: every printed number of the three papers against ours, one table per paper."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .basic import JsonOpt
from .common import CliError, cli_errors, emit_json


@cli_errors
def reproduce_cmd(
    paper: Annotated[str, typer.Argument(help="makarenkov, freidovich, fridman or all.")] = "all",
    out: Annotated[str, typer.Option("--out", help="Directory for the figures (PNG and SVG).")] = "reproduction",
    full: Annotated[bool, typer.Option("--full", help="The long variants (more slopes, tighter grids).")] = False,
    json: JsonOpt = False,
):
    """Run the papers' reproductions; print printed vs ours with a verdict. Exits 1 on an unexplained difference."""
    from rich.console import Console
    from rich.progress import Progress
    from rich.markup import escape
    from rich.table import Table

    from ..report.reproduce import PAPERS, UNEXPLAINED

    names = list(PAPERS) if paper == "all" else [paper]
    for n in names:
        if n not in PAPERS:
            raise CliError(f"unknown paper {n!r}", f"choose from: {', '.join(PAPERS)} or all")
    outdir = Path(out)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"cannot create {out}: {e.strerror}", "check the path") from None
    tables = []
    with Progress(console=Console(stderr=True), transient=True, disable=json) as bar:
        task = bar.add_task("reproducing", total=len(names))
        for n in names:
            bar.update(task, description=f"reproducing {n}")
            tables.append(PAPERS[n](not full, outdir))
            bar.advance(task)
    if json:
        emit_json({t.paper: {"title": t.title, "doc": t.doc, "figures": t.figures, "unexplained": t.unexplained,
                             "rows": [r.__dict__ for r in t.rows]} for t in tables})
    else:
        con = Console(width=160)
        for t in tables:
            tab = Table(title=t.title, show_lines=False, title_justify="left")
            for col in ("quantity", "where", "printed", "ours", "difference", "verdict"):
                tab.add_column(col, overflow="fold")
            notes = []
            for r in t.rows:
                style = "red" if r.verdict == UNEXPLAINED else ("yellow" if r.verdict.startswith("differs") else "green")
                mark = ""
                if r.note:
                    notes.append(r.note)
                    mark = f" [{len(notes)}]"
                cells = [escape(c) for c in (r.quantity, r.location, r.printed, r.ours, r.diff)]
                tab.add_row(*cells, f"[{style}]{escape(r.verdict + mark)}[/]")
            con.print(tab)
            for i, n in enumerate(notes, 1):
                con.print(escape(f"  [{i}] {n}"))
            con.print(escape(f"  details: {t.doc}; figures: {', '.join(t.figures) or 'none'}") + "\n")
    if any(t.unexplained for t in tables):
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("reproduce")(reproduce_cmd)
