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

__all__ = ["Row", "PaperTable", "PAPERS", "reproduce", "reproduce_papers", "last_unit", "make_reading_row", "verdict"]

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
    #: per reading of the paper (``PaperTable.columns``): {name: {"ours", "diff", "verdict"}};
    #: ``ours``/``diff``/``verdict`` above are those of the default reading
    readings: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PaperTable:
    paper: str
    title: str
    rows: list
    doc: str
    figures: list = field(default_factory=list)
    #: names of the readings shown side by side (empty: one column "ours")
    columns: list = field(default_factory=list)
    #: the reading whose values fill ``ours``
    default: str = ""

    @property
    def unexplained(self) -> int:
        return sum(r.verdict == UNEXPLAINED or any(v["verdict"] == UNEXPLAINED for v in r.readings.values())
                   for r in self.rows)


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


def make_reading_row(quantity, location, printed, values: dict, default: str, explanation="") -> Row:
    """A row with one value per reading: ``values`` = {reading: ours (None: no such quantity)}.

    Each reading gets its own verdict; the row's ``ours``/``diff``/``verdict`` are the
    ``default`` reading's. ``explanation`` (the numbered note) must name the cause of every
    difference in the row, for every reading."""
    per = {}
    for name, ours in values.items():
        r = make_row(quantity, location, printed, ours, explanation)
        per[name] = {"ours": r.ours, "diff": r.diff, "verdict": r.verdict}
    d = make_row(quantity, location, printed, values[default], explanation)
    note = explanation if any(v["verdict"] != MATCH for v in per.values()) else ""
    return Row(d.quantity, d.location, d.printed, d.ours, d.diff, d.verdict, note, per)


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
    walk = gc.simulate(m, g.state, g.params, 4)
    stem = str(Path(outdir) / f"{paper}_")
    out += gplot.save(gplot.phase_portrait(m, walk), stem + "phase_portrait")
    out += gplot.save(gplot.time_series(m, walk), stem + "time_series")
    out += gplot.save(gplot.multipliers_plot(g), stem + "multipliers")
    return out


def _printed_text(p: float) -> str:
    from ..theory.simplest_melnikov import printed_unit

    u = printed_unit(float(p))
    dec = max(0, -int(round(math.log10(u))))
    return f"{p:.{dec}f}"


