"""The powered simplest walker (``models.powered``, Kuo 2002) against independent computation.

Oracles: the passive simplest walker (P = 0, κ = 0 is Garcia's model: the same gait); the
transition computed from vectors (push-off impulse along the trailing leg, then the
perpendicular projection onto the new stance leg, and the trailing foot's perpendicular
velocity kept); the energy balance of a periodic gait, with the pre-impact state taken from a
dense simulation (push-off work + gravity work = collision loss); Kuo's steady-walking rule
P = v tan α on level ground; the small-angle analysis (step time τ(κ) and θ0 = √(P tanh(τ/2)))
as P → 0; the gait quantities' sensitivities against central differences of ``find_gait``.
"""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle.maps.simulate import simulate
from gaitcycle.models import _powered as pw

M = gc.models.powered
Q = M.parts["gait_quantities"]


def _gait(P, kappa=0.0, slope=0.0, **kw):
    return gc.find_gait(M, params={"push_off": P, "hip_stiffness": kappa, "slope": slope}, **kw)


def _quantities(g):
    p = M.make_params(g.params)
    return {n: float(f(g.state, g.period, p)) for n, f in Q.items()}


def test_unpowered_is_the_simplest_walker():
    g = _gait(0.0, 0.0, 0.009)
    h = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    np.testing.assert_allclose(g.state, h.state, rtol=0, atol=1e-9)
    assert abs(g.period - h.period) < 1e-8
    np.testing.assert_allclose(np.sort_complex(g.multipliers), np.sort_complex(h.multipliers), atol=1e-7)


def _transition_from_vectors(theta, theta_dot, P):
    """(θ⁺, θ̇⁺, φ⁺, φ̇⁺) from impulses in world vectors, level frame (the slope only rotates it)."""
    e_s = np.array([-math.sin(theta), math.cos(theta)])  # stance leg, foot -> hip
    e_t = np.array([-math.cos(theta), -math.sin(theta)])  # d e_s / d theta
    v = theta_dot * e_t + P * e_s  # after the push-off along the trailing leg
    e_n = np.array([math.sin(theta), math.cos(theta)])  # new stance leg (phi = 2 theta), foot -> hip
    v_plus = v - (v @ e_n) * e_n  # plastic strike: the component along the new leg is lost
    th_p = -theta
    e_t_new = np.array([-math.cos(th_p), -math.sin(th_p)])
    td_p = v_plus @ e_t_new
    assert abs(v_plus @ e_n) < 1e-14 and abs(np.linalg.norm(v_plus) - abs(td_p)) < 1e-14
    # the new swing leg is the old stance leg (direction e_s from its foot to the hip); its foot keeps
    # zero velocity perpendicular to it: v_plus + psi_dot * d(-e_s)/d psi = 0 across the leg
    psi_dot = (v_plus @ e_t) / 1.0  # the world angle of that leg (as theta) moves so that the foot stays
    # with the new coordinates the swing-leg world angle is theta - phi, so phi_dot = theta_dot - psi_dot
    return np.array([th_p, td_p, -2 * theta, td_p - psi_dot])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reset_is_push_off_then_plastic_collision(seed):
    rng = np.random.default_rng(seed)
    for _ in range(5):
        theta, theta_dot, P = -rng.uniform(0.05, 0.6), -rng.uniform(0.05, 0.8), rng.uniform(0.0, 0.3)
        x = np.array([theta, theta_dot, 2 * theta, rng.normal()])
        p = M.make_params({"push_off": P, "hip_stiffness": rng.uniform(0, 3), "slope": rng.uniform(-0.1, 0.1)})
        np.testing.assert_allclose(np.asarray(pw.reset(x, p)), _transition_from_vectors(theta, theta_dot, P),
                                   rtol=0, atol=1e-14)
        # push-off work P^2/2 and collision loss from the same vectors
        xp = np.asarray(pw.reset(x, p))
        loss = 0.5 * (theta_dot**2 + P**2) - 0.5 * xp[1] ** 2
        assert loss >= -1e-15
        assert abs(float(Q["collision_work"](xp, 1.0, p)) - loss) < 1e-13


