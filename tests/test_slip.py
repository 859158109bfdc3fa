"""The SLIP runner: energy, the apex map against an independent scipy oracle, guards, falls, transforms.

The oracle integrates the stance in Cartesian coordinates (the model uses polar ones about
the foot) with scipy's DOP853 at rtol = atol = 1e-12, with scipy's own events, and writes
the flights in closed form; it shares no code with the model.
"""

import importlib
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import gaitcycle as gc

S = importlib.import_module("gaitcycle.models._slip")
model = S.model
RTOL = 1e-10  # the default integrator's rtol (gc.Integrator())


def deg(a):
    return math.radians(a)


def params(**kw):
    return model.make_params(kw)


# --------------------------------------------------------------------------- the independent oracle

def oracle_apex_map(y0, alpha, m=80.0, l0=1.0, k=20000.0, g=9.81, h0=1.0, v0=5.0):
    """(next apex height, (descent, stance, ascent) times), or None where the runner falls."""
    e = g * h0 + 0.5 * v0**2  # E / m
    if 2.0 * (e - g * y0) <= 0.0:
        return None
    vx = math.sqrt(2.0 * (e - g * y0))
    y_td = l0 * math.sin(alpha)
    if y0 <= y_td:
        return None  # never touches down
    t1 = math.sqrt(2.0 * (y0 - y_td) / g)
    xf = vx * t1 + l0 * math.cos(alpha)

    def rhs(t, s):
        x, y, u, v = s
        dx, r = x - xf, math.hypot(x - xf, y)
        f = k * (l0 - r) / (m * r)
        return [u, v, f * dx, f * y - g]

    def takeoff(t, s):
        return math.hypot(s[0] - xf, s[1]) - l0

    takeoff.terminal, takeoff.direction = True, 1

    def ground(t, s):
        return s[1]

    ground.terminal, ground.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 5.0), [vx * t1, y_td, vx, -g * t1], method="DOP853", rtol=1e-12, atol=1e-12,
                    events=[takeoff, ground], first_step=1e-6)
    if len(sol.t_events[0]) == 0:
        return None
    x, y, u, v = sol.y_events[0][0]
    if v <= 0.0 or u <= 0.0:
        return None  # takes off moving down (no apex) or backwards
    return y + v**2 / (2.0 * g), (t1, float(sol.t_events[0][0]), v / g)


def oracle_fixed_point(alpha, lo=None, hi=1.2):
    lo = math.sin(alpha) + 1e-6 if lo is None else lo
    ys = np.linspace(lo, hi, 40)
    f = [oracle_apex_map(y, alpha) for y in ys]
    for i in range(len(ys) - 1):
        if f[i] is not None and f[i + 1] is not None and (f[i][0] - ys[i]) * (f[i + 1][0] - ys[i + 1]) < 0:
            return brentq(lambda y: oracle_apex_map(y, alpha)[0] - y, ys[i], ys[i + 1], xtol=1e-14)
    raise AssertionError("no fixed point")


# --------------------------------------------------------------------------- the model, domain by domain

def one_domain(d):
    return gc.HybridSystem(flow=d.flow, guard=d.guard, reset=d.jump, fall=d.fall, state_names=d.state_names)


DOMAINS = [one_domain(d) for d in S.system.domains]


def run_stride(z, p):
    """The stride domain by domain: [(status, time, x_start, x_minus, x_plus)], stopping at a fall."""
    x, out = model.section.lift(jnp.atleast_1d(jnp.asarray(z, dtype=float)), p), []
    for s in DOMAINS:
        st = gc.stride(s, x, p)
        out.append((int(st.status), float(st.time), np.asarray(x), np.asarray(st.x_minus), np.asarray(st.x_plus)))
        if int(st.status) != 0:
            break
        x = st.x_plus
    return out


def apex_map(z, p):
    """Traceable apex map: the next apex height (NaN-free only where all three domains succeed)."""
    x = model.section.lift(z, p)
    for s in DOMAINS:
        x = gc.stride(s, x, p).x_plus
    return model.section.chart(x, p)


# --------------------------------------------------------------------------- tests

def test_section_round_trip_and_energy_level():
    p = params()
    for y in (0.93, 1.0, 1.5):
        x = model.section.lift(jnp.array([y]), p)
        assert float(model.section.chart(x, p)[0]) == y
        assert float(S.flight_energy(x, p)) == pytest.approx(9.81 * 1.0 + 12.5, rel=1e-15)


