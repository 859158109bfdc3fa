"""``prove``: a computer-assisted proof that a gait exists in a box and is stable or unstable."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from .basic import GuessOpt, JsonOpt, ModelArg, ModelFileOpt, SetOpt, start_from_options
from .common import check_int, emit_json, parse_sets, resolve_model


def prove_cmd(
    model: ModelArg = None,
    set_: SetOpt = None,
    guess: GuessOpt = None,
    gait: Annotated[Optional[str], typer.Option(help="Catalogued gait to prove (default: the model's first).")] = None,
    order: Annotated[int, typer.Option("--order", help="Taylor order of the validated integrator.")] = 20,
    model_file: ModelFileOpt = None,
    json: JsonOpt = False,
):
    """Prove, in ball arithmetic, that exactly one gait lies in a small box, and decide its stability.

    The float gait (found as by `cycle`) centres the box; the model's own equations are
    enclosed by a validated Taylor integrator (Lohner's QR, C¹ variational equations), the
    strike by interval Newton with the arming rule proved, existence and uniqueness by
    Krawczyk's test, and the multipliers by Gershgorin discs (docs/proofs.md).

    Verdicts: proved-stable, proved-unstable, exists-stability-undecided (exit 0);
    not-proved, with its reason (exit 1).
    """
    import numpy as np

    from ..verify import prove

    m = resolve_model(model, model_file)
    params = parse_sets(m, set_)
    x0 = start_from_options(m, guess, gait)
    check_int(order, what="--order", low=4, high=60, example="20")
    r = prove(m, params=params, guess=None if x0 is None else np.asarray(x0, dtype=float), gait=gait, order=order)
    if json:
        emit_json(r.to_dict())
    else:
        print(str(r))
    if r.verdict == "not-proved":
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("prove")(prove_cmd)
