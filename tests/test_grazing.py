"""No wrong strike and no missed one: arming and grazing, against a dense scipy oracle.

The rule (README "Guards and arming", hybrid/crossing.py): an event is the first passage of
the watched surface from its before side (or zero) strictly to its after side, wherever it
happens inside a step; a tangency that touches zero and turns back is not a crossing. The
oracle (tests/oracles.py ``dense_stride``) applies the same rule to scipy's DOP853 at rtol
1e-12 with its dense output sampled 40 times per step, local maxima refined by Brent
minimisation and roots by brentq: it sees every dip through the surface.

For each walker, random post-impact starts near and far from its gaits: every start must
give the oracle's outcome (strike / fall / no strike), and the same strike time to 1e-7
where both strike. The default tier runs a few hundred starts per model and the worst
cases found in the large runs; the slow tier runs 10^4 per model (oracle on two processes).
"""

import functools
import importlib
import multiprocessing

import compass_oracle
import jax
import jax.numpy as jnp
import numpy as np
import oracles
import pytest

import gaitcycle as gc
from gaitcycle.hybrid.integrate import flow_to_guard
from gaitcycle.hybrid.lean import LeanDOP853

LEAN = LeanDOP853()
DIFFRAX = gc.Integrator()
SIMPLEST = gc.models.simplest
COMPASS = gc.models.compass
RIMLESS = gc.models.rimless
T_TOL = 1e-7

# The lane of the performance issue's closing note (simplest walker, slope 0.009). h = φ − 2θ
# crosses zero twice on [0, 2.75]: down at 2.424056 (the scuff, which arms the guard) and up at
# 2.708158 (the strike). The stride after the scuff's root starts on its own surface (h = 0,
# falling); a step from there can hold the strike too, and a sign test at the step's ends takes
# the root at its start, the scuff, for the strike (what the lean path did). The strike is the
# first passage of h from <= 0 to > 0 *after* the arming crossing: 2.708158.
LANE = np.array([0.19293792, -0.20638283, 0.38587584, -0.01517551])
LANE_SCUFF, LANE_STRIKE = 2.424056303348, 2.708158155077


def params(model):
    return model.make_params()


def oracle_of(model):
    p = {k: float(v) for k, v in params(model).items()}
    if model is SIMPLEST:
        return oracles.simplest_phases(p["slope"])
    if model is COMPASS:
        c = compass_oracle.coefficients(**{**compass_oracle.DEFAULTS, **p})
        return oracles.compass_phases(p["slope"], c)
    return oracles.rimless_phases(p["alpha"], p["slope"], p["gravity"], p["leg_length"])


def starts(model, n, seed=0):
    """n post-impact states: a third near each gait (5 % relative noise), the rest from a wide box."""
    rng = np.random.default_rng(seed)
    p = params(model)
    if model is SIMPLEST:
        near = [np.array([0.2003109005, -0.1998324730]), np.array([0.1939373698, -0.2038669274])]
        lo, hi = np.array([0.05, -0.45]), np.array([0.35, -0.05])
    elif model is COMPASS:
        near = [np.array([0.21689, -1.08428, -0.39728]), np.array([0.203, -1.197, -0.721])]
        lo, hi = np.array([0.05, -2.0, -2.0]), np.array([0.4, -0.5, 1.0])
    else:
        w = float(importlib.import_module("gaitcycle.models._rimless").fixed_point(p)[0])
        near = [np.array([w]), np.array([0.5 * w])]
        lo, hi = np.array([-1.0]), np.array([4.0])
    k = n // 3
    z = [g * (1 + 0.05 * rng.standard_normal((k, g.size))) for g in near]
    z.append(lo + (hi - lo) * rng.random((n - 2 * k, lo.size)))
    z = np.concatenate(z)
    return np.asarray(jax.vmap(lambda z: model.section.lift(z, p))(jnp.asarray(z)))


def _oracle_one(args):
    name, x0 = args
    rhs, phases, fall = oracle_of(MODELS[name])
    st, t, x = oracles.dense_stride(rhs, x0, phases, fall, t_max=DIFFRAX.t_max)
    return st, t


def oracle(name, xs, processes=1):
    work = [(name, x) for x in xs]
    if processes > 1:
        with multiprocessing.get_context("spawn").Pool(processes) as pool:
            out = pool.map(_oracle_one, work, chunksize=64)
    else:
        out = [_oracle_one(w) for w in work]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


MODELS = {"simplest": SIMPLEST, "compass": COMPASS, "rimless": RIMLESS}


@functools.lru_cache(maxsize=None)
def batched(name, integ, lanes=256):
    model = MODELS[name]
    return jax.jit(lambda xs, p: gc.stride_batch(model.system, xs, p, integrator=integ, lanes=lanes))


def compare(name, xs, st_ref, t_ref, integ=LEAN, lanes=256):
    """(number agreeing, indices that differ) of gaitcycle's outcomes against the oracle's."""
    s = batched(name, integ, lanes)(jnp.asarray(xs), params(MODELS[name]))
    st, t = np.asarray(s.status), np.asarray(s.time)
    strike = (st == 0) & (st_ref == 0)
    bad = (st != st_ref) | (strike & (np.abs(t - t_ref) > T_TOL))
    return int(np.sum(~bad)), np.flatnonzero(bad), st, t