@pytest.mark.parametrize("alpha_deg, y0", [(68.0, 0.94), (67.0, 1.0), (66.5, 1.1), (69.0, 0.96), (60.0, 1.0)])
def test_energy_conserved_over_whole_strides(alpha_deg, y0):
    p = params(alpha0=deg(alpha_deg))
    out = run_stride(y0, p)
    assert [o[0] for o in out] == [0, 0, 0]
    e0 = 9.81 * 1.0 + 12.5
    for j, (_, _, x_start, x_minus, x_plus) in enumerate(out):
        energy = S.ENERGY[j]
        nxt = S.ENERGY[(j + 1) % 3]
        for v in (energy(x_start, p), energy(x_minus, p), nxt(x_plus, p)):  # in the flow and through each reset
            assert abs(float(v) - e0) <= 20 * RTOL * e0
    # the apex reset only relabels: the pre-apex state already has y_dot = 0 and the level's speed
    x_minus = out[2][3]
    assert abs(x_minus[3]) <= 1e-9
    assert abs(x_minus[2] - float(S.apex_speed(x_minus[1], p))) <= 20 * RTOL * 5.0


@pytest.mark.parametrize("alpha_deg", [66.5, 68.0, 69.5])
@pytest.mark.parametrize("y0", [0.95, 1.0, 1.08])
def test_apex_map_against_scipy(alpha_deg, y0):
    p = params(alpha0=deg(alpha_deg))
    out = run_stride(y0, p)
    ref = oracle_apex_map(y0, deg(alpha_deg))
    assert ref is not None and [o[0] for o in out] == [0, 0, 0]
    y1 = out[2][4][1]
    assert abs(y1 - ref[0]) <= 100 * RTOL * (1.0 + ref[0])
    for (_, t, *_), t_ref in zip(out, ref[1]):  # time in each domain
        assert abs(t - t_ref) <= 100 * RTOL * (1.0 + t_ref)


def test_apex_map_other_parameters_against_scipy():
    kw = dict(m=70.0, l0=0.9, k=15000.0, g=9.81, h0=0.95, v0=4.0)
    p = params(mass=70.0, leg_length=0.9, stiffness=15000.0, h0=0.95, v0=4.0, alpha0=deg(66.0))
    y0 = 0.9
    ref = oracle_apex_map(y0, deg(66.0), **kw)
    assert ref is not None
    out = run_stride(y0, p)
    assert abs(out[2][4][1] - ref[0]) <= 100 * RTOL * (1.0 + ref[0])


def test_slope_of_the_apex_map_against_scipy_differences():
    p = params()
    ys = oracle_fixed_point(deg(68.0))
    h = 1e-5
    slope_ref = (oracle_apex_map(ys + h, deg(68.0))[0] - oracle_apex_map(ys - h, deg(68.0))[0]) / (2 * h)
    slope = float(jax.jacfwd(lambda z: apex_map(z, p))(jnp.array([ys]))[0, 0])
    assert abs(slope - slope_ref) <= 1e-6  # central-difference error ~ h² P''' and 1e-12 / h
    assert abs(ys - S.APEX_GUESS) < 1e-3  # the catalogued guess is the oracle's fixed point, rounded


def test_touchdown_is_not_taken_at_t0():
    p = params()
    y_td = float(jnp.sin(p["alpha0"]))
    # on the touchdown height moving up: rises first, touches down on the way back after 2 v / g
    x = jnp.array([0.0, y_td, 5.0, 1.0])
    st = gc.stride(DOMAINS[0], x, p)
    assert int(st.status) == 0
    assert abs(float(st.time) - 2.0 / 9.81) <= 100 * RTOL
    # from an apex below the touchdown height the foot is already under ground: no touchdown, a fall
    st = gc.stride(DOMAINS[0], jnp.array([0.0, y_td - 0.01, 5.0, 0.0]), p)
    assert int(st.status) == int(gc.StrideStatus.FELL)


