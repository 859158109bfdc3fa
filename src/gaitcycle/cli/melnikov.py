"""``gaitcycle melnikov``: Makarenkov's Theorem 5.1 for the simplest walker, paper against computed."""

from __future__ import annotations

from typing import Annotated

import typer

from .common import CliError, emit_json

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of the table.")]
GaitOpt = Annotated[str, typer.Option("--gait", help="Family: 'long' (T2 = 3.81209, the paper's) or 'short' (T1 = pi).")]
ExactOpt = Annotated[
    bool,
    typer.Option("--exact", help="Also continue the exact gait from slope 1e-2 to 1e-8 and fit the next-order coefficients (about a minute)."),
]


def _fmt(v) -> str:
    import numpy as np

    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return f"{float(a):.7g}"
    return "[" + ", ".join(_fmt(x) for x in a) + "]"


def melnikov_cmd(json: JsonOpt = False, gait: GaitOpt = "long", exact: ExactOpt = False):
    """Existence and stability of the walking cycle bifurcating from the zero-slope family (Theorem 5.1).

    All derivatives come from forward-mode autodiff of the integrated, exact scaled stride map.
    The first call compiles for about a minute.
    """
    if gait not in ("long", "short"):
        raise CliError(f"--gait must be 'long' or 'short', got {gait!r}", "use --gait long (T2, the paper's family) or --gait short (T1 = pi)")
    from ..theory.simplest_melnikov import GARCIA, analyse, table_rows

    r = analyse(gait)
    out = r.to_dict()
    rows = table_rows(r) if gait == "long" else []
    out["table"] = rows
    if exact:
        from ..theory.asymptotics import continue_to_zero, fit_asymptotics

        b = continue_to_zero(gait)
        f = fit_asymptotics(b)
        out["exact"] = {
            "slopes": b.slopes.tolist(),
            "theta_over_slope_cbrt": b.ratio.tolist(),
            "limit_estimate": float(b.ratio[-1]),
            "fit": {k: float(v) for k, v in f.values.items()},
            "fit_spread": {k: float(v) for k, v in f.spread.items()},
            "garcia": GARCIA[gait],
        }
    if json:
        emit_json(out)
        return
    T_name = "T2" if gait == "long" else "T1"
    print(f"Simplest walker, {gait} family omega = alpha({T_name}) theta, {T_name} = {r.T:.10f} (Makarenkov Thm 5.1)")
    if rows:
        w = max(len(x["label"]) for x in rows)
        print(f"{'quantity'.ljust(w)}  {'status':10}  paper | computed")
        for x in rows:
            print(f"{x['label'].ljust(w)}  {x['status']:10}  {_fmt(x['paper'])} | {_fmt(x['computed'])}")
        from ..theory.simplest_melnikov import NOTES

        print("notes:")
        for x in rows:
            if x["note"]:
                print(f"  {x['key']}: {x['note']}")
        shown = {x["key"] for x in rows}
        for k, note in NOTES.items():
            if note and k not in shown:
                print(f"  {k}: {note}")
    else:
        print(f"  rho = {r.rho:.8g}, z = {_fmt(out['z'])}, y = {_fmt(out['y'])}")
        print(f"  theta0 = {r.theta0:.8g}, z^T (P_delta)_z y = {r.lambda_star:.8g}")
    print(f"first order (Theorem A.1): Theta1 = {r.Theta1:.7g}, c1 = {r.c1:.7g}, tau1 = {r.tau1:.7g}")
    if exact:
        e = out["exact"]
        print(f"exact walker: theta*/slope^(1/3) = {e['limit_estimate']:.9f} at slope {e['slopes'][-1]:g}")
        print("fit on slope <= 1e-3: " + ", ".join(f"{k} = {v:.7g} (+-{e['fit_spread'][k]:.1e})" for k, v in e["fit"].items()))
        print("Garcia et al.: " + ", ".join(f"{k} = {v:.7g}" for k, v in e["garcia"].items()))
    print(f"verdict: {r.verdict}")


def register(app: typer.Typer) -> None:
    app.command("melnikov")(melnikov_cmd)