# -- the lane: one answer from every path --------------------------------------------------


def test_lane_scipy_oracle_scuff_then_strike():
    rhs, phases, fall = oracles.simplest_phases(0.009)
    st, t, _ = oracles.dense_stride(rhs, LANE, phases, fall)
    assert st == 0 and abs(t - LANE_STRIKE) < 1e-9
    arming_only = oracles.dense_stride(rhs, LANE, phases[:1], fall)  # the scuff alone
    assert arming_only[0] == 0 and abs(arming_only[1] - LANE_SCUFF) < 1e-9


@pytest.mark.parametrize("integ", [LEAN, DIFFRAX], ids=["lean", "diffrax"])
def test_lane_single_and_vmap_strike_after_the_scuff(integ):
    p = params(SIMPLEST)
    s = gc.stride(SIMPLEST.system, jnp.asarray(LANE), p, integrator=integ)
    assert int(s.status) == gc.StrideStatus.STRIKE and abs(float(s.time) - LANE_STRIKE) < T_TOL
    _, _, _, (ts, _, valid) = flow_to_guard(SIMPLEST.system, jnp.asarray(LANE), p, integ, dense=3)
    assert bool(valid[1]) and abs(float(ts[0, -1]) - LANE_SCUFF) < T_TOL  # the arming phase ends at the scuff
    xs = jnp.asarray(np.stack([starts(SIMPLEST, 3)[0], LANE, starts(SIMPLEST, 3)[2]]))
    v = jax.vmap(lambda x: gc.stride(SIMPLEST.system, x, p, integrator=integ))(xs)
    assert int(v.status[1]) == 0 and abs(float(v.time[1]) - LANE_STRIKE) < T_TOL
    j = jax.jit(lambda x: gc.stride(SIMPLEST.system, x, p, integrator=integ))(jnp.asarray(LANE))
    assert abs(float(j.time) - LANE_STRIKE) < T_TOL


@pytest.mark.parametrize("lanes", [1, 2, 3, 7])
def test_lane_refilled_batch_any_lane_count_and_position(lanes):
    p = params(SIMPLEST)
    others = starts(SIMPLEST, 9, seed=3)
    for pos in (0, 4, 9):
        xs = jnp.asarray(np.insert(others, pos, LANE, axis=0))
        s = gc.stride_batch(SIMPLEST.system, xs, p, integrator=LEAN, lanes=lanes)
        assert int(s.status[pos]) == 0 and abs(float(s.time[pos]) - LANE_STRIKE) < T_TOL


def test_lane_jacobian_through_the_strike_matches_saltation_and_central_differences():
    """The event time's tangent stays exact on the lane: DP against the saltation formula and
    central differences (tolerances as in tests/test_stride.py)."""
    p = params(SIMPLEST)
    x = jnp.asarray(LANE)
    S = np.asarray(gc.saltation_jacobian(SIMPLEST.system, x, p, integrator=gc.Integrator(rtol=1e-12, atol=1e-14)))
    for integ in (LEAN, DIFFRAX):
        J = np.asarray(gc.stride_jacobian(SIMPLEST.system, x, p, integrator=integ)[1])
        np.testing.assert_allclose(J, S, atol=2e-6 * np.abs(S).max())
        f = jax.jit(lambda x: gc.stride(SIMPLEST.system, x, p, integrator=integ).x_plus)
        def cd(h):
            return np.column_stack([(np.asarray(f(x + h * e)) - np.asarray(f(x - h * e))) / (2 * h) for e in np.eye(4)])

        C = (4.0 * cd(5e-6) - cd(1e-5)) / 3.0  # Richardson: on this stride h = 1e-5 alone truncates at 1e-4
        np.testing.assert_allclose(J, C, atol=5e-5 * np.abs(J).max())


# -- the rule at a tangency, on a surface with a known extremum -------------------------------


def test_dip_inside_one_step_is_a_strike_and_a_touch_is_not():
    """A parabola h(t) = c − (t − 1)^2 watched UP from h(0) < 0: with c > 0 it crosses at 1 − √c
    (inside the first steps for both integrators, whose steps are long on this flow); with c
    < 0 it turns back short of zero: no strike (a tangency from the before side)."""
    flow = lambda x, p: jnp.stack([jnp.ones_like(x[0]), jnp.zeros_like(x[1])])  # noqa: E731  x = (t, c)
    surface = lambda x, p: x[1] - (x[0] - 1.0) ** 2  # noqa: E731
    system = gc.HybridSystem(flow, gc.Guard(surface, gc.UP), lambda x, p: x, None, ("t", "c"))
    for integ in (LeanDOP853(t_max=3.0), gc.Integrator(t_max=3.0)):
        for c in (1e-3, 1e-6):
            s = gc.stride(system, jnp.array([0.0, c]), {}, integrator=integ)
            assert int(s.status) == 0 and abs(float(s.time) - (1 - np.sqrt(c))) < 1e-9
        for c in (-1e-6, -1e-12):
            assert int(gc.stride(system, jnp.array([0.0, c]), {}, integrator=integ).status) == gc.StrideStatus.NO_STRIKE


