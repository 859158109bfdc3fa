"""``torso3`` and ``torso3-sweep``: the three-link biped of Fridman, Aoustin & Plestan (Section IV)."""

from __future__ import annotations

import math
from typing import Annotated, Optional

import typer

from .common import CliError, emit_json, parse_sets, resolve_model

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of text.")]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Parameter NAME=VALUE of model torso3 (see `gaitcycle models`). Repeatable."),
]


ReadingOpt = Annotated[
    str,
    typer.Option("--reading", help="How the unprinted torso (I3, r3) is identified: 'impact' (from the printed "
                                   "J and qdot3(0)/qdot1(0), the default) or 'tq' (from the printed T and Q*)."),
]
LegOpt = Annotated[
    Optional[float],
    typer.Option("--leg-inertia", help="Leg inertia I in kg m^2: 0.0406 (default, physical) or 0.406 (as printed); "
                                       "other values are identified on the fly."),
]


def _params(set_, reading: str = "impact", leg_inertia: Optional[float] = None):
    from ..theory import torso3 as th

    m = resolve_model("torso3")
    if reading not in th.READINGS:
        raise CliError(f"--reading must be one of {', '.join(th.READINGS)}, got {reading!r}",
                       "impact: fit J and qdot3(0)/qdot1(0); tq: fit T and Q*")
    I = th.DEFAULT_READING[1] if leg_inertia is None else leg_inertia
    if not (math.isfinite(I) and I >= 0):
        raise CliError(f"--leg-inertia must be a number >= 0, got {I!r}", "e.g. --leg-inertia 0.0406")
    sets = parse_sets(m, set_)
    torso = {k: sets.pop(k) for k in ("I3", "r3") if k in sets}
    if "I" in sets:
        raise CliError("set the leg inertia with --leg-inertia, not --set I=...", "e.g. --leg-inertia 0.406")
    p = th.reading_params(reading, I, sets)
    return m, m.make_params({**{k: float(v) for k, v in p.items()}, **torso})


def _computation_failed(e) -> None:
    """A ComputationError (a fit or a gait that cannot be found): one line, exit 1."""
    import sys

    print(f"error: {e.reason}", file=sys.stderr)
    if e.hint:
        print(f"hint: {e.hint}", file=sys.stderr)
    raise typer.Exit(1)


def _summary(p, reading: str = "impact") -> dict:
    from ..theory import torso3 as th

    r = th.predict(p)
    if not (math.isfinite(r["Q_star"]) and r["Q_star"] > 0):
        raise CliError(
            f"the reference gait has no fixed point: Q* = {r['Q_star']:g} (the work F(q1(T)) = {r['F_T']:g} "
            "and the impact do not balance)",
            "change the torso (r3, I3, m3) or the reference angles (q1_0, q3_0, q3_mid)",
        )
    a = th.assess(p, table=True)
    return {
        "reading": reading,
        "reading_rule": th.READINGS[reading],
        "step_time": r["step_time"],
        "Q_star": r["Q_star"],
        "qdot1_0": r["qdot1_0"],
        "qdot1_T": r["qdot1_T"],
        "qdot_0": r["qdot_0"],
        "delta": r["delta"],
        "delta_bound": a["delta_bound"],
        "slope": r["slope"],
        "J": r["J"],
        "qdot3_ratio": a["qdot3_ratio"],
        "basin": a["basin"],
        "basin_bilateral": a["basin_bilateral"],
        "failure_modes": a["failure_modes"],
        "fixed_point_inside_basin": a["fixed_point_inside_basin"],
        "regular": r["f_sigma_min"] > 0,
        "f_sigma_min": r["f_sigma_min"],
        "f_sigma_ratio": a["f_sigma_ratio"],
        "R_N_min": a["R_N_min"],
        "theta_R_N_min": a["theta_R_N_min"],
        "friction_needed": a["friction_needed"],
        "valid": a["valid"],
        "reaction_along_step": a["reaction_along_step"],
        "table_one": [{k: r[k] for k in ("mu", "step_time", "Q_star", "regular")} for r in a["table_one"]],
        "params": {k: float(v) for k, v in p.items()},
        "printed": {k: list(v) if isinstance(v, tuple) else v for k, v in th.PRINTED.items()},
    }


def _fmt_interval(b):
    if b is None:
        return "empty"
    lo = "-inf" if b[0] is None else f"{b[0]:.4f}"
    return f"[{lo}, {b[1]:.4f}] rad/s"


