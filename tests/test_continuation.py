"""Continuation, bifurcation detection, branch switching and orbit diagrams.

Exact answers come from maps wrapped as stride maps (families.discrete): the quadratic
map z ↦ z² + c (fold at c = 1/4 with z = 1/2; period doublings at c = −3/4, −5/4 and
−1.3680989394, the last from the literature on the Feigenbaum cascade of the real
quadratic family) and the delayed logistic map (x, y) ↦ (y, r y (1 − x)) (Neimark–
Sacker at r = 2, multipliers e^{±iπ/3}). The walker's period doubling is checked
against brute-force orbit diagrams and natural-parameter continuation.
"""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import gaitcycle as gc
from gaitcycle.families import (
    Branch,
    ContinuationOptions,
    GaitProblem,
    Natural,
    PseudoArclength,
    cascade,
    continuation,
    orbit_diagram,
)
from gaitcycle.families.discrete import discrete_map_model
from gaitcycle.io import branch_to_frame, load_branch, save_branch
from gaitcycle.models import Param

QUAD = discrete_map_model(
    "quadratic", lambda z, p: z**2 + p["c"], ("z",), (Param("c", 0.0, "", "shift", low=-2.5, high=1.0),)
)
DELAYED = discrete_map_model(
    "delayed-logistic",
    lambda z, p: jnp.stack([z[1], p["r"] * z[1] * (1.0 - z[0])]),
    ("x", "y"),
    (Param("r", 1.5, "", "growth rate", low=0.0, high=4.0),),
)
PD_QUAD = (-0.75, -1.25, -1.3680989394)
WALKER = gc.models.simplest


def _quad_problem(c=0.0):
    z = 0.5 * (1.0 - math.sqrt(1.0 - 4.0 * c))  # the fixed point with multiplier 2z < 1
    return GaitProblem(QUAD, "c", params={"c": c}, start=np.array([0.0, z]))


@pytest.fixture(scope="module")
def quad_fold():
    return continuation(_quad_problem(), PseudoArclength(), ContinuationOptions(p_min=-1.0, p_max=1.0, ds=0.01, ds_max=0.05))


@pytest.fixture(scope="module")
def quad_cascade():
    opts = ContinuationOptions(p_min=-1.4, p_max=0.2, ds=-0.01, ds_max=0.02)
    return cascade(_quad_problem(), PseudoArclength(), opts, depth=2)


@pytest.fixture(scope="module")
def walker_cascade():
    """Period-1 branch from slope 0.009, switched at its doubling, both ending at slope 0.0165."""
    opts = ContinuationOptions(p_max=0.0165, ds=2e-3, ds_max=2e-3)
    prob = GaitProblem(WALKER, "slope", params={"slope": 0.009})
    return cascade(prob, PseudoArclength(), opts, depth=1)


# ---------------------------------------------------------------- exact answers on maps
def test_fold_located_and_passed(quad_fold):
    folds = quad_fold.special("fold")
    assert len(folds) == 1
    sp = folds[0]
    # λ is extremal at a fold: both bracket ends (either side in arclength) lie just below it
    assert sp.bracket[1] - sp.bracket[0] < 1e-9 and sp.bracket[1] <= 0.25 + 1e-9  # + the corrector tolerance
    assert abs(sp.param - 0.25) < 1e-8
    assert abs(sp.section_state[0] - 0.5) < 1e-4  # z = 1/2 at the fold, where the branch is vertical
    assert abs(sp.multipliers[0] - 1.0) < 1e-4
    # went round: it ends on the upper branch z = (1 + sqrt(1 - 4c)) / 2, multiplier 2z > 1, unstable
    c_end, z_end = quad_fold.param[-1], quad_fold.section_state[-1, 0]
    assert c_end == pytest.approx(-1.0)
    assert z_end == pytest.approx(0.5 * (1 + math.sqrt(1 - 4 * c_end)), abs=1e-9)
    assert not quad_fold.stable[-1] and quad_fold.stable[0]
    # along the whole branch G = 0: z² + c = z
    z = quad_fold.section_state[:, 0]
    assert np.max(np.abs(z**2 + quad_fold.param - z)) < 1e-9


