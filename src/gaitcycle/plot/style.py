"""The one figure style: units on every axis, legends outside the data, a colour-blind-safe palette.

* ``STYLE_FILE``: gaitcycle's matplotlib style (``gaitcycle.mplstyle``, shipped with the
  package): the Okabe–Ito palette, font sizes that read at a column width (8.5 cm), text kept
  as text in SVG and PDF. ``context(style)`` applies it, then the user's ``style`` (a path to
  a ``.mplstyle`` file or a name matplotlib knows), for the figures drawn inside it::

      with gaitcycle.plot.style.context("seaborn-v0_8-paper"):
          fig = plot_basin(basin)

* ``axis_label(model, name)``: ``"θ̇ [rad/s]"`` from the model's units (``Model.units``,
  ``ModelInfo.unit``): ``"t (dimensionless)"`` for the simplest walker, whose time is in units
  of √(l/g); ``param_label(model, name)`` likewise for a parameter (``Param.unit``).
* ``legend_outside(ax)``: the legend beside the axes, never over the data.
* ``save_figure(fig, path, fmt=..., metadata=...)``: PNG, SVG or PDF (vector) by the path's
  extension or ``fmt``; the caption (the sources cited, which titles do not carry) and the
  provenance (package version, model, parameters, integrator settings:
  ``gaitcycle.io.meta.provenance``) go into the file's own metadata: PNG text chunks, SVG
  ``<metadata>``, the PDF's Subject and Keywords.

matplotlib is imported lazily, inside the functions.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
from pathlib import Path

__all__ = ["FORMATS", "OKABE_ITO", "STYLE_FILE", "axis_label", "caption", "context", "figure_formats", "legend_outside", "param_label",
           "resolve_style", "save_figure", "short_title"]

STYLE_FILE = Path(__file__).with_name("gaitcycle.mplstyle")
FORMATS = ("png", "svg", "pdf")
#: Okabe & Ito (2008): blue, orange, bluish green, vermillion, reddish purple, sky blue, yellow, black
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000")

_SYMBOLS = {"theta": "θ", "phi": "φ", "q1": "q₁", "q2": "q₂", "q3": "q₃", "r": "r", "x_foot": "x_foot",
            "alpha": "α", "slope": "γ", "psi": "ψ"}


def resolve_style(style) -> list:
    """The styles to apply: gaitcycle's file, then ``style`` (a path or a matplotlib style name).

    A path that does not exist and a name matplotlib does not know raise ``ValueError`` listing
    what would be accepted."""
    out: list = [str(STYLE_FILE)]
    if style is None or str(style).strip() == "":
        return out
    text = str(style)
    p = Path(text).expanduser()
    if p.suffix == ".mplstyle" or p.exists() or "/" in text:
        if not p.is_file():
            raise ValueError(f"--style {text}: no such style file")
        out.append(str(p))
        return out
    import matplotlib.style as mstyle

    if text not in mstyle.available:
        raise ValueError(f"--style {text!r} is neither a file nor a matplotlib style; matplotlib knows: "
                         f"{', '.join(sorted(mstyle.available))}")
    out.append(text)
    return out


_FORMATS: contextvars.ContextVar[tuple[str, ...]] = contextvars.ContextVar("gaitcycle_figure_formats",
                                                                          default=("png", "svg"))


def figure_formats() -> tuple[str, ...]:
    """The file types that writers of several files per figure (``plot.gait.save``, ``reproduce``)
    write: png and svg unless a ``context(formats=...)`` says otherwise."""
    return _FORMATS.get()


@contextlib.contextmanager
def context(style=None, formats=None):
    """Draw inside gaitcycle's style, with ``style`` (path or name) applied on top; ``formats``:
    the file types of ``figure_formats()`` inside it."""
    import matplotlib.pyplot as plt

    token = None
    if formats is not None:
        bad = [f for f in formats if f not in FORMATS]
        if bad or not formats:
            raise ValueError(f"figure formats {list(formats)!r}: choose from png, svg, pdf")
        token = _FORMATS.set(tuple(formats))
    try:
        with plt.style.context(resolve_style(style)):
            yield
    finally:
        if token is not None:
            _FORMATS.reset(token)


def _unit_text(unit: str) -> str:
    return " (dimensionless)" if unit in ("1", "") else f" [{unit}]"


def _info(model):
    """The ``ModelInfo`` of a Model, a ModelInfo, or a registered model's name (None: unknown)."""
    if model is None:
        return None
    if hasattr(model, "unit"):
        return model
    if isinstance(model, str):
        from ..models import describe_models

        return next((i for i in describe_models() if i.name == model), None)
    return model.info