def torso3_cmd(set_: SetOpt = None, reading: ReadingOpt = "impact", leg_inertia: LegOpt = None,
               json: JsonOpt = False):
    """Reference gait of the heavy-torso biped: step time, fixed point Q* (37), slope (38), delta (39), basin."""
    from ..errors import ComputationError

    try:
        _, p = _params(set_, reading, leg_inertia)
        out = _summary(p, reading)
    except ComputationError as e:
        _computation_failed(e)
    if json:
        emit_json(out)
        return
    pr = out["printed"]
    print("Three-link biped with a heavy torso (Fridman, Aoustin, Plestan), reference gait (29)-(30)")
    print(f"  reading: {out['reading']} ({out['reading_rule']})")
    print("  params:  " + ", ".join(f"{k}={v:.6g}" for k, v in out["params"].items()))
    if not out["regular"]:
        print(f"  WARNING: f_sigma changes sign (min {out['f_sigma_min']:.4g}): the reduced model (31) is singular")
    elif out["f_sigma_ratio"] < 0.1:
        print(f"  WARNING: near-singular: min f_sigma / f_sigma(q1(0)) = {out['f_sigma_ratio']:.3f}")
    print(f"  min ground reaction along the nominal step: {out['R_N_min']:.4g} N"
          + ("" if out["R_N_min"] > 0 else "  (the walker would have to be pulled into the ground)"))
    print(f"  physically valid (regular, R_N > 0, basin around the gait): {'yes' if out['valid'] else 'no'}")
    rows = [
        ("step time T (s)", out["step_time"], pr["step_time"]),
        ("Q* = qdot1(0)^2 (37)", out["Q_star"], pr["Q_star"]),
        ("qdot1(0) (rad/s)", out["qdot1_0"], pr["qdot1_0"]),
        ("qdot1(T) (rad/s)", out["qdot1_T"], pr["qdot1_T"]),
        ("qdot3(0) (rad/s)", out["qdot_0"][2], pr["qdot3_0"]),
        ("J = qdot1(0)/qdot1(T) (34)", out["J"], pr["qdot1_0"] / pr["qdot1_T"]),
        ("qdot3(0)/qdot1(0)", out["qdot3_ratio"], pr["qdot3_0"] / pr["qdot1_0"]),
        ("delta = |sigma+/sigma-| (39)", out["delta"], pr["delta"]),
        ("  lower bound, any physical model", out["delta_bound"], None),
        ("dP/dQ = delta^2 (38)", out["slope"], None),
    ]
    print(f"  {'':<30} {'computed':>12} {'printed':>10}")
    for name, v, ref in rows:
        print(f"  {name:<30} {v:>12.5f} {'' if ref is None else f'{ref:>10.4f}'}")
    if pr["delta"] < out["delta_bound"]:
        print(f"  the printed delta {pr['delta']} is below the bound {out['delta_bound']:.4f}: no physical model gives "
              f"it; it is {100 * abs(out['slope'] / pr['delta'] - 1):.1f} % from the slope (38)")
    print(f"  basin of qdot1(0): {_fmt_interval(out['basin'])}   (printed [{pr['basin'][0]}, {pr['basin'][1]}])")
    print(f"  ignoring contact:  {_fmt_interval(out['basin_bilateral'])}")
    for f in out["failure_modes"]:
        bound = f.get("qdot1_0_above", f.get("qdot1_0_below"))
        side = "above" if "qdot1_0_above" in f else "below"
        at = "" if f["at_q1"] is None else f" (first at q1 = {f['at_q1']:.4f} rad)"
        txt = "never" if bound is None else f"qdot1(0) {side} {bound:.4f} rad/s"
        print(f"  {f['mode']:<14} when {txt}{at}")
    print(f"  fixed point inside the basin: {out['fixed_point_inside_basin']}")


def torso3_sweep_cmd(
    set_: SetOpt = None,
    scale_torso_inertia: Annotated[
        bool, typer.Option("--scale-torso-inertia", help="Keep I3/m3 fixed (a torso of fixed shape) instead of I3.")
    ] = False,
    reading: ReadingOpt = "impact",
    leg_inertia: LegOpt = None,
    json: JsonOpt = False,
):
    """Table I: step time T^mu and fixed point Q* against mu = 1/m3, beside the printed values."""
    from ..errors import ComputationError
    from ..theory import torso3 as th

    try:
        _, p = _params(set_, reading, leg_inertia)
    except ComputationError as e:
        _computation_failed(e)
    rows = th.table_one(p, scale_torso_inertia=scale_torso_inertia)
    for r, (mu, T, Q) in zip(rows, th.TABLE_I):
        r["printed_step_time"], r["printed_Q_star"] = T, Q
    if json:
        emit_json({"rows": rows, "params": {k: float(v) for k, v in p.items()},
                   "scale_torso_inertia": scale_torso_inertia})
        return
    print("Table I (Fridman et al.): mu = 1/m3; I3 " + ("scaled with m3" if scale_torso_inertia else "fixed"))
    print(f"  {'mu':>8} {'T^mu (s)':>12} {'printed':>12} {'Q*':>10} {'printed':>10} {'dQ*':>10} {'dT':>12}  regular")
    for r in rows:
        print(f"  {r['mu']:>8.0e} {r['step_time']:>12.8f} {r['printed_step_time']:>12.8f} {r['Q_star']:>10.6f} "
              f"{r['printed_Q_star']:>10.6f} {r['dQ']:>10.5f} {r['dT']:>12.9f}  "
              + ("yes" if r["regular"] else f"no (f_sigma min {r['f_sigma_min']:.3g}: (31) singular)"))


def register(app: typer.Typer) -> None:
    app.command("torso3")(torso3_cmd)
    app.command("torso3-sweep")(torso3_sweep_cmd)