def test_natural_continuation_stops_at_the_fold(quad_fold):
    br = continuation(_quad_problem(), Natural(), ContinuationOptions(p_max=1.0, ds=0.01, ds_max=0.05))
    # it gets to the fold (ds is halved down to ds_min) but not round it; the last point may sit
    # just past 1/4 by the accepted residual (a near-solution at the noise floor)
    assert 0.25 - 1e-4 < br.param.max() < 0.25 + 1e-7 and br.param[-1] == br.param.max()
    assert "ds_min" in br.stop_reason
    # where both exist, the natural and arclength branches are the same curve
    lower = quad_fold.section_state[:, 0] < 0.5
    away = br.param < 0.2  # z(c) has a square-root end at the fold: interpolate away from it
    z_interp = np.interp(br.param[away], quad_fold.param[lower], quad_fold.section_state[lower, 0])
    assert np.max(np.abs(z_interp - br.section_state[away, 0])) < 2e-3  # linear interpolation error only
    z = br.section_state[:, 0]
    assert np.max(np.abs(z**2 + br.param - z)) < 1e-7  # on G = 0 up to the accepted residual
    exact = 0.5 * (1 - np.sqrt(1 - 4 * br.param[away]))
    assert np.max(np.abs(z[away] - exact)) < 1e-9


def test_period_doubling_cascade_on_the_quadratic_map(quad_cascade):
    assert [b.k for b in quad_cascade] == [1, 2, 4]
    for br, c_pd in zip(quad_cascade, PD_QUAD):
        pds = br.special("period-doubling")
        assert pds, f"no period doubling on the period-{br.k} branch"
        sp = pds[0]
        assert abs(sp.param - c_pd) < 1e-8, (br.k, sp.param)
        assert sp.bracket[0] - 1e-9 <= c_pd <= sp.bracket[1] + 1e-9
        assert np.min(np.abs(sp.multipliers + 1.0)) < 1e-6
    # the period-2 branch is the 2-cycle z² + z + c + 1 = 0 (the roots other than the fixed points)
    br2 = quad_cascade[1]
    z, c = br2.orbit[:, :, 1], br2.param
    assert np.max(np.abs(z[:, 0] ** 2 + z[:, 0] + c + 1.0)) < 1e-9
    assert np.max(np.abs(z[:, 0] + z[:, 1] + 1.0)) < 1e-9  # the two points sum to −1
    assert br2.origin["from"] == "period-doubling" and br2.origin["parent_k"] == 1


def test_neimark_sacker_on_the_delayed_logistic_map():
    prob = GaitProblem(DELAYED, "r", params={"r": 1.5}, start=np.array([0.0, 1 / 3, 1 / 3]))
    br = continuation(prob, PseudoArclength(), ContinuationOptions(p_max=2.3, ds=0.01, ds_max=0.02))
    ns = br.special("neimark-sacker")
    assert len(ns) == 1
    assert abs(ns[0].param - 2.0) < 1e-8
    assert ns[0].bracket[0] - 1e-12 <= 2.0 <= ns[0].bracket[1] + 1e-12
    assert np.allclose(sorted(np.angle(ns[0].multipliers)), [-math.pi / 3, math.pi / 3], atol=1e-6)
    assert not br.special("period-doubling") and not br.special("fold")


def test_orbit_diagram_brackets_the_located_doublings(quad_cascade):
    located = [b.special("period-doubling")[0].param for b in quad_cascade[:2]]
    values = np.array([located[1] - 0.02, located[1] + 0.02, located[0] - 0.02, located[0] + 0.02])
    od = orbit_diagram(QUAD, "c", values, params={"c": -0.5}, start=np.array([0.0, 0.1]), n_transient=3000,
                       n_keep=16, follow=False)
    assert od.periods(1e-8).tolist() == [4, 2, 2, 1]
    assert not od.fell.any()


# ---------------------------------------------------------------- the simplest walker
def test_walker_period_doubling(walker_cascade):
    br1, br2 = walker_cascade
    sp = br1.special("period-doubling")[0]
    assert abs(sp.param - 0.0151) < 1e-4  # Garcia et al. 1998: about 0.0151
    assert sp.bracket[1] - sp.bracket[0] < 1e-9
    assert np.min(np.abs(sp.multipliers + 1.0)) < 1e-6
    assert br1.stable[br1.param < sp.bracket[0]].all() and not br1.stable[br1.param > sp.bracket[1]].any()
    assert br2.k == 2 and br2.param[-1] == pytest.approx(0.0165)
    assert br2.stable.all()  # the period-2 gait is stable between the first and the second doubling


