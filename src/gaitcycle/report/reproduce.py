"""The papers' printed numbers against ours: one table per paper, with a verdict per row.

A row is *matches to printed digits* when |ours − printed| is at most half a unit of the
last printed digit; *differs (explained: see docs)* when the difference has a documented
cause; otherwise *differs (unexplained)*, which makes ``gaitcycle reproduce`` exit
non-zero.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Row", "PaperTable", "PAPERS", "reproduce", "last_unit", "verdict"]

MATCH = "matches to printed digits"
EXPLAINED = "differs (explained: see docs)"
UNEXPLAINED = "differs (unexplained)"


def last_unit(printed: str) -> float:
    """One unit in the last printed digit of the decimal string ``printed``."""
    s = printed.strip().lower().replace("−", "-")
    exp = 0
    if "e" in s:
        s, e = s.split("e")
        exp = int(e)
    dec = len(s.split(".")[1]) if "." in s else 0
    return 10.0 ** (exp - dec)


def verdict(printed, ours, explanation: str = "") -> tuple[str, float]:
    """(verdict, worst difference in units of the last printed digit) for scalars or arrays."""
    p_list = printed if isinstance(printed, (list, tuple)) else [printed]
    o_list = np.atleast_1d(np.asarray(ours, dtype=float)).ravel().tolist()
    if len(p_list) != len(o_list):
        raise ValueError(f"printed has {len(p_list)} values, ours {len(o_list)}")
    worst = 0.0
    for p, o in zip(p_list, o_list):
        pv = float(str(p).replace("−", "-"))
        worst = max(worst, abs(o - pv) / last_unit(str(p)))
    if worst <= 0.5 + 1e-9:
        return MATCH, worst
    return (EXPLAINED if explanation else UNEXPLAINED), worst


@dataclass(frozen=True)
class Row:
    quantity: str
    location: str
    printed: str
    ours: str
    diff: str
    verdict: str
    note: str = ""


@dataclass(frozen=True)
class PaperTable:
    paper: str
    title: str
    rows: list
    doc: str
    figures: list = field(default_factory=list)

    @property
    def unexplained(self) -> int:
        return sum(r.verdict == UNEXPLAINED for r in self.rows)


def _fmt(v) -> str:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    txt = ", ".join(f"{x:.7g}" for x in a)
    return txt if a.size == 1 else f"[{txt}]"


def make_row(quantity, location, printed, ours, explanation="") -> Row:
    """``printed``: decimal string or list of strings, as printed in the paper.

    ``ours = None`` means we find no such quantity (e.g. an empty basin): it can only be
    explained or unexplained.
    """
    if ours is None:
        ptxt = printed if isinstance(printed, str) else "[" + ", ".join(printed) + "]"
        return Row(quantity, location, ptxt, "none", "—", EXPLAINED if explanation else UNEXPLAINED, explanation)
    v, units = verdict(printed, ours, explanation)
    ptxt = printed if isinstance(printed, str) else "[" + ", ".join(printed) + "]"
    p_arr = np.atleast_1d(np.asarray([float(str(x).replace("−", "-")) for x in (printed if isinstance(printed, (list, tuple)) else [printed])]))
    o_arr = np.atleast_1d(np.asarray(ours, dtype=float)).ravel()
    diff = float(np.max(np.abs(o_arr - p_arr)))
    return Row(quantity, location, ptxt, _fmt(ours), f"{diff:.2g} ({units:.2g} u)", v, explanation)


# --- the papers --------------------------------------------------------------------------


def _makarenkov(quick: bool, outdir=None) -> PaperTable:
    from ..theory.simplest_melnikov import analyse, table_rows

    rows = []
    for r in table_rows(analyse("long")):
        printed = [_printed_text(p) for p in np.atleast_1d(np.asarray(r["paper"], dtype=float)).ravel()]
        m = re.match(r"^(\(\d+\.\d+\)|Sec\. [\d.]+|after \(\d+\.\d+\):?)\s*(.*)$", r["label"])
        loc, qty = (m.group(1), m.group(2)) if m else ("", r["label"])
        rows.append(make_row(qty or r["key"], loc, printed[0] if len(printed) == 1 else printed, r["computed"], r["note"]))
    figures = _figures("makarenkov", outdir)
    return PaperTable("makarenkov", "Makarenkov: the simplest walker's cycle from the zero-slope family", rows,
                      "docs/melnikov.md", figures)


def _figures(paper: str, outdir) -> list[str]:
    """Figures of a paper's reproduction written to ``outdir`` (PNG and SVG)."""
    if outdir is None:
        return []
    from pathlib import Path

    import gaitcycle as gc

    from ..plot import gait as gplot

    out = []
    model = {"makarenkov": "simplest", "freidovich": "compass", "fridman": "torso3"}[paper]
    try:
        m = gc.get_model(model)
    except ValueError:
        return out
    g = gc.find_gait(m)
    walk = gc.simulate(m.system, g.state, g.params, 4)
    stem = str(Path(outdir) / f"{paper}_")
    out += gplot.save(gplot.phase_portrait(m, walk), stem + "phase_portrait")
    out += gplot.save(gplot.time_series(m, walk), stem + "time_series")
    out += gplot.save(gplot.multipliers_plot(g), stem + "multipliers")
    return out


def _printed_text(p: float) -> str:
    from ..theory.simplest_melnikov import _last_unit

    u = _last_unit(float(p))
    dec = max(0, -int(round(math.log10(u))))
    return f"{p:.{dec}f}"