@pytest.mark.parametrize("P,kappa,slope", [(0.04, 0.0, 0.0), (0.1, 2.0, 0.0), (0.02, 0.5, 0.006), (0.15, 1.0, -0.002)])
def test_energy_balance_over_one_step(P, kappa, slope):
    """Push-off work + gravity work d sin γ = collision loss, with the pre-impact speed from a dense simulation."""
    g = _gait(P, kappa, slope)
    p = M.make_params(g.params)
    walk = simulate(M.system, g.state, p, 1)
    assert not walk.fell
    x_minus = walk.pre_impact[0]
    d = 2 * math.sin(g.state[0])
    W_P = 0.5 * P**2
    W_C = 0.5 * (x_minus[1] ** 2 + P**2) - 0.5 * g.state[1] ** 2
    tol = 1e-7 * max(W_P, 1e-3)
    assert abs(W_P + d * math.sin(slope) - W_C) < tol
    q = _quantities(g)
    assert abs(q["collision_work"] - W_C) < tol  # the reset inverted = the simulated strike
    assert abs(q["push_off_work"] - W_P) < 1e-15
    assert abs(q["step_length"] - d) < 1e-15 and abs(q["speed"] - d / g.period) < 1e-15
    if slope == 0.0:  # Kuo: steady level walking needs P = v tan α, v = |θ̇⁻|, α = θ*
        assert abs(abs(x_minus[1]) * math.tan(g.state[0]) - P) < 1e-7 * P
        assert abs(q["collision_work"] - q["push_off_work"]) < tol


def test_small_angle_step_time_roots():
    assert abs(pw.step_time_small_angle(0.0) - 3.812092) < 1e-6  # Garcia et al. 1998, Table 1 (long gait)
    for kappa in (0.0, 0.5, 3.0, 20.0):
        tau, w, c = pw.step_time_small_angle(kappa), math.sqrt(1 + kappa), 1 / (2 + kappa)
        F = (2 - c) * math.cos(w * tau) + c * math.sin(w * tau) / (w * math.tanh(tau / 2)) + 2 - c
        assert abs(F) < 1e-12 and math.pi / w < tau < 2 * math.pi / w


@pytest.mark.parametrize("kappa", [0.0, 1.0, 5.0])
def test_small_angle_limit(kappa):
    """As P -> 0 the gait tends to the linear analysis: T -> τ(κ), θ*/√(P tanh(τ/2)) -> 1, θ̇* -> −θ0 coth(τ/2),
    errors O(θ0²) = O(P). Tight tolerances: at θ0 ~ 0.01 the default ones' absolute floor (~1e-8) would show."""
    integ, newton = gc.Integrator(rtol=1e-12, atol=1e-14), gc.Newton(tol=1e-12)
    errs, g = [], None
    for P in (1.6e-3, 4e-4, 1e-4):
        g0 = _gait(P, kappa)  # the default tolerances, then refined
        g = gc.find_gait(M, g0.state, params={"push_off": P, "hip_stiffness": kappa}, integrator=integ, newton=newton)
        sa = pw.small_angle(P, kappa)
        errs.append((abs(g.period / sa["step_time"] - 1), abs(g.state[0] / sa["theta"] - 1),
                     abs(g.state[1] / sa["theta_dot"] - 1)))
    errs = np.array(errs)
    assert np.all(errs[-1] < 0.3 * 1e-4), errs
    # each quarter of P cuts the errors by about four (O(θ0²) = O(P)); allow 3.3 for the higher terms
    assert np.all(errs[:-1] / errs[1:] > 3.3), errs


def test_work_per_step_scales_as_step_length_to_the_fourth():
    """At small angles and fixed κ, W = P²/2 ≈ ½ θ0⁴ coth²(τ/2) = d⁴ coth²(τ/2)/32."""
    for P in (1e-3, 4e-3):
        g = _gait(P, 0.0)
        q = _quantities(g)
        tau = pw.step_time_small_angle(0.0)
        pred = q["step_length"] ** 4 / (32 * math.tanh(tau / 2) ** 2)
        assert abs(q["push_off_work"] / pred - 1) < 12 * P  # O(θ0²) = O(P)