def test_takeoff_only_after_compression():
    p = params()
    out = run_stride(0.94, p)
    _, t_stance, s0, s_minus, _ = out[1]
    assert s0[0] == pytest.approx(1.0, abs=1e-15) and s0[2] < 0  # starts at rest length, compressing
    assert t_stance > 0.1  # not at t = 0: the whole stance
    assert abs(s_minus[0] - 1.0) <= 1e-9 and s_minus[2] > 0  # leaves at rest length, extending
    # a stance started at rest length while extending has not compressed: it is not a take-off at t = 0; the
    # stretched spring pulls the mass back, the leg compresses, and it takes off at rest length later
    st = gc.stride(DOMAINS[1], jnp.array([1.0, deg(80.0), 0.3, 3.0, 0.0]), p)
    assert int(st.status) == 0
    assert float(st.time) > 0.2
    assert abs(float(st.x_minus[0]) - 1.0) <= 1e-9 and float(st.x_minus[2]) > 0


@pytest.mark.parametrize("alpha_deg, y0, why", [
    (40.0, 1.0, "too flat: the leg turns back"),
    (30.0, 1.0, "too flat"),
    (80.0, 1.0, "too steep: takes off moving down, no apex"),
    (68.0, 0.9, "apex below the touchdown height"),
    (68.0, 2.3, "above the energy's ceiling: no forward speed"),
])
def test_falls(alpha_deg, y0, why):
    p = params(alpha0=deg(alpha_deg))
    out = run_stride(y0, p)
    assert out[-1][0] == int(gc.StrideStatus.FELL), why
    assert oracle_apex_map(y0, deg(alpha_deg)) is None  # the oracle has no apex either


def test_jit_vmap_jacfwd_agree():
    p = params()
    ys = jnp.array([[0.94], [1.0], [1.05]])
    one = np.array([np.asarray(apex_map(y, p)) for y in ys])
    batched = np.asarray(jax.jit(jax.vmap(lambda y: apex_map(y, p)))(ys))
    np.testing.assert_allclose(batched, one, rtol=0, atol=1e-12)
    jac = float(jax.jit(jax.jacfwd(lambda y: apex_map(y, p)))(ys[1])[0, 0])
    h = 1e-6
    fd = float((apex_map(ys[1] + h, p) - apex_map(ys[1] - h, p))[0]) / (2 * h)
    assert abs(jac - fd) <= 1e-5
    # the derivative in a parameter, the angle of attack, against the oracle
    d_alpha = float(jax.jacfwd(lambda a: apex_map(ys[1], p.replace(alpha0=a))[0])(p["alpha0"]))
    ha = 1e-6
    fd_a = (oracle_apex_map(1.0, float(p["alpha0"]) + ha)[0] - oracle_apex_map(1.0, float(p["alpha0"]) - ha)[0]) / (2 * ha)
    assert abs(d_alpha - fd_a) <= 1e-4 * (1 + abs(fd_a))


def test_full_state_jacobian_has_rank_one():
    """The stride on the full state has eigenvalues (slope, 0, 0, 0): the apex reset places the state on
    the energy level with x = 0, y_dot = 0, so the trivial multipliers are exact zeros."""
    p = params()
    ys = oracle_fixed_point(deg(68.0))  # at a fixed point: elsewhere the rank-one matrix's eigenvalue mixes in v'(P(y))
    x0 = model.section.lift(jnp.array([ys]), p)

    def full(x):
        for s in DOMAINS:
            x = gc.stride(s, x, p).x_plus
        return x

    ev = np.linalg.eigvals(np.asarray(jax.jacfwd(full)(x0)))
    ev = ev[np.argsort(-np.abs(ev))]
    slope = float(jax.jacfwd(lambda z: apex_map(z, p))(jnp.array([ys]))[0, 0])
    assert abs(ev[0] - slope) <= 1e-7
    assert np.all(np.abs(ev[1:]) <= 1e-9)


def test_geometry_same_keys_in_every_domain():
    p = params()
    out = run_stride(0.94, p)
    keys = None
    for j, (_, _, x_start, x_minus, _) in enumerate(out):
        for x in (x_start, x_minus):
            geo = model.geometry(jnp.asarray(x), p, j)
            keys = keys or {k: v.shape for k, v in geo.items()}
            assert {k: v.shape for k, v in geo.items()} == keys
            assert float(jnp.linalg.norm(geo["leg"][1] - geo["leg"][0])) <= 1.0 + 1e-12  # the leg, foot to mass
    # at touchdown the flight drawing and the stance drawing put the foot at the same place on the ground
    g_flight = model.geometry(jnp.asarray(out[0][3]), p, 0)
    g_stance = model.geometry(jnp.asarray(out[1][2]), p, 1)
    np.testing.assert_allclose(np.asarray(g_flight["swing_foot"]), np.asarray(g_stance["swing_foot"]), atol=1e-9)
    np.testing.assert_allclose(np.asarray(g_stance["swing_foot"])[0, 1], 0.0, atol=1e-9)


