"""``vhc`` and ``hzd-invariance``: Freidovich et al.'s reduced gait search and the Section V invariance test."""

from __future__ import annotations

import math
import sys
from typing import Annotated, Optional

import typer

from .basic import JsonOpt, SetOpt
from .common import resolve_model as _model
from .common import CliError, check_output, emit_json, parse_sets, write_output  # noqa: F401
from .figures import FormatOpt, StyleOpt, check_style, drawing, figure_path, write_figure


def _fmt_mu(v) -> str:
    return f"{v.real:+.6f}{v.imag:+.6f}i" if abs(v.imag) > 0 else f"{v.real:+.6f}"


def _prepare(model_name, set_):
    from ..theory.vhc import VHCProblem

    model = _model(model_name)
    try:
        VHCProblem.of(model)
    except ValueError as e:
        raise CliError(str(e), "the reduced search works for 2-DOF walkers built with gaitcycle.mechanics, e.g. compass") from None
    p = model.make_params(parse_sets(model, set_))
    if not (0.0 < float(p.get("slope", 1.0)) < 0.5 * math.pi):
        raise CliError(f"slope = {float(p['slope']):g} rad: the passive gaits of the reduced search need a downhill slope",
                       "use e.g. --set slope=2.87deg")
    return model, p


def vhc_cmd(
    model: Annotated[str, typer.Argument(help="Model name: a 2-DOF walker built with gaitcycle.mechanics (compass).")],
    set_: SetOpt = None,
    json: JsonOpt = False,
):
    """Every period-1 cycle of the reduced search (Freidovich et al. Prop. 1), checked with the full stride map.

    Scans (a, b) = (q1(0+), q1_dot(0+)) for each root d of the energy relation (22), solves (28)
    by Newton on the 2nd-order constraint ODE (26), then evaluates the full stride map there.
    """
    from ..theory.vhc import search

    m, p = _prepare(model, set_)
    refused: list = []
    cycles = search(m, p, refused=refused)
    for r in refused:
        print(f"note: refused a candidate from seed (a, b) = ({r['seed'][0]:.6g}, {r['seed'][1]:.6g}) on root "
              f"{r['d_root']}: {r['reason']}", file=sys.stderr)
    if not cycles:
        raise CliError("the reduced search found no cycle at these parameters",
                       "try another slope; passive gaits of the compass exist for slopes up to about 5 deg")
    if json:
        emit_json({"model": m.name, "params": {k: float(v) for k, v in p.items()},
                   "state_names": list(m.state_names), "cycles": [c.to_dict() for c in cycles],
                   "refused": refused})
        return
    print(f"{m.title}: {len(cycles)} cycle(s) of the reduced search, slope {math.degrees(float(p['slope'])):.6g} deg")
    for c in cycles:
        print(f"  d_root {c.d_root} (d = {c.d:+.8f}): {'stable' if c.stable else 'unstable'}")
        print("    state:   " + ", ".join(f"{n}={v:+.10f}" for n, v in zip(m.state_names, c.state)))
        print(f"    period:  {c.period:.10f}  (full stride: {c.stride_period:.10f})")
        print("    multipliers: " + ", ".join(_fmt_mu(v) for v in c.multipliers))
        print(f"    |R| of (28) {c.residual_28:.1e}; full stride |P(x) - x| {c.stride_residual:.1e}; case {c.case}, "
              f"D changes sign {c.D_sign_changes}x")


def hzd_invariance_cmd(
    model: Annotated[str, typer.Argument(help="Model name (compass).")],
    set_: SetOpt = None,
    plot: Annotated[Optional[str], typer.Option("--plot", help="Write a Fig.-5-like figure: .png, .svg or .pdf.")] = None,
    fmt: FormatOpt = None,
    style: StyleOpt = None,
    json: JsonOpt = False,
):
    """Section V: is the hybrid zero dynamics Z of the stable cycle invariant? Lemma 2 and the Fig. 5 distance curve."""
    from ..theory.hzd_invariance import distance_curve
    from ..theory.vhc import search

    m, p = _prepare(model, set_)
    if plot is not None:
        path, fmt = figure_path(plot, fmt)
        plot = str(path)
    check_style(style)
    cycles = [c for c in search(m, p) if c.d_root == 0]
    if not cycles:
        raise CliError("the reduced search found no cycle on the first root of (22) here", "try e.g. --set slope=2.87deg")
    c = cycles[0]
    inv = distance_curve(m, c)
    if plot is not None:
        from ..plot.hzd import plot_invariance
        with drawing(style):
            fig = plot_invariance(m, c, inv)
            write_figure(fig, path, fmt, model=m, params=dict(p), what="--plot",
                         caption="Non-invariance of the hybrid zero dynamics (cf. Freidovich et al., Fig. 5).")
    if json:
        emit_json({"model": m.name, "params": {k: float(v) for k, v in p.items()}, "cycle": c.to_dict(),
                   **inv.to_dict(), "plot": plot})
        return
    print(f"{m.title}, slope {math.degrees(float(p['slope'])):.6g} deg, cycle on d_root {c.d_root}: "
          + ", ".join(f"{v:+.6f}" for v in c.state))
    print(f"Lemma 2 (impact maps gamma- into gamma+): distance {inv.lemma2:.1e}")
    print("start offset delta on gamma+  ->  distance from gamma- at the next impact")
    for o, d in zip(inv.offsets, inv.distance):
        print(f"  {o:+.3e}  {d:.3e}")
    print(f"near the cycle: distance = {inv.slope:.5g} |delta|, log-log order {inv.order:.4f} ({inv.behaviour}); "
          "zero only at the cycle: Z is not invariant under the flow")
    if plot:
        print(f"figure: {plot}")


def register(app: typer.Typer) -> None:
    app.command("vhc")(vhc_cmd)
    app.command("hzd-invariance")(hzd_invariance_cmd)
