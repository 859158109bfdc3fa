"""``continue`` (branches, bifurcations, period-doubling cascades) and ``orbit-diagram``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import (CliError, check_int, check_job, check_output, console, deprecated, emit_json, parse_axis_ranges,
                     parse_number, parse_sets, parse_vector, write_output, write_with_sidecar)

BRANCH_SUFFIXES = (".csv", ".parquet", ".pq")
SECONDS_PER_POINT = 0.05  # one continuation point (predictor, Newton corrector, multipliers), period 1 (an upper estimate)

from .basic import JsonOpt, KOpt, PeriodOpt, SetOpt, stride_count
from .common import resolve_model as _model
from .figures import FIGURE_SUFFIXES, FormatOpt, StyleOpt, check_style, drawing, figure_path, write_figure  # noqa: F401


def _param(model, name: str):
    try:
        return model.param(name)
    except ValueError as e:
        raise CliError(str(e), "see `gaitcycle models`") from None


class _Bar:
    """A rich progress bar on stderr over the parameter interval; silent when stderr is not a terminal."""

    def __init__(self, lo: float, hi: float, what: str):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        con = console()
        self.lo, self.span = lo, max(abs(hi - lo), 1e-300)
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
            console=con, transient=True, disable=not con.is_terminal,
        )
        self.task = self.progress.add_task(what, total=1.0, info="")

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def branch(self, level: int, n: int, lam: float):
        frac = min(abs(lam - self.lo) / self.span, 1.0)
        self.progress.update(self.task, completed=frac, info=f"level {level}  {n} points  λ = {lam:.8g}")

    def count(self, done: int, total: int):
        self.progress.update(self.task, completed=done / max(total, 1), info=f"{done}/{total} values")


def _branch_text(br) -> str:
    lines = [f"period-{br.k} branch in {br.param_name}: {len(br)} points, {br.param.min():.8g} .. {br.param.max():.8g}"]
    if br.origin.get("from"):
        lines[0] += f"  (switched at the {br.origin['from']} at {br.origin['param']:.10g})"
    n_st = int(br.stable.sum())
    lines.append(f"  stable at {n_st} of {len(br)} points; stop: {br.stop_reason}")
    for sp in br.special_points:
        lo, hi = sp.bracket
        mu = ", ".join(f"{v.real:+.6f}{v.imag:+.6f}i" if abs(v.imag) > 0 else f"{v.real:+.6f}" for v in sp.multipliers)
        lines.append(f"  {sp.kind:<16} {br.param_name} = {sp.param:.12g}  bracket [{lo:.12g}, {hi:.12g}]  μ: {mu}")
    return "\n".join(lines)


def _out_path(out: Path, k: int, level: int) -> Path:
    return out if level == 0 else out.with_name(f"{out.stem}.k{k}{out.suffix}")


def continue_cmd(
    model: Annotated[str, typer.Argument(help="Model name (see `gaitcycle models`).")],
    param: Annotated[str, typer.Option("--param", help="Parameter to continue in.")],
    to: Annotated[str, typer.Option("--to", help="End value of the parameter (sets the direction).")],
    from_: Annotated[Optional[str], typer.Option("--from", help="Start value (default: --set value or the model default).")] = None,
    set_: SetOpt = None,
    guess: Annotated[Optional[str], typer.Option(help="Full-state guess V1,V2,... at the start value.")] = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait to start from (default: the model's first).")] = None,
    k: KOpt = None,
    period: PeriodOpt = None,
    ds: Annotated[float, typer.Option(help="First step (θ-norm for arclength, parameter units for natural).")] = 1e-3,
    ds_max: Annotated[float, typer.Option(help="Largest step.")] = 1e-3,
    max_points: Annotated[int, typer.Option(help="Point budget per branch.")] = 300,
    natural: Annotated[bool, typer.Option("--natural", help="Natural-parameter continuation (stops at folds).")] = False,
    cascade: Annotated[int, typer.Option(help="Follow this many period doublings by branch switching.")] = 0,
    out: Annotated[Optional[Path], typer.Option(help="Write the branch to .csv (with its metadata in NAME.csv.json) or .parquet (cascade: NAME.k2.csv, ...).")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Write a figure (state against parameter, multipliers): .png, .svg or .pdf.")] = None,
    fmt: FormatOpt = None,
    style: StyleOpt = None,
    yes: Annotated[bool, typer.Option("--yes", help="Run a job estimated to take over 10 minutes or 2 GB anyway.")] = False,
    json: JsonOpt = False,
):
    """Continue a gait in a parameter; detect and locate folds, period doublings, Neimark-Sacker points and falls."""
    from ..families import ContinuationOptions, GaitProblem, Natural, PseudoArclength
    from ..families import cascade as run_cascade
    from ..families import continuation
    from ..io.branch import save_branch, save_branch_meta

    m = _model(model)
    p_info = _param(m, param)
    sets = parse_sets(m, set_)
    if out is not None:
        check_output(out, suffixes=BRANCH_SUFFIXES)
    if plot is not None:
        plot, fmt = figure_path(plot, fmt)
    check_style(style)
    if guess is not None and gait is not None:
        raise CliError("give either --guess or --gait, not both", "--guess starts at a state; --gait picks a catalogued gait")
    period = stride_count(k, period)
    check_int(max_points, what="--max-points", low=2, high=100_000, example="300")
    check_int(cascade, what="--cascade", low=0, high=12, example="4")
    for name, v in (("--ds", ds), ("--ds-max", ds_max)):
        if not (math.isfinite(v) and v != 0):
            raise CliError(f"{name} must be a finite nonzero number, got {v!r}", "e.g. --ds 1e-3 --ds-max 1e-3")
    check_job(f"continue --max-points {max_points}" + (f" --cascade {cascade}" if cascade else ""),
              memory=(cascade + 1) * max_points * 64 * len(m.state_names) ** 2,
              seconds=(cascade + 1) * max_points * SECONDS_PER_POINT * (period or 1), yes=yes,
              smaller="use fewer --max-points or a smaller --cascade")
    end = parse_number(to, what="--to", angle_ok=p_info.angle)
    if from_ is not None:
        sets[param] = parse_number(from_, what="--from", angle_ok=p_info.angle)
    start_value = sets.get(param, p_info.default)
    if end == start_value:
        raise CliError(f"--to {end:g} equals the start value", "give --from or --to a different value")
    if cascade < 0:
        raise CliError(f"--cascade must be >= 0, got {cascade}", "e.g. --cascade 4")
    if natural and cascade:
        raise CliError("--cascade needs pseudo-arclength continuation", "drop --natural")
    up = end > start_value
    try:
        opts = ContinuationOptions(
            p_min=-math.inf if up else end,
            p_max=end if up else math.inf,
            ds=abs(ds) if up else -abs(ds),
            ds_max=max(ds_max, abs(ds)),
            max_points=max_points,
        )
    except ValueError as e:
        raise CliError(str(e), "check --ds, --ds-max and --max-points") from None
    x0 = None
    if guess is not None:
        x0 = parse_vector(guess, len(m.state_names), what="--guess", names=m.state_names)
    prob = GaitProblem(m, param, params=sets, start=x0, gait=gait if x0 is None else None, k=period)
    alg = Natural() if natural else PseudoArclength()
    with _Bar(start_value, end, f"continuing {param}") as bar:
        if cascade:
            branches = run_cascade(prob, alg, opts, depth=cascade, progress=bar.branch)
        else:
            branches = [continuation(prob, alg, opts, progress=lambda n, lam: bar.branch(0, n, lam))]
    if out is not None:
        for level, br in enumerate(branches):
            path = _out_path(out, br.k, level)
            if path.suffix.lower() == ".csv":  # its metadata: NAME.csv.json beside it
                write_with_sidecar(path, lambda tmp: save_branch(br, tmp, integrator=prob.integrator, sidecar=False),
                                   lambda tmp: save_branch_meta(br, tmp, integrator=prob.integrator))
            else:  # Parquet keeps its metadata in the file
                write_output(path, lambda tmp: save_branch(br, tmp, integrator=prob.integrator))
    if plot is not None:
        _plot_branches(branches, plot, m, fmt=fmt, style=style, params=sets, integrator=prob.integrator)
    if json:
        first = branches[0].to_dict()
        if len(branches) > 1:
            first["branches"] = [b.to_dict() for b in branches[1:]]
        emit_json(first)
        return
    for br in branches:
        print(_branch_text(br))


def _plot_branches(branches, path: Path, model, *, fmt: str, style=None, params=None, integrator=None) -> None:
    """The continue command's figure; ``path`` and ``fmt`` as ``figure_path`` checked them."""
    from ..plot.branch import figure, plot_branch, plot_multipliers
    from ..plot.style import legend_outside, short_title

    with drawing(style):
        fig, axs = figure(ncols=2, size=(4.0, 3.4))
        plot_branch(list(branches), coord=0, ax=axs[0, 0], model=model)
        axs[0, 0].set_title(f"{short_title(model)}\nsolid: stable, dashed: unstable")
        plot_multipliers(branches[0], ax=axs[0, 1])
        axs[0, 1].set_title(f"multipliers along the period-{branches[0].k} branch")
        legend_outside(axs[0, 1])
        fig.legend(*axs[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=4)  # off the data
        write_figure(fig, path, fmt, model=model, params=params, integrator=integrator,
                     caption=f"Continuation of the period-{branches[0].k} gait in {branches[0].param_name}.")


def _one_range(m, items, param):
    """(parameter, (lo, hi)) from ``--range NAME=LO:HI`` (one axis), or from the old ``--range LO HI``
    with ``--param`` (a deprecation notice)."""
    angles = [q.name for q in m.params if q.angle]
    if len(items) != 1:
        raise CliError(f"orbit-diagram has one axis: give --range once, got it {len(items)} times",
                       "e.g. --range slope=0.014:0.0196")
    item = items[0]
    if "=" not in item and ":" in item:  # the old spelling LO HI (joined by legacy_range_args)
        if param is None:
            raise CliError(f"--range {item.replace(':', ' ')} names no parameter", "write --range NAME=LO:HI, e.g. --range slope=0.014:0.0196")
        deprecated(f"--range {item.replace(':', ' ')}", f"--range {param}={item}")
        item = f"{param}={item}"
    if "=" in item:
        _param(m, item.split("=", 1)[0].strip())
    ((name, bounds),) = parse_axis_ranges([item], angles=angles, example="slope=0.014:0.0196").items()
    if param is not None and param != name:
        raise CliError(f"--param {param} and --range {name}=... name different parameters", f"drop --param, or write --range {param}=LO:HI")
    return name, bounds


def orbit_cmd(
    model: Annotated[str, typer.Argument(help="Model name (see `gaitcycle models`).")],
    range_: Annotated[list[str], typer.Option("--range", help="NAME=LO:HI: the parameter on the grid and its interval, e.g. slope=0.014:0.0196.")],
    param: Annotated[Optional[str], typer.Option("--param", help="Parameter on the grid (default: the --range's NAME).")] = None,
    n: Annotated[int, typer.Option("--n", help="Number of grid values.")] = 100,
    set_: SetOpt = None,
    guess: Annotated[Optional[str], typer.Option(help="Full-state start V1,V2,... (default: the catalogued gait at LO).")] = None,
    transient: Annotated[int, typer.Option(help="Strides dropped at each value.")] = 300,
    keep: Annotated[int, typer.Option(help="Post-impact states kept at each value.")] = 32,
    follow: Annotated[bool, typer.Option("--follow/--no-follow", help="Start each value from the previous value's final state.")] = True,
    yes: Annotated[bool, typer.Option("--yes", help="Run a job estimated to take over 10 minutes or 2 GB anyway.")] = False,
    out: Annotated[Optional[Path], typer.Option(help="Write the diagram (.csv long table or .npz).")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Write a figure: .png, .svg or .pdf.")] = None,
    fmt: FormatOpt = None,
    style: StyleOpt = None,
    json: JsonOpt = False,
):
    """Brute-force orbit diagram: iterate the stride map over a parameter grid, keep the last states."""
    import numpy as np

    from ..families import orbit_diagram

    m = _model(model)
    param, (lo, hi) = _one_range(m, range_, param)
    p_info = _param(m, param)
    sets = parse_sets(m, set_)
    if out is not None:
        check_output(out, suffixes=(".csv", ".npz"))
    if plot is not None:
        plot, fmt = figure_path(plot, fmt)
    check_style(style)
    check_int(n, what="--n", low=2, example="100")
    check_int(keep, what="--keep", low=1, example="32")
    check_int(transient, what="--transient", low=0, example="300")
    check_job(f"orbit-diagram --n {n}", memory=n * keep * (len(m.state_names) + 2) * 8 * 4,
              seconds=n * (transient + keep) * 5e-4, yes=yes, smaller="use fewer --n, --transient or --keep")
    for v in (lo, hi):
        try:
            p_info.check(v)
        except ValueError as e:
            raise CliError(str(e), "see `gaitcycle models` for valid ranges") from None
    x0 = parse_vector(guess, len(m.state_names), what="--guess", names=m.state_names) if guess else None
    values = np.linspace(lo, hi, n)
    with _Bar(0.0, 1.0, "orbit diagram") as bar:
        od = orbit_diagram(
            m, param, values, params={**sets, param: lo}, start=x0, n_transient=transient, n_keep=keep,
            follow=follow, progress=bar.count,
        )
    if out is not None:
        from ..io.meta import provenance, write_sidecar

        meta = provenance(model=m, params={**sets, param: lo}, grid={"param": param, "lo": lo, "hi": hi, "n": n},
                          transient=transient, keep=keep, follow=follow)
        write_with_sidecar(out, lambda tmp: od.save(str(tmp)), lambda tmp: write_sidecar(tmp, meta))
    if plot is not None:
        from ..plot.branch import figure, plot_orbit_diagram
        from ..plot.style import short_title

        with drawing(style):
            fig, axs = figure(size=(4.6, 3.4))
            plot_orbit_diagram(od, ax=axs[0, 0], model=m)
            axs[0, 0].set_title(f"{short_title(m)}: orbit diagram\n({transient} strides dropped, {keep} kept)")
            write_figure(fig, plot, fmt, model=m, params={**sets, param: lo},
                         caption=f"Orbit diagram over {param} in [{lo:g}, {hi:g}], {n} values.",
                         grid={"param": param, "lo": lo, "hi": hi, "n": n, "transient": transient, "keep": keep})
    periods = od.periods()
    loss = od.loss_of_gait()
    if json:
        emit_json(
            {
                "model": m.name,
                "param_name": param,
                "values": od.values.tolist(),
                "periods": periods.tolist(),
                "fell": od.fell.tolist(),
                "fell_at": od.fell_at.tolist(),
                "states": np.where(np.isfinite(od.states), od.states, None).tolist(),
                "loss_of_gait": list(loss) if loss else None,
            }
        )
        return
    print(f"{m.title}: orbit diagram over {param} in [{lo:g}, {hi:g}], {n} values")
    for v, per, f in zip(od.values, periods, od.fell):
        print(f"  {param} = {v:.8g}: " + ("fell" if f else (f"period {per}" if per > 0 else "no period <= keep/2 (chaotic or slow)")))
    if loss:
        print(f"  the walker falls from {loss[1]:.8g} on (last walking value {loss[0]:.8g})")


def register(app: typer.Typer) -> None:
    app.command("continue")(continue_cmd)
    app.command("orbit-diagram")(orbit_cmd)