# --------------------------------------------------------------------------- the model through the multi-domain engine

def test_multi_domain_stride_equals_the_domains_in_turn_and_the_oracle():
    p = params(alpha0=deg(67.0))
    for y0 in (0.96, 1.05):
        st = gc.stride(model.system, model.section.lift(jnp.array([y0]), p), p)
        assert int(st.status) == 0
        chain = run_stride(y0, p)
        np.testing.assert_allclose(np.asarray(st.x_plus), chain[2][4], rtol=0, atol=1e-13)
        ref = oracle_apex_map(y0, deg(67.0))
        assert abs(float(st.x_plus[1]) - ref[0]) <= 100 * RTOL * (1.0 + ref[0])
        np.testing.assert_allclose(np.asarray(st.domain_times), ref[1], rtol=0, atol=100 * RTOL)
        assert float(st.time) == pytest.approx(sum(ref[1]), abs=300 * RTOL)


def test_batch_and_jacobians_through_the_engine():
    p = params()
    ys = jnp.array([0.93, 0.94, 1.0, 1.2, 0.9])  # the last one falls (below the touchdown height)
    xs = jax.vmap(lambda y: model.section.lift(y[None], p))(ys)
    batch = gc.stride_batch(model.system, xs, p)
    for i in range(len(ys)):
        one = gc.stride(model.system, xs[i], p)
        assert int(batch.status[i]) == int(one.status)
        if int(one.status) == 0:
            np.testing.assert_allclose(np.asarray(batch.x_plus[i]), np.asarray(one.x_plus), rtol=0, atol=1e-12)
    assert int(batch.status[-1]) == int(gc.StrideStatus.FELL)
    x0 = xs[2]
    J = np.asarray(gc.stride_jacobian(model.system, x0, p)[1])
    Js = np.asarray(gc.saltation_jacobian(model.system, x0, p))
    np.testing.assert_allclose(J, Js, rtol=0, atol=1e-7)


def test_gait_and_multiplier_against_the_oracle():
    g = gc.find_gait(model, gait="period1")
    ys = oracle_fixed_point(deg(68.0))
    h = 1e-5
    slope_ref = (oracle_apex_map(ys + h, deg(68.0))[0] - oracle_apex_map(ys - h, deg(68.0))[0]) / (2 * h)
    assert abs(float(g.state[1]) - ys) <= 100 * RTOL
    assert float(g.state[0]) == 0.0 and float(g.state[3]) == 0.0
    assert abs(float(np.real(g.multipliers[0])) - slope_ref) <= 1e-6
    assert np.all(np.abs(np.asarray(g.trivial_multipliers)) <= 1e-9)  # x, y_dot and energy: exact zeros
    assert g.stable
    times = oracle_apex_map(ys, deg(68.0))[1]
    np.testing.assert_allclose(np.asarray(g.domain_times).ravel(), times, rtol=0, atol=100 * RTOL)
    assert float(g.period) == pytest.approx(sum(times), abs=300 * RTOL)


def test_section_identities_on_the_apex_guard():
    """What ``Model.check_section`` checks, for the domain that ends at the section (the last one):
    chart(lift(z)) = z, and lift(chart(Δ2(x))) = Δ2(x) for random x on the apex guard y_dot = 0, off the
    energy level too (Δ2 puts them on it)."""
    p = params()
    rng = np.random.default_rng(0)
    last = model.system.domains[-1]
    for _ in range(16):
        y = 0.94 + 0.05 * rng.standard_normal()
        assert float(model.section.chart(model.section.lift(jnp.array([y]), p), p)[0]) == y
        x = jnp.array([rng.normal(1.0, 0.3), y, rng.normal(5.0, 0.3), 0.0])
        assert float(last.guard.surface(x, p)) == 0.0
        xp = last.jump(x, p)
        np.testing.assert_allclose(np.asarray(model.section.lift(model.section.chart(xp, p), p)), np.asarray(xp),
                                   rtol=0, atol=1e-15)