def short_title(model) -> str:
    """The model's title without the source it cites (``"Simplest passive walker"``): the
    citation belongs in the caption."""
    info = _info(model)
    title = info.title if info is not None else str(model)
    return title.split(" (")[0] if title.endswith(")") else title


def caption(model, what: str = "") -> str:
    """``what``, then the model's title and citation: the text a figure's caption carries."""
    info = _info(model)
    if info is None:
        return what
    return " ".join(x for x in (what, f"Model: {info.title}.", f"Source: {info.citation}." if info.citation else "") if x)


def axis_label(model, name: str) -> str:
    """``symbol [unit]`` of a state coordinate, of ``"time"``, or of a parameter of ``model``."""
    info = _info(model)
    if info is None:
        return name
    if name == "time":
        return "t" + _unit_text(info.unit("time"))
    if name in {p.name for p in info.params} and name not in info.state_names:
        return param_label(model, name)
    dot = name.endswith("_dot")
    base = name[:-4] if dot else name
    sym = _SYMBOLS.get(base, base) + ("\u0307" if dot else "")
    return sym + _unit_text(info.unit(name))


def param_label(model, name: str, scale: float = 1.0) -> str:
    """``name (symbol) [unit]`` of a parameter (× scale when the axis is scaled)."""
    info = _info(model)
    p = next((q for q in info.params if q.name == name), None) if info is not None else None
    if p is None:
        return name + ("" if scale == 1.0 else f" × {scale:g}")
    unit = p.unit
    sym = f" {p.symbol}" if p is not None and p.symbol and p.symbol != name else ""
    return f"{name}{sym}" + ("" if scale == 1.0 else f" × {scale:g}") + _unit_text(unit)


def legend_outside(ax, **kw):
    """The legend to the right of ``ax`` (outside the data); nothing when no artist is labelled."""
    handles, labels = ax.get_legend_handles_labels()
    handles, labels = kw.pop("handles", handles), kw.pop("labels", labels)
    if not handles:
        return None
    return ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def _fmt_of(path: Path, fmt: str | None) -> str:
    ext = path.suffix.lower().lstrip(".")
    if fmt is None:
        if ext not in FORMATS:
            raise ValueError(f"figure {path}: unknown extension {path.suffix!r}; use .png, .svg or .pdf")
        return ext
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: choose png, svg or pdf")
    return fmt


def save_figure(fig, path, *, fmt: str | None = None, caption: str = "", metadata: dict | None = None,
                close: bool = True, dpi: float | None = None) -> str:
    """Write ``fig`` to ``path`` as PNG (raster, 200 dpi) or SVG/PDF (vector), with its caption and
    provenance (``metadata``, JSON) in the file's own metadata; returns the path."""
    path = Path(path)
    kind = _fmt_of(path, fmt)
    record = json.dumps({"caption": caption, **(metadata or {})}, default=str, sort_keys=True)
    if kind == "png":
        meta = {"Software": "gaitcycle", "Description": caption, "gaitcycle": record}
    elif kind == "svg":
        meta = {"Creator": "gaitcycle", "Description": record, "Title": caption or None}
    else:
        meta = {"Creator": "gaitcycle", "Subject": caption, "Keywords": record}
    # bbox "tight": the canvas grows to take in legends placed outside the axes
    fig.savefig(path, format=kind, dpi=dpi if dpi else None, bbox_inches="tight", pad_inches=0.05,
                metadata={k: v for k, v in meta.items() if v is not None})
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return str(path)
