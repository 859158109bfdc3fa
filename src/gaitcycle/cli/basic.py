"""Core commands: ``models``, ``cycle``, ``gaits``, ``simulate``."""

from __future__ import annotations

import csv
from typing import Annotated, Optional

import typer

from .common import (CliError, check_int, check_job, check_output, emit_json, parse_sets, parse_vector, resolve_model,
                     write_output, write_with_sidecar)

MAX_PERIOD = 1000  # strides in one period: --k beyond this is refused
MAX_ITER = 10_000
YesOpt = Annotated[bool, typer.Option("--yes", help="Run a job estimated to take over 10 minutes or 2 GB anyway.")]

JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of text.")]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Parameter NAME=VALUE; angles accept a 'deg' suffix (slope=2.87deg). Repeatable."),
]


ModelArg = Annotated[Optional[str], typer.Argument(help="Model name (see `gaitcycle models`); leave out with --model-file.")]
ModelFileOpt = Annotated[
    Optional[str],
    typer.Option("--model-file", help="A Python file defining a module-level `model` (your own walker; docs/user_walker.md)."),
]
KOpt = Annotated[Optional[int], typer.Option("--k", "--strides", help="Strides k in one period of the gait (default 1).")]
PeriodOpt = Annotated[Optional[int], typer.Option("--period", hidden=True, help="Deprecated spelling of --k.")]
# Newton's options, as `cycle` takes them (also `sensitivity`)
GuessOpt = Annotated[Optional[str], typer.Option(help="Full-state guess V1,V2,... in the model's coordinates.")]
MaxIterOpt = Annotated[int, typer.Option("--max-iter", help="Newton iteration limit.")]
TolOpt = Annotated[float, typer.Option("--tol", help="Newton residual tolerance.")]


def stride_count(k, period, high: int = 1000):
    """k from ``--k`` or the deprecated ``--period``, checked to lie in 1..high (None if neither).

    ``--period`` was a stride count, easily read as the JSON ``period`` (a time); once the
    value is valid, its use prints a deprecation note on stderr (never on stdout, the JSON).
    """
    import sys

    if period is None:
        return None if k is None else check_int(k, what="--k", low=1, high=high, example="2")
    if k is not None:
        raise CliError("give --k, not both --k and --period", "--period is the deprecated spelling of --k")
    check_int(period, what="--period", low=1, high=high, example="2")
    print("note: --period is deprecated: it counts strides; write --k (the JSON `period` is a time)", file=sys.stderr)
    return period


SECONDS_PER_STRIDE = 5e-3  # one dense stride in `simulate`, on one CPU core (an upper estimate)


def _model(name: str):
    """Deprecated: use ``cli.common.resolve_model``."""
    return resolve_model(name)


def _gait_text(g, model) -> str:
    lines = [f"{model.title}: period-{g.k} gait ({'stable' if g.stable else 'unstable'})"]
    lines.append("  params:  " + ", ".join(f"{k}={v:.10g}" for k, v in g.params.items()))
    lines.append("  state:   " + ", ".join(f"{n}={v:+.10f}" for n, v in zip(model.state_names, g.state)))
    lines.append(f"  period:  {g.period:.8f}" + (f"  (steps {', '.join(f'{t:.8f}' for t in g.step_times)})" if g.k > 1 else ""))
    fmt = lambda v: f"{v.real:+.6f}{v.imag:+.6f}i" if abs(v.imag) > 0 else f"{v.real:+.6f}"  # noqa: E731
    lines.append("  multipliers: " + ", ".join(fmt(v) for v in g.multipliers) + f"   |max| = {max(abs(g.multipliers)):.6f}")
    if g.domain_times is not None and len(g.domain_names) > 1:
        for i, row in enumerate(g.domain_times):
            lines.append(f"  stride {i + 1} by domain: " + ", ".join(f"{n} {t:.8f}" for n, t in zip(g.domain_names, row)))
    lines.append("  trivial (the reset's rank; 1 for a conserved quantity the section fixes): "
                 + ", ".join(f"{abs(v):.1e}" for v in g.trivial_multipliers))
    lines.append(f"  residual {g.residual:.2e} after {g.iterations} Newton steps")
    return "\n".join(lines)


def models_cmd(model_file: ModelFileOpt = None, json: JsonOpt = False):
    """List the models, their parameters (units, defaults, valid ranges) and catalogued gaits.

    The registered models: built-in, and those that installed packages declare in the entry-point
    group ``gaitcycle.models``; with --model-file, the model that file defines. The built-in
    models are described without being built (no JAX import).
    """
    from ..models import describe_models

    out = []
    for m in ([resolve_model(None, model_file).info] if model_file is not None else describe_models()):
        out.append(
            {
                "name": m.name,
                "title": m.title,
                "citation": m.citation,
                "state": list(m.state_names),
                "params": [
                    {"name": p.name, "default": p.default, "unit": p.unit, "range": p.range_text, "doc": p.doc}
                    for p in m.params
                ],
                "gaits": {k: {"k": e.k, "doc": e.doc} for k, e in m.gaits.items()},
                **({"domains": [{"name": n, "state": list(s), "event": ev} for n, s, ev in m.domains]}
                   if m.domains else {}),
            }
        )
    if json:
        emit_json(out)
        return
    for m in out:
        print(f"{m['name']}: {m['title']}")
        if "domains" in m:
            for j, d in enumerate(m["domains"]):
                print(f"  domain {j} {d['name']!r}: ({', '.join(d['state'])}), until the {d['event']}")
        else:
            print(f"  state: ({', '.join(m['state'])})")
        for p in m["params"]:
            print(f"  {p['name']:<12} = {p['default']:<8g} {p['unit']:<6} {p['range']:<16} {p['doc']}")
        for k, e in m["gaits"].items():
            print(f"  gait {k} (period {e['k']}): {e['doc']}")
        print()