def test_walker_branches_match_the_orbit_diagram(walker_cascade):
    br1, br2 = walker_cascade
    pd = br1.special("period-doubling")[0].param
    values = np.array([pd - 4e-4, 0.0165])
    start = br1.state[np.argmin(np.abs(br1.param - values[0]))]  # the walker's basin is small: start near the gait
    od = orbit_diagram(WALKER, "slope", values, params={"slope": 0.009}, start=start, n_transient=400,
                       n_keep=8, follow=True, batch=2)
    assert od.periods(1e-7).tolist() == [1, 2]
    theta_od, theta_br = od.states[1, :, 0], br2.orbit[-1, :, 0]
    dist = np.abs(theta_od[:, None] - theta_br[None, :])  # each kept state is one of the two branch states
    assert np.max(np.min(dist, axis=1)) < 1e-8
    assert set(np.argmin(dist, axis=1)) == {0, 1}


def test_natural_and_arclength_agree_on_the_walker(walker_cascade):
    br_pa = walker_cascade[0]
    opts = ContinuationOptions(p_max=0.0165, ds=5e-4, ds_max=5e-4)
    br_nat = continuation(GaitProblem(WALKER, "slope", params={"slope": 0.009}), Natural(), opts)
    assert br_nat.param[-1] == pytest.approx(0.0165)
    assert np.allclose(br_nat.section_state[-1], br_pa.section_state[-1], atol=1e-8)
    pd_nat = br_nat.special("period-doubling")[0].param
    assert abs(pd_nat - br_pa.special("period-doubling")[0].param) < 1e-8


def test_long_step_is_a_loss_of_gait(walker_cascade):
    br1 = walker_cascade[0]
    limit = 3.9  # the step time grows with the slope; the gait is "lost" where it passes 3.9
    opts = ContinuationOptions(p_max=0.0165, ds=2e-3, ds_max=2e-3, max_step_time=limit)
    br = continuation(GaitProblem(WALKER, "slope", params={"slope": 0.009}), PseudoArclength(), opts)
    falls = br.special("fall")
    assert len(falls) == 1 and "max_step_time" in falls[0].note
    expected = np.interp(limit, br1.period, br1.param)  # the step time is monotone on this piece
    lo, hi = falls[0].bracket
    assert lo - 1e-5 <= expected <= hi + 1e-5
    assert br.period.max() <= limit


# ---------------------------------------------------------------- data, options, CLI
def test_branch_save_load_round_trip(tmp_path, walker_cascade):
    for br in walker_cascade:
        path = tmp_path / f"b{br.k}.csv"
        save_branch(br, path)
        back = load_branch(path)
        for name in ("param", "orbit", "section_state", "period", "step_times", "multipliers", "stable", "arclength"):
            assert np.array_equal(getattr(back, name), getattr(br, name)), name
        assert [sp.to_dict() for sp in back.special_points] == [sp.to_dict() for sp in br.special_points]
        assert (back.k, back.param_name, back.origin, back.stop_reason) == (br.k, br.param_name, br.origin, br.stop_reason)
    with pytest.raises(ValueError, match="extension"):
        save_branch(walker_cascade[0], tmp_path / "b.txt")


def test_branch_file_methods_are_deprecated_aliases_of_io(tmp_path, walker_cascade):
    """Branch.save/load/to_frame (the engine's old file methods) warn and give what io gives."""
    br = walker_cascade[0]
    with pytest.warns(DeprecationWarning, match="save_branch"):
        br.save(tmp_path / "old.csv")
    save_branch(br, tmp_path / "new.csv")
    assert (tmp_path / "old.csv").read_text() == (tmp_path / "new.csv").read_text()
    with pytest.warns(DeprecationWarning, match="load_branch"):
        back = Branch.load(tmp_path / "new.csv")
    assert np.array_equal(back.multipliers, br.multipliers)
    with pytest.warns(DeprecationWarning, match="branch_to_frame"):
        assert br.to_frame().equals(branch_to_frame(br))


def test_branch_parquet_round_trip(tmp_path, walker_cascade):
    pytest.importorskip("pyarrow")
    br = walker_cascade[1]
    save_branch(br, tmp_path / "b.parquet")
    back = load_branch(tmp_path / "b.parquet")
    assert np.array_equal(back.multipliers, br.multipliers)
    assert [sp.to_dict() for sp in back.special_points] == [sp.to_dict() for sp in br.special_points]


