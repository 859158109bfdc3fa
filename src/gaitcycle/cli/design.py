"""Design by gradients: ``sensitivity`` (exact derivatives of a gait with respect to parameters),
``identify`` (parameters that make a gait meet targets, by least squares with those derivatives) and
``optimize`` (parameters within bounds that minimise or maximise a property of the gait)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from .basic import (MAX_PERIOD, GuessOpt, JsonOpt, KOpt, MaxIterOpt, ModelArg, ModelFileOpt, PeriodOpt, SetOpt, TolOpt,
                    start_from_options, stride_count)
from .common import CliError, check_int, emit_json, parse_list, parse_sets, resolve_model


def sensitivity_cmd(
    model: ModelArg = None,
    wrt: Annotated[Optional[str], typer.Option("--wrt", help="Parameter names NAME[,NAME...] to differentiate with respect to.")] = None,
    set_: SetOpt = None,
    guess: GuessOpt = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait (default: the model's first).")] = None,
    k: KOpt = None,
    period: PeriodOpt = None,
    model_file: ModelFileOpt = None,
    max_iter: MaxIterOpt = 30,
    tol: TolOpt = 1e-10,
    json: JsonOpt = False,
):
    """Exact derivatives of a gait (state, period, multipliers, spectral radius) with respect to parameters.

    The gait is found as by `cycle` (same options); the derivatives come from implicit
    differentiation of P(z*, p) = z* with autodiff through the stride map. At a fold the
    command fails (exit 1); a multiplier or spectral radius without a derivative (repeated,
    or tied for the largest modulus) is null, with the reason under `refused`.
    """
    from ..cycles.sensitivity import sensitivity
    from .basic import gait_from_options

    m = resolve_model(model, model_file)
    if wrt is None:
        raise CliError("give --wrt NAME[,NAME...], the parameters to differentiate with respect to",
                       f"one or more of: {', '.join(p.name for p in m.params)}")
    names = parse_list(wrt, what="--wrt", example=",".join(p.name for p in m.params[:2]))
    for n in names:
        try:
            m.param(n)
        except ValueError as e:  # a UsageError naming the model's parameters
            raise CliError(getattr(e, "reason", str(e)), getattr(e, "hint", "") or "see `gaitcycle models`") from None
    if len(set(names)) != len(names):
        raise CliError(f"--wrt names a parameter twice: {wrt}", "name each parameter once")
    g, note = gait_from_options(m, set_, guess, gait, k, period, max_iter, tol)
    s = sensitivity(g, wrt=tuple(names), model=m)
    if json:
        out = {"model": m.name, **s.to_dict()}
        if note:
            out["note"] = note
        emit_json(out)
        return
    print(f"{m.title}: derivatives of the period-{g.k} gait ({'stable' if g.stable else 'unstable'})")
    print("  params:  " + ", ".join(f"{a}={b:.10g}" for a, b in g.params.items()))
    for j, n in enumerate(s.wrt):
        print(f"  d/d{n}:")
        print("    state:   " + ", ".join(f"{a}={v:+.8g}" for a, v in zip(m.state_names, s.state[j])))
        print(f"    period:  {s.period[j]:+.8g}")
        print("    multipliers: " + ", ".join("refused" if v != v else f"{v.real:+.6g}{v.imag:+.6g}i" for v in s.multipliers[j]))
        print(f"    spectral radius: {'refused' if s.spectral_radius[j] != s.spectral_radius[j] else f'{s.spectral_radius[j]:+.8g}'}")
    for i, why in enumerate(s.multiplier_reasons):
        if why:
            print(f"  multiplier {i}: {why}")
    if s.spectral_radius_reason:
        print(f"  spectral radius: {s.spectral_radius_reason}")
    if note:
        print(f"  note: {note}")


def _targets(items) -> dict[str, float]:
    from .common import parse_number

    out: dict[str, float] = {}
    for item in items or ():
        if "=" not in item:
            raise CliError(f"--target expects NAME=VALUE, got {item!r}", "e.g. --target period=0.75")
        name, text = (s.strip() for s in item.split("=", 1))
        if name in out:
            raise CliError(f"--target {name} is given twice", "give each target once")
        out[name] = parse_number(text, what=f"--target {name}")
    if not out:
        raise CliError("give at least one --target NAME=VALUE", "e.g. --target period=0.75 (names: period, step_time, "
                       "spectral_radius, or a state coordinate)")
    return out


def identify_cmd(
    model: ModelArg = None,
    target: Annotated[Optional[list[str]], typer.Option("--target", help="A gait quantity NAME=VALUE to meet: period, "
                                                        "step_time, spectral_radius or a state coordinate. Repeatable.")] = None,
    vary: Annotated[Optional[str], typer.Option("--vary", help="Parameters NAME[,NAME...] to fit.")] = None,
    set_: SetOpt = None,
    guess: Annotated[Optional[str], typer.Option(help="Full-state guess of the starting gait.")] = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait to start from (default: the model's first).")] = None,
    k: KOpt = None,
    model_file: ModelFileOpt = None,
    max_nfev: Annotated[int, typer.Option("--max-evaluations", help="Gaits solved at most.")] = 100,
    json: JsonOpt = False,
):
    """Fit parameters so that a gait's quantities meet targets (least squares, exact Jacobians).

    Progress (each iterate) goes to stderr; the JSON carries the fit and the `path` of iterates.
    """
    import sys

    from ..cycles.sensitivity import identify

    m = resolve_model(model, model_file)
    goal = _targets(target)
    if vary is None:
        raise CliError("give --vary NAME[,NAME...], the parameters to fit", f"one or more of: {', '.join(p.name for p in m.params)}")
    names = parse_list(vary, what="--vary", example=m.params[0].name if m.params else "slope")
    params = parse_sets(m, set_)
    x0 = start_from_options(m, guess, gait)
    check_int(max_nfev, what="--max-evaluations", low=1, high=10_000, example="100")

    def show(p, v):
        print("  " + ", ".join(f"{a}={b:.10g}" for a, b in p.items()) + "  ->  "
              + ", ".join(f"{a}={b:.10g}" for a, b in v.items()), file=sys.stderr)

    fit = identify(m, goal, names, params=params, guess=x0, gait=gait, k=stride_count(k, None, MAX_PERIOD),
                   max_nfev=max_nfev, progress=show)
    if json:
        emit_json(fit.to_dict())
        return
    print(f"{m.title}: {fit.message} ({fit.nfev} gaits solved)")
    for n, v in fit.fitted.items():
        print(f"  {n} = {v:.10g}")
    for n, v in fit.values.items():
        print(f"  {n}: {v:.10g} (target {fit.targets[n]:.10g}, relative residual {fit.residuals[n]:+.2e})")


def _bounds(m, items) -> dict[str, tuple[float, float]]:
    from .common import parse_number

    out: dict[str, tuple[float, float]] = {}
    for item in items or ():
        if "=" not in item or ":" not in item.split("=", 1)[1]:
            raise CliError(f"--vary expects NAME=LOW:HIGH, got {item!r}", "e.g. --vary hip_mass=2:20")
        name, text = (s.strip() for s in item.split("=", 1))
        try:
            m.param(name)
        except ValueError as e:
            raise CliError(getattr(e, "reason", str(e)), getattr(e, "hint", "") or "see `gaitcycle models`") from None
        if name in out:
            raise CliError(f"--vary {name} is given twice", "give each parameter once")
        lo, hi = (parse_number(t.strip(), what=f"--vary {name}") for t in text.split(":", 1))
        if not lo < hi:
            raise CliError(f"--vary {name}: LOW must be below HIGH, got {lo:g}:{hi:g}", f"e.g. --vary {name}={hi:g}:{lo:g}")
        out[name] = (lo, hi)
    if not out:
        raise CliError("give at least one --vary NAME=LOW:HIGH", f"e.g. --vary {m.params[0].name}=LOW:HIGH" if m.params else "")
    return out


def _ties(items) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or ():
        if "=" not in item:
            raise CliError(f"--tie expects NAME=EXPRESSION, got {item!r}", "e.g. --tie b=leg_length-a")
        name, text = (s.strip() for s in item.split("=", 1))
        out[name] = text
    return out


def optimize_cmd(
    model: ModelArg = None,
    vary: Annotated[Optional[list[str]], typer.Option("--vary", help="A parameter to vary within bounds, NAME=LOW:HIGH. "
                                                      "Repeatable.")] = None,
    objective: Annotated[str, typer.Option("--objective", help="spectral-radius, step-time, speed or cost.")] = "spectral-radius",
    maximize: Annotated[bool, typer.Option("--maximize", help="Maximise the objective (default: minimise).")] = False,
    tie: Annotated[Optional[list[str]], typer.Option("--tie", help="A parameter that follows the varied ones, NAME=EXPR, "
                                                     "EXPR linear (e.g. b=leg_length-a). Repeatable.")] = None,
    set_: SetOpt = None,
    guess: Annotated[Optional[str], typer.Option(help="Full-state guess of the starting gait.")] = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait to start from (default: the model's first).")] = None,
    k: KOpt = None,
    model_file: ModelFileOpt = None,
    max_iter: Annotated[int, typer.Option("--max-iter", help="Optimiser iteration limit.")] = 100,
    json: JsonOpt = False,
):
    """Parameters within bounds that minimise (or --maximize) a property of the gait, with exact gradients.

    The gait is re-solved at each iterate from the last one (L-BFGS-B). Progress goes to
    stderr; the JSON carries the optimum, the gait there and the `path` of iterates. A gait
    lost on the way (a fold, a fall) is exit 1, with where it was lost and the last good iterate.
    """
    import sys

    from ..cycles.optimize import OBJECTIVES, optimize
    from ..errors import ComputationError

    m = resolve_model(model, model_file)
    if objective not in OBJECTIVES:
        raise CliError(f"--objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}", "e.g. --objective spectral-radius")
    bounds = _bounds(m, vary)
    params = parse_sets(m, set_)
    x0 = start_from_options(m, guess, gait)
    check_int(max_iter, what="--max-iter", low=1, high=10_000, example="100")

    def show(p, v):
        print("  " + ", ".join(f"{a}={b:.10g}" for a, b in p.items()) + f"  ->  {objective} = {v:.10g}", file=sys.stderr)

    r = optimize(m, objective, bounds, params=params, guess=x0, gait=gait, k=stride_count(k, None, MAX_PERIOD),
                 tied=_ties(tie) or None, maximize=maximize, max_iter=max_iter, progress=show)
    if r.lost_at is not None:  # the gait was lost: exit 1, with where and the last good iterate
        e = ComputationError(f"optimize stopped ({r.status}): {r.message}; last good iterate "
                             + ", ".join(f"{a}={b:.10g}" for a, b in (r.last_good or {}).items()),
                             "narrow the bounds away from where the gait was lost")
        if not json:
            raise e
        # the JSON error object, with the run so far beside it (its path, lost_at, last_good): one object on stdout
        print(f"error: {e.reason}\nhint: {e.hint}", file=sys.stderr)
        emit_json({"error": e.reason, "hint": e.hint, "kind": e.kind, **r.to_dict()})
        raise typer.Exit(e.exit_code)
    if json:
        emit_json(r.to_dict())
        return
    print(f"{m.title}: {'maximum' if maximize else 'minimum'} of {objective}: {r.value:.10g} ({r.status}: {r.message}; "
          f"{r.nfev} gaits solved)")
    for n, v in r.optimum.items():
        print(f"  {n} = {v:.10g}  (d{objective}/d{n} = {r.gradient[n]:+.3e})")


def register(app: typer.Typer) -> None:
    app.command("sensitivity")(sensitivity_cmd)
    app.command("identify")(identify_cmd)
    app.command("optimize")(optimize_cmd)