def cycle_cmd(
    model: ModelArg = None,
    set_: SetOpt = None,
    guess: GuessOpt = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait to find (default: the model's first).")] = None,
    k: KOpt = None,
    period: PeriodOpt = None,
    model_file: ModelFileOpt = None,
    max_iter: MaxIterOpt = 30,
    tol: TolOpt = 1e-10,
    json: JsonOpt = False,
):
    """Find a gait (a fixed point of the k-stride map) by damped Newton, with its multipliers."""
    m = resolve_model(model, model_file)
    g, note = gait_from_options(m, set_, guess, gait, k, period, max_iter, tol)
    quantities = gait_quantities(m, g)
    if json:
        out = {"model": m.name, **g.to_dict()}
        if quantities:
            out["quantities"] = quantities
        if note:
            out["note"] = note
        emit_json(out)
    else:
        print(_gait_text(g, m))
        if quantities:
            print("  quantities: " + ", ".join(f"{n}={v:.10g}" for n, v in quantities.items()))
        if note:
            print(f"  note: {note}")


def gait_quantities(m, g) -> dict:
    """The gait quantities model ``m`` declares in ``m.parts["gait_quantities"]`` (name -> g(state,
    period, params), the signature of ``gc.sensitivity``'s functions), evaluated at the gait ``g``
    as floats; empty for a model that declares none."""
    fns = m.parts.get("gait_quantities") if m.parts else None
    if not fns:
        return {}
    import jax.numpy as jnp

    p = m.make_params(g.params)
    return {n: float(f(jnp.asarray(g.state), g.period, p)) for n, f in fns.items()}


def gait_from_options(m, set_, guess, gait, k, period, max_iter, tol):
    """The gait of model ``m`` that ``cycle`` finds for its options, at its minimal period: returns
    ``(gait, note)``. The one place the options are checked (``--k``/``--period``, ``--set``,
    ``--guess`` against ``--gait``, ``--max-iter``, ``--tol``), for every command that finds a
    gait as ``cycle`` does (``cycle``, ``sensitivity``)."""
    from ..cycles.gait import find_gait
    from ..cycles.newton import Newton

    k = stride_count(k, period, MAX_PERIOD)
    params = parse_sets(m, set_)
    x0 = start_from_options(m, guess, gait)
    check_int(max_iter, what="--max-iter", low=1, high=MAX_ITER, example="30")
    if not (0 < tol < 1):
        raise CliError(f"--tol must be a number in (0, 1), got {tol!r}", "e.g. --tol 1e-10")
    newton = Newton(tol=tol, max_iter=max_iter)
    g = find_gait(m, x0, params=params, gait=gait, k=k, newton=newton)
    return _minimal(m, g, params, newton)


def start_from_options(m, guess, gait):
    """The full state ``--guess`` gives for model ``m`` (None when it is not given); ``--guess``
    and ``--gait`` exclude each other. For every command that starts Newton as ``cycle`` does."""
    if guess is None:
        return None
    if gait is not None:
        raise CliError("give either --guess or --gait, not both", "--guess starts Newton at a state; --gait picks a catalogued gait")
    return parse_vector(guess, len(m.state_names), what="--guess", names=m.state_names)


def _minimal(m, g, params, newton):
    """The gait at its minimal period: a period-k orbit that repeats after d | k strides is the period-d gait."""
    import numpy as np

    from ..cycles.gait import find_gait

    k = g.k
    for d in (d for d in range(1, k) if k % d == 0):
        t = np.asarray(g.step_times)
        if not np.allclose(t.reshape(k // d, d), t[:d], rtol=0, atol=1e-6 * max(1.0, float(np.max(np.abs(t))))):
            continue
        h = find_gait(m, g.state, params=params, k=d, newton=newton, throw=False)
        if h.converged and np.max(np.abs(h.state - g.state)) < 1e-7 * max(1.0, float(np.max(np.abs(g.state)))):
            return h, (f"asked for --k {k}, but the orbit repeats after {d} stride{'s' if d > 1 else ''}: "
                       f"this is the period-{d} gait (its minimal period), reported as such")
    return g, ""


def gaits_cmd(
    model: ModelArg = None,
    set_: SetOpt = None,
    model_file: ModelFileOpt = None,
    json: JsonOpt = False,
):
    """Find every catalogued gait of a model (the main job: `gaitcycle gaits simplest`)."""
    from ..cycles.gait import GaitNotFound, find_gait, prefetch_solve

    m = resolve_model(model, model_file)
    params = parse_sets(m, set_)
    periods = list(dict.fromkeys(e.k for e in m.gaits.values()))
    for k in periods[1:]:  # compiled on the second core while the first gait's program compiles
        prefetch_solve(m, k, params=params)
    results = {}
    for name in m.gaits:
        try:
            results[name] = find_gait(m, params=params, gait=name)
        except GaitNotFound as e:
            results[name] = e
    if json:
        emit_json(
            {
                "model": m.name,
                "gaits": {
                    k: ({"found": True, **v.to_dict()} if not isinstance(v, Exception) else {"found": False, "reason": v.reason})
                    for k, v in results.items()
                },
            }
        )
        return
    for name, g in results.items():
        print(f"[{name}]")
        print(_gait_text(g, m) if not isinstance(g, Exception) else f"  not found: {g.reason}")
        print()


def simulate_cmd(
    model: ModelArg = None,
    steps: Annotated[int, typer.Option("--steps", help="Number of strides to walk.")] = 10,
    x0: Annotated[Optional[str], typer.Option("--x0", help="Post-impact start state V1,V2,... (default: the model's first gait guess).")] = None,
    set_: SetOpt = None,
    out: Annotated[Optional[str], typer.Option("--out", help="Write the dense trajectory to this CSV file.")] = None,
    yes: YesOpt = False,
    model_file: ModelFileOpt = None,
    json: JsonOpt = False,
):
    """Walk N strides; report strike times and whether and when the walker fell."""
    m = resolve_model(model, model_file)
    check_int(steps, what="--steps", low=1, example="20")
    if out is not None:
        check_output(out, suffixes=(".csv",))
    doms = m.system.domains
    phases, samples = sum(len(d.guard.phases) for d in doms), 60
    n = max(d.dim or len(m.state_names) for d in doms)
    per_stride = phases * samples * (n + 2) * 8 * (3 if out else 2)  # samples kept, and their CSV text
    check_job(f"simulate --steps {steps}", memory=steps * per_stride, seconds=steps * SECONDS_PER_STRIDE,
              disk=steps * per_stride if out else 0.0, yes=yes, smaller="use fewer --steps")

    import numpy as np

    from ..maps.simulate import simulate

    p = m.make_params(parse_sets(m, set_))
    if x0 is None:
        if not m.gaits:
            raise CliError(f"model {m.name!r} has no catalogued gait", "give --x0")
        start = np.asarray(m.guess(next(iter(m.gaits)), p))
    else:
        start = np.asarray(parse_vector(x0, len(m.state_names), what="--x0", names=m.state_names))
    walk = simulate(m, start, p, steps)
    if out:

        def write(path):
            with open(path, "w", newline="") as fh:
                w = csv.writer(fh)
                if len(doms) == 1:
                    w.writerow(["t", "stride", *m.state_names])
                    for t, i, x in zip(walk.t, walk.stride_index, walk.x):
                        w.writerow([f"{t:.12g}", int(i), *(f"{v:.12g}" for v in x)])
                    return
                # several domains: each row its domain's name and state; x_k is the k-th coordinate of
                # that domain (its names: `gaitcycle models`), blank beyond the domain's dimension
                w.writerow(["t", "stride", "domain", *(f"x{k}" for k in range(n))])
                for t, i, j, x in zip(walk.t, walk.stride_index, walk.domain, walk.x):
                    w.writerow([f"{t:.12g}", int(i), doms[j].name, *(f"{v:.12g}" for v in x[: doms[j].dim])])

        from ..io.meta import provenance, write_sidecar

        meta = provenance(model=m, params=p, samples_per_phase=60, steps=steps, start=[float(v) for v in start],
                          columns={"t": m.info.unit("time"), **{n: m.info.unit(n) for n in m.state_names}})  # "1": dimensionless
        write_with_sidecar(out, write, lambda tmp: write_sidecar(tmp, meta))
    result = {
        "model": m.name,
        "params": {k: float(v) for k, v in p.items()},
        "steps_completed": walk.steps,
        "strike_times": [float(t) for t in walk.strike_times],
        "fell": walk.fell,
        "fell_at_stride": walk.fell_at,
        "reason": walk.reason,
        "final_state": [float(v) for v in walk.post_impact[-1]],
    }
    if len(doms) > 1:
        result["events"] = [{"t": float(t), "stride": int(i), "domain": doms[j].name, "event": label}
                            for t, i, j, label in walk.events]
    if json:
        emit_json(result)
        return
    print(f"{m.title}: {walk.steps} of {steps} strides completed")
    for i, t in enumerate(walk.strike_times):
        print(f"  strike {i + 1:>3}: t = {t:.8f}")
    print(f"  {'FELL: ' if walk.fell else ''}{walk.reason}")
    if out:
        print(f"  trajectory written to {out}")


def register(app: typer.Typer) -> None:
    app.command("models")(models_cmd)
    app.command("cycle")(cycle_cmd)
    app.command("gaits")(gaits_cmd)
    app.command("simulate")(simulate_cmd)