def test_quantity_sensitivities_against_central_differences():
    g = _gait(0.05, 1.0)
    s = gc.sensitivity(g, wrt=("push_off", "hip_stiffness"), functions=Q)
    # the differenced gaits at rtol 1e-13: at the default 1e-10 the integration error over
    # 2h = 2e-5 is ~1e-5 in the quotient, the size of the bound (measured: speed by push_off
    # 1.6192091 at the default, 1.6192409 tight, against 1.6192409 from the sensitivity)
    tight = gc.Integrator(rtol=1e-13, atol=1e-15)
    for j, (name, h) in enumerate((("push_off", 1e-5), ("hip_stiffness", 1e-4))):
        vals = []
        for sgn in (1, -1):
            pp = {**g.params, name: g.params[name] + sgn * h}
            vals.append(_quantities(gc.find_gait(M, g.state, params=pp, integrator=tight)))
        for q in ("speed", "step_length", "work_per_distance", "collision_work"):
            fd = (vals[0][q] - vals[1][q]) / (2 * h)
            assert abs(float(s.functions[q][j]) - fd) < 1e-5 * (1 + abs(fd)), (q, name, s.functions[q][j], fd)


def _cli(*args):
    from gaitcycle.cli.main import app

    return CliRunner().invoke(app, list(args))


def test_cli_cycle_prints_the_gait_quantities():
    r = _cli("cycle", "powered", "--set", "push_off=0.06", "--set", "hip_stiffness=2", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    q = out["quantities"]
    assert set(q) == set(Q)
    assert abs(q["push_off_work"] - 0.5 * 0.06**2) < 1e-15
    assert abs(q["collision_work"] - q["push_off_work"]) < 1e-8  # level ground: the energy balance
    assert abs(q["step_length"] - 2 * math.sin(out["state"][0])) < 1e-15
    plain = json.loads(_cli("cycle", "simplest", "--json").stdout)
    assert "quantities" not in plain  # a model that declares none
    bad = _cli("cycle", "powered", "--set", "hip_stiffness=-1", "--json")
    assert bad.exit_code == 2 and "hip_stiffness" in bad.output


def test_design_optimum_at_speed_is_on_the_spring_bound_and_matches_identify():
    """docs/design.md: the work per distance at speed 0.3 over (P, κ) ∈ [0.01, 0.2] × [0, 10], by a
    penalty raised in steps; checked against gc.identify solving v = 0.3 exactly at κ = 10 and κ = 9."""
    v_star, vary = 0.3, {"push_off": (0.01, 0.2), "hip_stiffness": (0.0, 10.0)}
    start = {"push_off": 0.1, "hip_stiffness": 1.0, "slope": 0.0}
    for w in (10.0, 1e2, 1e3, 1e4):
        f = lambda x, T, p, w=w: Q["work_per_distance"](x, T, p) + w * (Q["speed"](x, T, p) - v_star) ** 2  # noqa: E731
        r = gc.optimize(M, f, vary, params=start)
        assert r.success, r.message
        start = {**start, **r.optimum}
    assert r.optimum["hip_stiffness"] == 10.0 and r.gradient["hip_stiffness"] < 0  # on the bound, pointing out
    line = {}
    for kappa in (9.0, 10.0):
        fit = gc.identify(M, {"speed": v_star}, ["push_off"], params={**start, "hip_stiffness": kappa}, functions=Q)
        assert fit.success and abs(fit.values["speed"] - v_star) < 1e-9
        g, p = fit.gait, M.make_params(fit.gait.params)
        line[kappa] = (fit.fitted["push_off"], float(Q["work_per_distance"](g.state, g.period, p)))
    p_opt = M.make_params(r.gait.params)
    w_opt = float(Q["work_per_distance"](r.gait.state, r.gait.period, p_opt))
    assert abs(r.optimum["push_off"] - line[10.0][0]) < 1e-5
    assert abs(w_opt - line[10.0][1]) < 1e-6  # the penalty's slack in the speed (~2e-6) moves W/d by ~1e-7
    assert line[9.0][1] > line[10.0][1] + 1e-5  # along v = v*, W/d still falls towards the bound


def test_reset_lands_on_the_simplest_walkers_section():
    """lift(chart(Δ(x))) = Δ(x) on the guard, with the push-off: the section (and lift) of ``simplest`` hold."""
    for params in ({"push_off": 0.1, "hip_stiffness": 2.0}, {"push_off": 0.3, "slope": 0.05}):
        assert M.check_section(params).ok