@pytest.mark.parametrize(
    "kwargs, word",
    [({"ds": 0.0}, "ds"), ({"p_min": 1.0, "p_max": 0.0}, "p_min"), ({"max_points": 0}, "max_points"),
     ({"stop_at": ("cusp",)}, "stop_at"), ({"ds": 0.1, "ds_max": 0.01}, "ds_max")],
)
def test_options_are_checked_at_construction(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ContinuationOptions(**kwargs)


def test_problem_is_checked_at_construction():
    with pytest.raises(ValueError, match="no parameter 'slpe'"):
        GaitProblem(WALKER, "slpe")
    with pytest.raises(ValueError, match="theta"):
        PseudoArclength(theta=1.5)


def test_cli_continue_and_orbit_diagram(tmp_path, walker_cascade):
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    runner = CliRunner()
    out = tmp_path / "b.csv"
    res = runner.invoke(app, ["continue", "simplest", "--param", "slope", "--from", "0.014", "--to", "0.0155",
                              "--json", "--out", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data["branch"]) >= {"param", "state", "period", "multipliers", "stable"}
    (sp,) = data["special_points"]
    assert sp["kind"] == "period-doubling" and sp["bracket"][0] <= sp["param"] <= sp["bracket"][1]
    assert abs(sp["param"] - walker_cascade[0].special("period-doubling")[0].param) < 1e-8
    assert load_branch(out).special_points[0].kind == "period-doubling"

    res = runner.invoke(app, ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.0145", "0.0165",
                              "--n", "2", "--transient", "400", "--keep", "8", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["periods"] == [1, 2]

    res = runner.invoke(app, ["continue", "simplest", "--param", "slope", "--to", "0.009"])
    assert res.exit_code == 2 and "error:" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.02", "0.01"])
    assert res.exit_code == 2 and "LO < HI" in res.output


@pytest.mark.slow
def test_walker_cascade_approaches_feigenbaum(walker_cascade):
    """Doublings 1→2→4→8→16 on the walker; the gap ratios head for δ = 4.669 (Garcia et al. 1998 report
    5.9, 5.2, 4.6 from coarser computations)."""
    opts = ContinuationOptions(p_max=0.01835, ds=2e-3, ds_max=2e-3, stop_at=("period-doubling",))
    brs = cascade(GaitProblem(WALKER, "slope", params={"slope": 0.009}), PseudoArclength(), opts, depth=3)
    gam = np.array([b.special("period-doubling")[0].param for b in brs])
    assert len(gam) == 4 and np.all(np.diff(gam) > 0)
    assert abs(gam[0] - walker_cascade[0].special("period-doubling")[0].param) < 1e-8
    gaps = np.diff(gam)
    ratios = gaps[:-1] / gaps[1:]
    assert np.all((ratios > 4.0) & (ratios < 6.0))
    assert abs(ratios[-1] - 4.669) < 0.1


@pytest.mark.slow
def test_rimless_wheel_in_alpha_matches_the_closed_form_and_loses_its_gait():
    """Any model, any parameter leaf: the rimless wheel continued in the spoke half-angle α at slope γ.

    Along the branch ω* = cot 2α √(4 (g/l) sin α sin γ) with multiplier cos² 2α. The gait exists while
    the wheel gets over the top: ω*² > 2 (g/l)(1 − cos(α − γ)); at equality the step time diverges
    (it creeps past the upright equilibrium), the loss of gait by a blown-up step period.
    """
    from scipy.optimize import brentq

    model = gc.models.rimless
    g_l, gamma = 9.81, 0.08
    crit = lambda a: (4 * g_l * math.sin(a) * math.sin(gamma)) / math.tan(2 * a) ** 2 - 2 * g_l * (1 - math.cos(a - gamma))  # noqa: E731
    alpha_c = brentq(crit, 0.3, 0.6)
    prob = GaitProblem(model, "alpha", params={"alpha": 0.3, "slope": gamma})
    opts = ContinuationOptions(p_max=0.6, ds=0.02, ds_max=0.05, max_step_time=3.0)
    br = continuation(prob, PseudoArclength(), opts)
    (fall,) = br.special("fall")
    assert "max_step_time" in fall.note
    assert alpha_c - 1e-3 < fall.bracket[0] <= fall.bracket[1] < alpha_c + 1e-9
    for alpha, z, mu, T in zip(br.param, br.section_state[:, 0], br.multipliers[:, 0], br.period):
        w, m = _rimless(model.make_params({"alpha": float(alpha), "slope": gamma}))
        tol = 1e-8 if T < 1.0 else 1e-5  # near the separatrix the map's sensitivity grows like e^{T √(g/l)}
        assert z == pytest.approx(w, rel=tol)
        assert mu.real == pytest.approx(m, abs=10 * tol)  # forward sensitivities are not error-controlled


def _rimless(p):
    import importlib

    w, m = importlib.import_module("gaitcycle.models._rimless").fixed_point(p)
    return float(w), float(m)
