"""``animate`` and ``report``: a walking GIF, and a self-contained HTML page of a gait."""

from __future__ import annotations

import sys
from typing import Annotated, Optional

import typer

from .basic import JsonOpt, ModelArg, ModelFileOpt, SetOpt
from .common import CliError, check_int, check_output, emit_json, parse_sets, parse_vector, resolve_model, write_output
from .figures import StyleOpt, check_style, drawing

MAX_DRAWN_STEPS = 500  # strides in one animation or report

GuessOpt = Annotated[Optional[str], typer.Option(help="Full-state guess for Newton (V1,V2,...).")]
X0Opt = Annotated[Optional[str], typer.Option("--x0", help="Start the walk here, without Newton (may fall).")]
StepsOpt = Annotated[int, typer.Option("--steps", help="Number of strides to draw.")]


def gait_and_walk(m, params: dict, guess, x0, steps: int, gait_name=None):
    """(gait or None, walk, params pytree, note) for the commands that draw a walker."""
    from ..cycles.gait import GaitNotFound, find_gait
    from ..maps.simulate import prefetch_simulate, simulate

    check_int(steps, what="--steps", low=1, high=MAX_DRAWN_STEPS, example="6")
    if guess is not None and x0 is not None:
        raise CliError("give either --guess or --x0, not both",
                       "--guess starts Newton there and draws the gait; --x0 draws the walk from that state as it is")
    if guess is not None and gait_name is not None:
        raise CliError("give either --guess or --gait, not both", "--guess starts Newton at a state; --gait picks a catalogued gait")
    if m.geometry is None:
        raise CliError(f"model {m.name!r} has no geometry to draw",
                       "give the Model a geometry(x, params) function, or build it with gaitcycle.mechanics (point_masses) "
                       "for a default stick figure")
    p = m.make_params(params)
    n = len(m.state_names)
    gait, note = None, ""
    if x0 is not None:
        start = parse_vector(x0, n, what="--x0", names=m.state_names)
    else:
        g0 = parse_vector(guess, n, what="--guess", names=m.state_names) if guess else None
        prefetch_simulate(m, params)  # the walk's program compiles on the second core while the gait is found
        try:
            gait = find_gait(m, g0, params=params, gait=gait_name if g0 is None else None)
            start = gait.state
        except GaitNotFound as e:
            if g0 is None:
                raise
            start, note = g0, f"no gait from the guess ({e.reason}); drawing the walk from the guess itself"
    walk = simulate(m, start, p, steps)
    return gait, walk, p, note


def animate_cmd(
    model: ModelArg = None,
    out: Annotated[str, typer.Option("--out", help="GIF file to write.")] = "walk.gif",
    steps: StepsOpt = 6,
    set_: SetOpt = None,
    guess: GuessOpt = None,
    x0: X0Opt = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait (default: the model's first).")] = None,
    fps: Annotated[int, typer.Option(help="Frames per second of model time.")] = 25,
    model_file: ModelFileOpt = None,
    json: JsonOpt = False,
):
    """Draw the walker on its slope stepping through N strides of a simulated gait (GIF)."""
    from ..plot.animate import animate_gif
    from ..plot.frames import walk_frames

    m = resolve_model(model, model_file)
    check_int(fps, what="--fps", low=1, high=100, example="25")
    check_output(out, suffixes=(".gif",))
    g, walk, p, note = gait_and_walk(m, parse_sets(m, set_), guess, x0, steps, gait)
    frames = walk_frames(m, walk, p, fps=fps)
    if len(frames.times) > 20_000:
        raise CliError(f"the animation would have {len(frames.times)} frames", "use fewer --steps or a lower --fps")
    import json as _json

    from ..io.meta import provenance
    from ..plot.style import short_title

    comment = _json.dumps(provenance(model=m, params=p, steps=steps, fps=fps), default=str)
    write_output(out, lambda tmp: animate_gif(frames, str(tmp), title=short_title(m), fps=fps, comment=comment))
    res = {"model": m.name, "out": out, "frames": int(len(frames.times)), "steps_completed": walk.steps,
           "fell": walk.fell, "fell_at_stride": walk.fell_at, "reason": walk.reason, "note": note}
    if json:
        emit_json(res)
    else:
        if note:
            print(f"note: {note}", file=sys.stderr)
        print(f"wrote {out}: {res['frames']} frames, {walk.steps} strides; {walk.reason}")


def report_cmd(
    model: ModelArg = None,
    out: Annotated[str, typer.Option("--out", help="HTML file to write.")] = "report.html",
    steps: StepsOpt = 6,
    set_: SetOpt = None,
    guess: GuessOpt = None,
    x0: X0Opt = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait (default: the model's first).")] = None,
    model_file: ModelFileOpt = None,
    prove: Annotated[bool, typer.Option("--prove", help="Add the verdict of `gaitcycle prove` on the gait (seconds more).")] = False,
    style: StyleOpt = None,
    json: JsonOpt = False,
):
    """Write one self-contained HTML page: parameters, gait, multipliers, figures, animated walker."""
    from ..plot import gait as gplot
    from ..plot.frames import walk_frames
    from ..report.html import figure_to_data_uri, render_report

    m = resolve_model(model, model_file)
    check_output(out, suffixes=(".html", ".htm"))
    check_style(style)
    g, walk, p, note = gait_and_walk(m, parse_sets(m, set_), guess, x0, steps, gait)
    params = {k: float(v) for k, v in p.items()}
    with drawing(style):  # the page's figures in gaitcycle's figure style, and the user's --style
        figs = [("Phase portrait over the walk", figure_to_data_uri(gplot.phase_portrait(m, walk))),
                ("Coordinates against time", figure_to_data_uri(gplot.time_series(m, walk)))]
        if g is not None:
            figs.append(("Floquet multipliers and the unit circle", figure_to_data_uri(gplot.multipliers_plot(g))))
    tables, proof = [], None
    if prove and g is not None:
        from ..verify import prove as prove_gait

        proof = prove_gait(m, params=params, guess=g.state)
        rows = [("verdict", proof.verdict), ("reason", proof.reason)]
        if proof.step_time:
            rows += [("box radius (max)", f"{max(proof.box_radius):.1e}"),
                     ("step time", f"[{proof.step_time[0]:.12f}, {proof.step_time[1]:.12f}]")]
            rows += [("multiplier disc", f"{d.center[0]:+.8f}{d.center[1]:+.8f}i, radius {d.radius:.1e}")
                     for d in proof.multipliers]
        tables.append(("Computer-assisted proof (docs/proofs.md)", ("quantity", "value"), rows))
    page = render_report(title=f"{m.title}", model=m, params=params, gait=g,
                         frames=walk_frames(m, walk, p), figures=figs, tables=tables, notes=note or walk.reason)
    write_output(out, lambda tmp: tmp.write_text(page, encoding="utf-8"))
    res = {"model": m.name, "out": out, "bytes": len(page.encode()), "gait_found": g is not None, "fell": walk.fell}
    if proof is not None:
        res["proof"] = {"verdict": proof.verdict, "reason": proof.reason}
    if json:
        emit_json(res)
    else:
        print(f"wrote {out} ({res['bytes'] / 1e3:.0f} kB)")


def register(app: typer.Typer) -> None:
    app.command("animate")(animate_cmd)
    app.command("report")(report_cmd)