# -- random starts against the oracle ---------------------------------------------------------

FAST_N = 240
# Worst cases of the 10^4-start runs (seed 2): starts whose outcome or strike time differed from
# the oracle before the grazing-aware events, on the lean path (a step that scuffed and struck
# read as the scuff, or a strike missed inside a step and the walker "fell" later) or on
# diffrax's Event path (the same, or its solver failing after the miss).
REGRESSION = {
    "simplest": [
        [0.1845856936380137, -0.19720497961472716, 0.3691713872760274, -0.013286357223811093],
        [0.1919547063652457, -0.205587530006974, 0.3839094127304914, -0.014965238203946272],
        [0.1820347243125259, -0.19315535366741718, 0.3640694486250518, -0.012660267923731535],
        [0.18588523937172063, -0.19891897014670912, 0.37177047874344127, -0.013589019696498672],
        [0.18872032247113008, -0.20141019199673307, 0.37744064494226015, -0.014177080089884856],
        [0.1845317001807646, -0.1971181430279901, 0.3690634003615292, -0.013272826861062391],
        [0.18477990396913385, -0.19726638784856962, 0.3695598079382677, -0.013318156996667694],
        [0.18359482905776292, -0.1951339750180729, 0.36718965811552584, -0.013007645313254596],
        [0.20099111015708043, -0.21535640809695927, 0.40198222031416087, -0.017166646772014644],
        [0.19414908256332994, -0.20750203576344217, 0.3882981651266599, -0.015447543403747668],
        [0.1890436057199869, -0.20195898425858985, 0.3780872114399738, -0.014263872561527847],
        [0.1996046364338793, -0.21361126342518713, 0.3992092728677586, -0.016796546360307685],
    ],
    "compass": [
        [0.20577506727285233, -0.30595696633732683, -1.2664550443808031, -0.7940955195468268],
        [0.08722860591794557, -0.18741050498242007, -1.1183283332383085, 0.6922372417814042],
        [0.08926865599533221, -0.18945055505980674, -0.7123227936288212, -1.5729728332156467],
        [0.15831620311713857, -0.25849810218161307, -1.38887943444771, 0.5657984640179023],
        [0.27281189861640887, -0.37299379768088337, -1.955426670995246, 0.7878081786615585],
        [0.28141619780148824, -0.38159809686596274, -1.896308517430635, 0.5487600027790136],
    ],
    "rimless": [],  # none: its guard and fall surfaces are crossed transversally
}


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("integ", [LEAN, DIFFRAX], ids=["lean", "diffrax"])
def test_random_starts_match_the_dense_oracle(name, integ):
    xs = starts(MODELS[name], FAST_N, seed=1)
    if REGRESSION[name]:
        xs = np.concatenate([xs, np.asarray(REGRESSION[name])])
    st_ref, t_ref = oracle(name, xs)
    agree, bad, st, t = compare(name, xs, st_ref, t_ref, integ)
    assert agree == len(xs), [(int(i), int(st[i]), int(st_ref[i]), float(t[i]), float(t_ref[i])) for i in bad[:10]]
    assert len(set(st_ref.tolist())) >= 2 or name == "rimless"  # the sample holds strikes and falls


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MODELS))
def test_ten_thousand_starts_match_the_dense_oracle(name):
    """10^4 starts: the lean refilled batch to the letter; the diffrax path (vmap) with the same
    outcomes, its strike times within 1e-7 or, at slow crossings, within its state error over
    the crossing speed (Dopri8 at rtol 1e-10 leaves ~2e-9 in the state: 1.5e-7 in time at |h'| = 0.013)."""
    model = MODELS[name]
    xs = starts(model, 10_000, seed=2)
    st_ref, t_ref = oracle(name, xs, processes=2)
    agree, bad, st, t = compare(name, xs, st_ref, t_ref, LEAN, lanes=1024)
    assert agree == len(xs), [(int(i), int(st[i]), int(st_ref[i]), float(t[i]), float(t_ref[i])) for i in bad[:10]]
    p = params(model)
    s = jax.jit(jax.vmap(lambda x: gc.stride(model.system, x, p, integrator=DIFFRAX)))(jnp.asarray(xs))
    st, t = np.asarray(s.status), np.asarray(s.time)
    assert np.array_equal(st, st_ref), np.flatnonzero(st != st_ref)[:10]
    guard = model.system.guard.surface
    speed = jax.vmap(lambda x: jax.jvp(lambda y: guard(y, p), (x,), (model.system.flow(x, p),))[1])(s.x_minus)
    tol = np.maximum(T_TOL, 2e-9 / np.abs(np.asarray(speed)))
    strike = st == 0
    assert np.all(np.abs(t - t_ref)[strike] <= tol[strike])
