"""``reproduce``: every printed number of the three papers against ours, one table per paper."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from . import common
from .basic import JsonOpt
from .common import CliError, emit_json
from .figures import FIGURE_FORMATS, StyleOpt, check_style


def reproduce_cmd(
    paper: Annotated[str, typer.Argument(help="makarenkov, freidovich, fridman or all.")] = "all",
    out: Annotated[str, typer.Option("--out", help="Directory for the figures (PNG and SVG unless --format says).")] = "reproduction",
    full: Annotated[bool, typer.Option("--full", help="The long variants (more slopes, tighter grids).")] = False,
    fmt: Annotated[Optional[list[str]], typer.Option("--format", help="Figure file type png, svg or pdf; repeat for several (default: png and svg).")] = None,
    style: StyleOpt = None,
    json: JsonOpt = False,
):
    """Run the papers' reproductions; print printed vs ours with a verdict. Exits 1 on an unexplained difference."""
    from rich.console import Console
    from rich.progress import Progress
    from rich.markup import escape
    from rich.table import Table

    from ..report.reproduce import PAPERS, UNEXPLAINED, reproduce_papers

    names = list(PAPERS) if paper == "all" else [paper]
    for n in names:
        if n not in PAPERS:
            raise CliError(f"unknown paper {n!r}", f"choose from: {', '.join(PAPERS)} or all")
    formats = None
    if fmt:
        formats = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in fmt))
        bad = [f for f in formats if f not in FIGURE_FORMATS]
        if bad:
            raise CliError(f"--format {bad[0]!r}: unknown figure format", "choose png, svg or pdf (repeat --format for several)")
    check_style(style)
    outdir = Path(out)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"cannot create {out}: {e.strerror}", "check the path") from None
    common.STATE.interrupt_note = (f"the figures of a paper that had finished are in {out}; "
                                   "the tables are printed once every paper is done: run it again")
    with Progress(console=Console(stderr=True), transient=True, disable=json) as bar:
        task = bar.add_task(f"reproducing {', '.join(names)}", total=len(names))
        tables = reproduce_papers(names, not full, outdir, style=style, formats=formats,
                                  done=lambda n: bar.advance(task))
    if json:
        emit_json({t.paper: {"title": t.title, "doc": t.doc, "figures": t.figures, "unexplained": t.unexplained,
                             "columns": t.columns, "default": t.default, "rows": [r.__dict__ for r in t.rows]}
                   for t in tables})
    else:
        con = Console(width=160)
        for t in tables:
            tab = Table(title=t.title, show_lines=False, title_justify="left")
            if t.columns:  # one column per reading, the default's verdict per row
                heads = ("quantity", "where", "printed",
                         *(f"{c} (default)" if c == t.default else c for c in t.columns), "verdict (per reading)")
            else:
                heads = ("quantity", "where", "printed", "ours", "difference", "verdict")
            for col in heads:
                tab.add_column(col, overflow="fold")
            notes = []
            for r in t.rows:
                style = "red" if r.verdict == UNEXPLAINED else ("yellow" if r.verdict.startswith("differs") else "green")
                mark = ""
                if r.note:
                    if r.note not in notes:
                        notes.append(r.note)
                    mark = f" [{notes.index(r.note) + 1}]"
                if t.columns:
                    vals = [r.readings.get(c, {}).get("ours", r.ours) for c in t.columns]
                    short = {"matches to printed digits": "match", UNEXPLAINED: "UNEXPLAINED"}
                    per = ", ".join(short.get(r.readings[c]["verdict"], "explained") if c in r.readings
                                    else short.get(r.verdict, "explained") for c in t.columns)
                    cells = [escape(c) for c in (r.quantity, r.location, r.printed, *vals)]
                    tab.add_row(*cells, f"[{style}]{escape(per + mark)}[/]")
                    continue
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