def _fridman(quick: bool, outdir=None) -> PaperTable:
    from ..theory import torso3 as t3

    doc = "docs/torso3.md"
    readings = {"tq, I=0.406": ("tq", 0.406), "impact, I=0.406": ("impact", 0.406),
                "impact, I=0.0406": ("impact", 0.0406)}
    default = "impact, I=0.0406"
    res = {name: t3.assess(t3.reading_params(*key), table=False) for name, key in readings.items()}
    bound = t3.delta_bound(t3.params())
    mus = [row[0] for row in t3.TABLE_I][: 2 if quick else None]
    tables = {name: t3.table_one(t3.reading_params(*key), mus=mus, scale_torso_inertia=True)
              for name, key in readings.items()}
    tq, imp = res["tq, I=0.406"], res[default]
    two = (f"two-group inconsistency: T, Q* (and Table I) and the impact group J, q̇3(0)/q̇1(0) hold together "
           f"only near f_σ = 0; the tq fit matches T, Q* with min f_σ/f_σ(q1(0)) = {tq['f_sigma_ratio']:.3f} and "
           f"R_N down to {tq['R_N_min']:.3g} N, the impact fits match J, q̇3/q̇1 and give Q* = "
           f"{res['impact, I=0.406']['Q_star']:.3f}, {imp['Q_star']:.3f} ({doc})")
    J_txt = f"{t3.J_PRINTED:.4f}"
    ratio_txt = f"{t3.QDOT3_RATIO_PRINTED:.4f}"

    def row(q, loc, printed, key, why=two, scale=1.0):
        return make_reading_row(q, loc, printed, {n: (None if r[key] is None else scale * r[key])
                                                  for n, r in res.items()}, default, why)

    rows = [
        row("step time T [s]", "Sec. IV.C", "0.2310", "step_time"),
        row("fixed point Q* = q̇1(0)² [(rad/s)²]", "(37)", "2.4408", "Q_star"),
        row("q̇1(0) [rad/s]", "Sec. IV.C", "-1.5623", "qdot1_0"),
        row("q̇1(T) [rad/s]", "Sec. IV.C", "-1.8599", "qdot1_T"),
        row("q̇3(0) [rad/s]", "Sec. IV.C", "-0.8015", "qdot3_0"),
        row("J = q̇1(0)/q̇1(T) (34) (printed ratio)", "Sec. IV.C", J_txt, "J"),
        row("q̇3(0)/q̇1(0) (printed ratio)", "Sec. IV.C", ratio_txt, "qdot3_ratio"),
        row("q̇2(0) [rad/s]", "Sec. IV.C", "-1.5623", "qdot2_0",
            "misprint: the text prints \"q̇1(0) = −1.5623\" twice; a passive impact gives q̇2(0) = q̇1(0) only "
            f"if I ≈ 0.071 (with the impact group; tested) ({doc})"),
        row("contraction δ (39)", "Sec. IV.C", "0.8377", "delta",
            f"δ bound: with q̇(T) ∝ (1, 1, 0), δ = 1 − 2ML² sin²q1(0)/f_σ(T) ≥ {bound['delta_min']:.4f} for every "
            f"physical model (any I, I3, r3 ≥ 0, leg centre of mass, hip mass; {bound['delta_min_printed_r']:.4f} "
            f"with the printed r); 0.8377 is impossible, and lies within 1.3–2.9 % of the slope (38) ({doc})"),
        row("printed δ read as the slope dP/dQ (38)", "(38), Sec. IV.C", "0.8377", "slope",
            f"δ bound: the printed 0.8377 is not a possible δ, so it is read as the slope (38); the remaining "
            f"1.3–2.9 % is the two-group inconsistency (the slope depends on the whole step) ({doc})"),
        make_reading_row("leg inertia I [kg m²]", "Sec. IV.C", "0.406",
                         {n: key[1] for n, key in readings.items()}, default,
                         f"misprint: a 0.4 kg, 0.68 m leg with r = 0.215 m has I ≤ m r (L − r) = "
                         f"{0.4 * 0.215 * 0.465:.4f} kg m² (tested); 0.0406 is the physical reading ({doc})"),
    ]
    basin_why = ("misprint and unprinted protocol: σ² = f_σ²(q1(0)) Q + F(q1) reaches zero only for small Q, so the "
                 "fast end cannot be a fall-back in any model (the text swaps the failure modes; tested), and the "
                 "printed slow end Q = 1.5492² = 2.400 is 1.7 % below Q* = 2.4408, which would make the nominal step "
                 f"nearly stall; the closed-loop basin under our stated protocol is in {doc}")
    rows.append(make_reading_row("basin of q̇1(0) (1-D map) [rad/s]", "Sec. IV.C", ["-2.5534", "-1.5492"],
                                 {n: r["basin"] for n, r in res.items()}, default, basin_why))
    tab_why = ("two-group inconsistency: Table I belongs to the T/Q* group (its linear extrapolation to μ = 0.1 gives "
               "the printed T and Q*; tested); no regular reading reproduces that group, and the tq fit, which "
               f"matches μ = 0.1, has its m3 → ∞ limit at Q* ≈ 2.51, not 2.88 ({doc})")
    for i, (mu, T, Q) in enumerate(t3.TABLE_I[: len(mus)]):
        rows.append(make_reading_row(f"T^μ [s], μ = {mu:g}", "Table I", f"{T:.8f}",
                                     {n: tables[n][i]["step_time"] for n in readings}, default, tab_why))
        rows.append(make_reading_row(f"Q*, μ = {mu:g}", "Table I", f"{Q:.6f}",
                                     {n: tables[n][i]["Q_star"] for n in readings}, default, tab_why))
    mis = t3.printed_misprints()
    same = lambda v: {n: v for n in readings}  # noqa: E731  (a property of the printed numbers, not of a reading)
    rows.append(make_reading_row("m3 of the reference row (μ = 5e-6) [kg]", "Sec. IV.C", "20000",
                                 same(mis["m3_reference"]), default,
                                 "misprint: μ = 1/m3 = 5e-6 is m3 = 2e5 kg, as the table's own header says (tested)"))
    rows.append(make_reading_row("slope of Q* in μ (text: \"Q* ≈ Q*₀ + 4μ\")", "Sec. IV.C", "4",
                                 same(mis["table_Q_slope"]), default,
                                 "misprint: Table I's own differences give Q* ≈ Q*₀ − 4.5 μ (a minus; tested)"))
    if not quick:  # the closed-loop basin: 57 starts x 30 steps per reading (docs: the protocol)
        cl = {n: t3.closed_loop_basin(t3.reading_params(*key))["basin"] for n, key in readings.items()}
        rows.append(make_reading_row("basin of q̇1(0) (closed loop, printed start, μ_f = 0.8) [rad/s]", "Sec. IV.C",
                                     ["-2.5534", "-1.5492"], cl, default, basin_why))
    figures = []
    if outdir is not None:
        from pathlib import Path

        from ..plot import gait as gplot

        walk = t3.closed_loop(imp["qdot1_0"], steps=4)["walk"]
        stem = str(Path(outdir) / "fridman_")
        figures += gplot.save(gplot.time_series(t3.model, walk, title="Three-link biped: joint angles (cf. Figs. 2-3)"),
                              stem + "time_series")
        figures += gplot.save(gplot.phase_portrait(t3.model, walk), stem + "phase_portrait")
    return PaperTable("fridman", "Fridman, Aoustin, Plestan: three-link biped with a heavy torso (three readings)",
                      rows, doc, figures, columns=list(readings), default=default)