def test_simulate_labels_domains_and_events():
    p = params()
    g = gc.find_gait(model, gait="period1")
    walk = gc.simulate(model.system, np.asarray(g.state), p, 3)
    assert not walk.fell
    assert [e[3] for e in walk.events] == ["touchdown", "take-off", "apex"] * 3
    assert set(np.unique(walk.domain)) == {0, 1, 2}
    t, xs, _ = walk.in_domain(1)
    assert xs.shape[1] == 5
    e = np.array([float(S.stance_energy(jnp.asarray(x), p)) for x in xs])
    assert np.max(np.abs(e - (9.81 + 12.5))) <= 20 * RTOL * 22.31


def test_a_runner_that_reverses_falls_and_is_not_run_backwards():
    """alpha0 = 65 deg has no gait: the apex climbs stride by stride until the forward speed is nearly gone;
    the oracle's stride 7 takes off backwards. The model must report FELL there (in stance: the leg turns
    back at once, theta_dot < 0 at touchdown), not carry on with x_dot < 0."""
    p = params(alpha0=deg(65.0))
    y, oracle_fell_at = 0.96, None
    for i in range(12):
        nxt = oracle_apex_map(y, deg(65.0))
        if nxt is None:
            oracle_fell_at = i
            break
        y = nxt[0]
    walk = gc.simulate(model.system, np.asarray(model.section.lift(jnp.array([0.96]), p)), p, 12)
    assert walk.fell and walk.fell_at == oracle_fell_at == 7
    assert int(walk.fall_status) == int(gc.StrideStatus.FELL)
    # one descent state with |y_dot| >= x_dot tan(alpha0): theta_dot <= 0 at touchdown, a fall at once
    st = gc.stride(model.system, jnp.array([0.0, 2.0, 1.0, 0.0]), params())
    assert int(st.status) == int(gc.StrideStatus.FELL)


@pytest.mark.slow
def test_stable_band_ends_located_by_continuation_against_the_oracle():
    """Continuation in alpha0 locates the fold (multiplier 1) and the period doubling (multiplier -1) that end
    the self-stable band; the oracle finds the same ends by root-finding on its own apex map. Slow
    because it is the only continuation (and bifurcation detection) run on the SLIP model."""
    from scipy.optimize import minimize_scalar

    from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, continuation

    def slope_at_fixed_point(a):
        al = deg(a)
        y = brentq(lambda y: oracle_apex_map(y, al)[0] - y, math.sin(al) + 1e-6, 1.0, xtol=1e-14)
        h = 1e-5
        return (oracle_apex_map(y + h, al)[0] - oracle_apex_map(y - h, al)[0]) / (2 * h)

    pd_ref = brentq(lambda a: slope_at_fixed_point(a) + 1.0, 68.5, 69.2, xtol=1e-9)

    def lowest_gap(a):  # min over y of P(y) - y: zero at the fold, where the two fixed points meet
        r = minimize_scalar(lambda y: oracle_apex_map(y, deg(a))[0] - y, bounds=(0.95, 1.3), method="bounded",
                            options={"xatol": 1e-10})
        return r.fun

    fold_ref = brentq(lowest_gap, 66.0, 66.5, xtol=1e-9)
    prob = GaitProblem(model, "alpha0", params={"alpha0": deg(68.0)})
    found = {}
    for sign in (+1, -1):
        opts = ContinuationOptions(p_min=deg(65.0), p_max=deg(70.0), ds=sign * 2e-3, ds_max=5e-3, max_points=200)
        for s in continuation(prob, PseudoArclength(), opts).special_points:
            found.setdefault(s.kind, s)
    pd, fold = found["period-doubling"], found["fold"]
    assert abs(math.degrees(pd.param) - pd_ref) <= 1e-5  # the oracle's finite-difference slope limits this
    assert abs(math.degrees(fold.param) - fold_ref) <= 1e-5
    assert abs(float(np.real(pd.multipliers[0])) + 1.0) <= 1e-6
    assert abs(float(np.real(fold.multipliers[0])) - 1.0) <= 1e-4  # located on lambda; mu - 1 ~ sqrt(lambda error)


def test_check_section_passes():
    report = model.check_section()
    assert report.ok and report.guard_samples == report.samples
    assert report.chart_lift_error <= 1e-15 and report.reset_lift_error <= 1e-15
