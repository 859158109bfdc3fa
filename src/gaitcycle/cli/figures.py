"""The figure options every drawing command shares: ``--plot PATH``, ``--format png|svg|pdf``, ``--style``.

``--format`` picks the file type (SVG and PDF are vector); without it the type comes from
the path's extension (.png, .svg, .pdf), and a path without one gets ``.png``. A format and
an extension that disagree are a usage error (exit 2). ``--style`` applies a matplotlib
style file (PATH) or a style matplotlib knows (NAME) on top of gaitcycle's own
(``gaitcycle.plot.style``). Every figure records its caption (the model and the source it
cites) and its provenance (package version, model, parameters, integrator settings) in the
file's metadata.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..plot.style import FORMATS as FIGURE_FORMATS  # the style module's own list (no matplotlib at import)
from .common import CliError, check_output, write_output

FIGURE_SUFFIXES = tuple(f".{f}" for f in FIGURE_FORMATS)

FormatOpt = Annotated[Optional[str], typer.Option(
    "--format", help="Figure file type: png, svg or pdf (svg and pdf are vector); default: from the --plot extension.")]
StyleOpt = Annotated[Optional[str], typer.Option(
    "--style", help="A matplotlib style file (PATH) or style name (NAME) applied on top of gaitcycle's figure style.")]


def figure_path(plot, fmt: str | None, *, what: str = "--plot") -> tuple[Path, str]:
    """(path, format) of a figure option, checked before any computation."""
    if fmt is not None:
        fmt = fmt.strip().lower().lstrip(".")
        if fmt not in FIGURE_FORMATS:
            raise CliError(f"--format {fmt!r}: unknown figure format", "choose one of png, svg, pdf")
    p = Path(plot)
    ext = p.suffix.lower().lstrip(".")
    if ext == "" and str(plot).strip() != "":
        p = p.with_name(p.name + f".{fmt or 'png'}")
        ext = fmt or "png"
    if fmt is not None and ext in FIGURE_FORMATS and ext != fmt:
        raise CliError(f"{what} {plot} ends in .{ext} but --format is {fmt}", f"write {what} {p.with_suffix('.' + fmt)}, or drop --format")
    check_output(p, what=what, suffixes=FIGURE_SUFFIXES)
    return p, ext


def check_style(style: str | None) -> None:
    """A ``--style`` that names no file and no matplotlib style is a usage error, before computing."""
    if style is None:
        return
    from ..plot.style import resolve_style

    try:
        resolve_style(style)
    except ValueError as e:
        raise CliError(str(e), "give a .mplstyle file or a name from matplotlib.style.available") from None


@contextlib.contextmanager
def drawing(style: str | None):
    """Draw the figures inside gaitcycle's style and the user's ``--style``."""
    from ..plot.style import context

    with context(style):
        yield


def write_figure(fig, path: Path, fmt: str, *, model=None, params=None, integrator=None, caption: str = "",
                 what: str = "--plot", **more) -> None:
    """Write ``fig`` atomically, with its caption and provenance in the file's metadata."""
    from ..io.meta import provenance
    from ..plot.style import caption as model_caption
    from ..plot.style import save_figure

    meta = provenance(model=model, params=params, integrator=integrator, **more)
    text = model_caption(model, caption) if model is not None else caption
    write_output(path, lambda tmp: save_figure(fig, tmp, fmt=fmt, caption=text, metadata=meta), what=what)