def _fridman(quick: bool, outdir=None) -> PaperTable:
    from ..theory import torso3 as t3

    r = t3.predict()
    doc = "docs/torso3.md"
    fitted = f"fitted: the unprinted I3, r3 are identified from T and Q* ({doc})"
    rows = [
        make_row("step time T [s]", "Sec. IV.C", "0.2310", r["step_time"], fitted),
        make_row("fixed point Q* = q̇1(0)² [1/s²]", "(37)", "2.4408", r["Q_star"], fitted),
        make_row("q̇1(0) [rad/s]", "Sec. IV.C", "-1.5623", r["qdot1_0"]),
        make_row("q̇1(T) [rad/s]", "Sec. IV.C", "-1.8599", r["qdot1_T"],
                 f"2.5% off: the paper leaves parameters unprinted beyond I3, r3 ({doc})"),
        make_row("q̇3(0) [rad/s]", "Sec. IV.C", "-0.8015", r["qdot_0"][2],
                 f"20% off, same cause; the reference slopes at q1(0) come from the impact map ({doc})"),
        make_row("contraction δ", "(39)", "0.8377", r["delta"],
                 f"(38) and (39) agree only if slope = δ²; ours: slope {r['slope']:.5f} = δ² ({doc})"),
    ]
    fm = t3.failure_modes(r)
    rows.append(make_row("basin of q̇1(0) [rad/s]", "Sec. IV.C", ["-2.5534", "-1.5492"],
                         fm["basin"] if fm["basin"] else None,
                         f"falling back (q̇1(0) > {fm['failure_modes'][0]['qdot1_0_above']:.4f}) and loss of contact "
                         f"(q̇1(0) < {fm['failure_modes'][1]['qdot1_0_below']:.4f}) overlap: no physical start; "
                         f"the paper's text swaps the two failure modes ({doc})"))
    mus = [row[0] for row in t3.TABLE_I][: 2 if quick else None]
    for row, ours in zip(t3.TABLE_I, t3.table_one(mus=mus, scale_torso_inertia=True)):
        why = f"Table I is smooth and near-linear in μ as printed, but its values differ at the identified parameters ({doc})"
        rows.append(make_row(f"T^μ [s], μ = {row[0]:g}", "Table I", f"{row[1]:.8f}", ours["step_time"], why))
        rows.append(make_row(f"Q*, μ = {row[0]:g}", "Table I", f"{row[2]:.6f}", ours["Q_star"], why))
    figures = []
    if outdir is not None:
        from pathlib import Path

        from ..plot import gait as gplot

        walk = t3.closed_loop(r["qdot1_0"], steps=4)["walk"]
        stem = str(Path(outdir) / "fridman_")
        figures += gplot.save(gplot.time_series(t3.model, walk, title="Three-link biped: joint angles (cf. Figs. 2-3)"),
                              stem + "time_series")
        figures += gplot.save(gplot.phase_portrait(t3.model, walk), stem + "phase_portrait")
    return PaperTable("fridman", "Fridman, Aoustin, Plestan: three-link biped with a heavy torso", rows, doc, figures)


def _freidovich(quick: bool, outdir=None) -> PaperTable:
    import gaitcycle as gc

    from ..families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
    from ..theory import vhc_search

    doc = "docs/vhc.md"
    rows = [make_row(r["quantity"], r["location"], r["printed"], r["ours"], r.get("explanation", ""))
            for r in vhc_search.reproduction_rows()]
    # shooting (problem (10)) at 2.87 deg, independent of the reduced search
    m = gc.get_model("compass")
    g = gc.find_gait(m, gait="stable")
    rows.append(make_row("stable cycle by shooting (10): q(0+), q̇(0+)", "(29)",
                         ["0.21689", "-0.31708", "-1.08428", "-0.39728"], g.state))
    # stability in the slope: the stable cycle period-doubles "at about 4.4°"
    prob = GaitProblem(m, "slope", params={"slope": math.radians(2.87)}, gait="stable")
    up = continuation(prob, PseudoArclength(), ContinuationOptions(p_max=math.radians(5.0), ds=2e-3, ds_max=4e-3,
                                                                     max_points=400))
    pds = up.special("period-doubling")
    rows.append(make_row("end of stability of the stable cycle (period doubling) [deg]", "Sec. IV, Fig. 4",
                         "4.4", math.degrees(pds[0].param) if pds else None,
                         "" if pds else "no period doubling found below 5 deg"))
    figures = _figures("freidovich", outdir)
    if outdir is not None:  # the bifurcation diagram: q1(0+) and |μ| along the stable branch
        from pathlib import Path

        from ..plot.branch import figure, plot_branch, plot_multipliers

        fig, ax = figure(2, 1)
        plot_branch(up, coord=0, ax=ax[0][0], scale=180.0 / math.pi)
        ax[0][0].set_xlabel("slope ψ [deg]")
        ax[0][0].set_ylabel("q₁(0+) [rad]")
        plot_multipliers(up, ax=ax[0][1])
        fig.tight_layout()
        for ext in ("png", "svg"):
            path = str(Path(outdir) / f"freidovich_branch.{ext}")
            fig.savefig(path, dpi=120)
            figures.append(path)
        import matplotlib.pyplot as plt

        plt.close(fig)
    return PaperTable("freidovich", "Freidovich, Mettin, Shiriaev, Spong: compass-gait cycles by virtual constraints",
                      rows, doc, figures)


PAPERS: dict[str, Callable[..., PaperTable]] = {"makarenkov": _makarenkov, "freidovich": _freidovich,
                                                "fridman": _fridman}


def reproduce(which: str = "all", quick: bool = True, outdir=None) -> list[PaperTable]:
    names = list(PAPERS) if which == "all" else [which]
    for n in names:
        if n not in PAPERS:
            raise ValueError(f"unknown paper {n!r}; choose from: {', '.join(PAPERS)} or all")
    return [PAPERS[n](quick, outdir) for n in names]