def _freidovich(quick: bool, outdir=None) -> PaperTable:
    import gaitcycle as gc

    from ..families import ContinuationOptions, GaitProblem, PseudoArclength, continuation
    from .freidovich import reproduction_rows

    doc = "docs/vhc.md"
    rows = [make_row(r["quantity"], r["location"], r["printed"], r["ours"], r.get("explanation", ""))
            for r in reproduction_rows()]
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
        from ..plot import gait as gplot

        figures += gplot.save(fig, str(Path(outdir) / "freidovich_branch"))  # the formats of plot.style.figure_formats()
    return PaperTable("freidovich", "Freidovich, Mettin, Shiriaev, Spong: compass-gait cycles by virtual constraints",
                      rows, doc, figures)


PAPERS: dict[str, Callable[..., PaperTable]] = {"makarenkov": _makarenkov, "freidovich": _freidovich,
                                                "fridman": _fridman}


def reproduce(which: str = "all", quick: bool = True, outdir=None, *, processes: int | None = None) -> list[PaperTable]:
    """The tables of one paper or of ``"all"`` (``reproduce_papers``, in processes of their own)."""
    names = list(PAPERS) if which == "all" else [which]
    for n in names:
        if n not in PAPERS:
            raise ValueError(f"unknown paper {n!r}; choose from: {', '.join(PAPERS)} or all")
    return reproduce_papers(names, quick, outdir, processes=processes)


# the papers by their cold time, longest first, so that the last one to start is the shortest
# (each alone, empty kernel cache, 2-core machine: fridman 120 s, freidovich 56 s, makarenkov 48 s)
_LONGEST_FIRST = ("fridman", "freidovich", "makarenkov")


def _paper(name: str, quick: bool, outdir, style, formats) -> PaperTable:
    from ..plot.style import context

    with context(style, formats=formats):
        return PAPERS[name](quick, outdir)


def _worker_ignores_ctrl_c() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller stops the run (and its workers) on Ctrl-C


def reproduce_papers(names, quick: bool = True, outdir=None, *, style=None, formats=None,
                     processes: int | None = None, done: Callable[[str], None] | None = None) -> list[PaperTable]:
    """The tables of the papers ``names``, in that order, with figures in ``style``/``formats``.

    Several papers run side by side, each in a process of its own (spawned, so with this
    process's settings: CPU devices, instruction set, kernel cache), at most ``processes`` at
    once (default: one per core); one paper, or ``processes=1``, runs in this process. The
    papers share only the kernel cache on disk, and a paper's numbers are the same wherever
    it runs (the same programs on the same inputs; ``tests/test_reproduce.py`` compares
    ``reproduce all`` with its snapshot). Why: a cold ``reproduce all`` is mostly XLA
    compiling the papers' kernels, one at a time on one core, so a second core was idle
    (issue 17). ``done(name)`` is called as each table is ready, in the order of ``names``.
    A paper's error is raised here; on any exception (Ctrl-C too) the workers are stopped.
    """
    import os

    names = list(names)
    n = len(names) if processes is None else int(processes)
    n = max(1, min(n, len(names), os.cpu_count() or 1))
    if n == 1:
        tables = []
        for name in names:
            tables.append(_paper(name, quick, outdir, style, formats))
            if done is not None:
                done(name)
        return tables

    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_ignores_ctrl_c)
    try:
        order = sorted(names, key=lambda m: _LONGEST_FIRST.index(m) if m in _LONGEST_FIRST else -1)
        futures = {m: pool.submit(_paper, m, quick, outdir, style, formats) for m in order}
        tables = []
        for name in names:
            tables.append(futures[name].result())
            if done is not None:
                done(name)
    except BaseException:
        stop = getattr(pool, "terminate_workers", None)  # Python >= 3.14
        if stop is not None:
            stop()
        else:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return tables
