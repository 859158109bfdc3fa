"""Computer-assisted proofs (``gc.prove``): the proved boxes hold the gaits computed independently,
and the tests that must refuse do refuse.

The oracles are independent of the proof's code path: the float gait from ``find_gait`` at tight
tolerance (diffrax), and a 30-digit solution of the simplest walker's equations (1.1)–(1.2)
written out here in mpmath (its own Taylor integrator ``mpmath.odefun``), not traced from the model.
"""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest

import gaitcycle as gc
from gaitcycle.hybrid.system import HybridSystem
from gaitcycle.verify import WIDTH_BOUND
from gaitcycle.verify.balls import ball_model
from gaitcycle.verify.krawczyk import existence
from gaitcycle.verify.stability import proves_stable, proves_unstable

SLOPE = 0.009
STEP_TIME_WIDTH = 1e-6   # bound on the step-time enclosure's width at the smallest box (measured ~7.5e-8)
DISC_RADIUS = 1e-3       # bound on the multiplier discs' radii (measured ~3e-4 long, ~1e-4 short)


@pytest.fixture(scope="module")
def proofs():
    m = gc.models.simplest
    return {g: gc.prove(m, params={"slope": SLOPE}, gait=g) for g in ("long", "short")}


@pytest.fixture(scope="module")
def tight_gaits():
    integ = gc.Integrator(rtol=1e-13, atol=1e-15)
    return {g: gc.find_gait(gc.models.simplest, params={"slope": SLOPE}, gait=g, integrator=integ)
            for g in ("long", "short")}


def inside(x, mid, rad):
    return np.all(np.abs(np.asarray(x, float) - np.asarray(mid)) <= np.asarray(rad))


def test_verdicts(proofs):
    assert proofs["long"].verdict == "proved-stable", proofs["long"].reason
    assert proofs["short"].verdict == "proved-unstable", proofs["short"].reason


def test_float_gait_in_box_and_step_time(proofs, tight_gaits):
    for name in ("long", "short"):
        r, g = proofs[name], tight_gaits[name]
        assert inside(g.state, r.box_midpoint, r.box_radius), (name, g.state, r.box_midpoint, r.box_radius)
        lo, hi = r.step_time
        assert lo <= float(g.step_times[0]) <= hi
        # the float multipliers lie in the discs
        for lam in g.multipliers:
            assert any(abs(lam - complex(*d.center)) <= d.radius for d in r.multipliers), (name, lam)


def test_widths_reported_and_bounded(proofs):
    for r in proofs.values():
        assert len(r.box_radius) == 4 and max(r.section_radius) <= WIDTH_BOUND
        assert max(r.box_radius) < 1e-8
        assert 0 < r.step_time[1] - r.step_time[0] < STEP_TIME_WIDTH
        assert all(0 < d.radius < DISC_RADIUS for d in r.multipliers)
        assert r.order == 20 and r.steps > 0 and r.seconds > 0


def test_published_multiplier_outside_the_discs(proofs):
    """Garcia et al.'s code comments give −0.19121 ± 0.55633i for the long gait at γ = 0.009; careful
    computation gives −0.19010 ± 0.55760i (DESIGN.md, known traps). The proof separates them."""
    discs = proofs["long"].multipliers
    for lam in (complex(-0.19121, 0.55633), complex(-0.19121, -0.55633)):
        assert all(abs(lam - complex(*d.center)) > d.radius for d in discs)
    for lam in (complex(-0.19010, 0.55760), complex(-0.19010, -0.55760)):
        assert any(abs(lam - complex(*d.center)) <= d.radius + 1e-5 for d in discs)  # 5 digits printed


def test_stability_refusals(proofs):
    assert not proves_stable(list(proofs["short"].multipliers))
    assert not proves_unstable(list(proofs["long"].multipliers))
    assert proves_stable(list(proofs["long"].multipliers)) and proves_unstable(list(proofs["short"].multipliers))


def test_shifted_box_refused(proofs):
    m = gc.models.simplest
    bm = ball_model(m, m.make_params({"slope": SLOPE}))
    r = proofs["long"]
    rho = r.section_radius[0]
    z = np.asarray(r.section_midpoint)
    assert existence(bm, z, rho).proved  # the proved box again
    for shift in ([10 * rho, 0.0], [0.0, -10 * rho], [10 * rho, 10 * rho]):
        ex = existence(bm, z + np.asarray(shift), rho)
        assert not ex.proved, shift


def test_box_with_two_fixed_points_refused(proofs):
    m = gc.models.simplest
    bm = ball_model(m, m.make_params({"slope": SLOPE}))
    a, b = np.asarray(proofs["long"].section_midpoint), np.asarray(proofs["short"].section_midpoint)
    centre, rho = 0.5 * (a + b), 1.5 * float(np.max(np.abs(a - b)))
    assert np.all(np.abs(a - centre) < rho) and np.all(np.abs(b - centre) < rho)  # both gaits in the box
    ex = existence(bm, centre, rho)
    assert not ex.proved and ex.reason


def _flow_with_branch(x, p):
    theta_dd = jnp.where(x[0] > p["slope"], jnp.sin(x[0] - p["slope"]), jnp.sin(x[0] - p["slope"]))
    return jnp.stack([x[1], theta_dd, x[3],
                      theta_dd + x[1] ** 2 * jnp.sin(x[2]) - jnp.cos(x[0] - p["slope"]) * jnp.sin(x[2])])


def test_not_evaluable_model_is_not_proved():
    """The same walker with a branch (jnp.where) on the state in its flow (the same field on both
    sides): it cannot be read exactly into SymPy, so the proof declines with the reason."""
    m = gc.models.simplest
    s = m.system
    system = HybridSystem(flow=_flow_with_branch, guard=s.guard, reset=s.reset, fall=s.fall, state_names=s.state_names)
    branched = dataclasses.replace(m, system=system)
    r = gc.prove(branched, params={"slope": SLOPE}, gait="long")
    assert r.verdict == "not-proved"
    assert "cannot be evaluated on balls" in r.reason and "branch" in r.reason
    assert not r.box_midpoint and not r.multipliers


def test_bad_arguments():
    with pytest.raises(gc.UsageError):
        gc.prove(gc.models.simplest, params={"slope": SLOPE}, order=2)
    with pytest.raises(gc.UsageError):
        gc.prove(gc.models.simplest, params={"slope": SLOPE}, radii=(-1.0,))


def test_cli_json_keys_and_exit_code():
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    res = CliRunner().invoke(app, ["prove", "simplest", "--set", "slope=0.009", "--gait", "short", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    for key in ("verdict", "reason", "box", "step_time", "multipliers", "seconds"):
        assert key in out
    assert out["verdict"] == "proved-unstable"
    assert set(out["box"]) >= {"midpoint", "radius"} and len(out["box"]["midpoint"]) == 4
    assert set(out["step_time"]) == {"lo", "hi"} and out["step_time"]["lo"] < out["step_time"]["hi"]
    assert all(set(d) == {"center", "radius"} and len(d["center"]) == 2 for d in out["multipliers"])
    bad = CliRunner().invoke(app, ["prove", "simplest", "--gait", "nosuch", "--json"])
    assert bad.exit_code == 2
    refused = CliRunner().invoke(app, ["prove", "kneed", "--json"])  # multi-domain: refused at once
    assert refused.exit_code == 1
    out = json.loads(refused.stdout)
    assert out["verdict"] == "not-proved" and "one-domain" in out["reason"] and out["step_time"] is None


@pytest.mark.slow
def test_high_precision_solution_in_box(proofs, tight_gaits):
    """Slow (~30 s): a 30-digit fixed point from mpmath's own Taylor integrator (odefun) and
    root finder, with the equations (1.1)–(1.2) written out here; each stride costs seconds at
    30 digits, which no fast case can replace."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 30
    g_ = mp.mpf(SLOPE)  # the float64 slope, exactly

    def F(t, x):
        th, thd, ph, phd = x
        thdd = mp.sin(th - g_)
        return [thd, thdd, phd, thdd + thd**2 * mp.sin(ph) - mp.cos(th - g_) * mp.sin(ph)]

    def P(z, T_guess):
        th, thd = z
        sol = mp.odefun(F, 0, [th, thd, 2 * th, (1 - mp.cos(2 * th)) * thd])
        T = mp.findroot(lambda t: sol(t)[2] - 2 * sol(t)[0], mp.mpf(T_guess))
        x = sol(T)
        return mp.matrix([-x[0], mp.cos(2 * x[0]) * x[1]]), T

    r, g = proofs["long"], tight_gaits["long"]
    J = np.asarray(g.jacobian, float)
    J = J[:2, :2] if J.shape[0] > 2 else J  # the section Jacobian (θ, θ̇)
    C = mp.matrix(np.linalg.inv(J - np.eye(2)).tolist())
    z = mp.matrix([mp.mpf(float(v)) for v in g.section_state])
    for _ in range(3):  # chord Newton: converges to a zero of the mpmath map whatever C is near
        Pz, T = P(z, float(g.step_times[0]))
        z = z - C * (Pz - z)
    Pz, T = P(z, float(g.step_times[0]))
    assert mp.norm(Pz - z) < mp.mpf(10) ** -20
    for i in range(2):
        assert abs(z[i] - r.section_midpoint[i]) <= r.section_radius[i]
    assert r.step_time[0] <= T <= r.step_time[1]


def test_compass_balls_match_jax():
    """The compass's ball programs (flow from the symbolic derivation of its energies; the plastic
    impact solved by Arb, with its derivative) contain the JAX model's values and Jacobian."""
    import jax

    m = gc.models.compass
    p = m.make_params({"slope": np.deg2rad(2.87)})
    bm = ball_model(m, p)
    from flint import arb

    x = np.array([0.2, -0.3, -1.0, -0.4])
    xb = [arb(float(v)) for v in x]
    want = [np.asarray(m.system.flow(jnp.asarray(x), p)), np.asarray(m.system.reset(jnp.asarray(x), p)),
            np.asarray(jax.jacfwd(m.system.reset)(jnp.asarray(x), p)).ravel()]
    got = [bm.flow_only.run(xb), bm.reset.run(xb)[:4], bm.reset.run(xb)[4:]]
    for w, g in zip(want, got):
        for wi, gi in zip(w, g):
            assert abs(float(gi.mid()) - wi) <= 1e-12 * (1 + abs(wi)) + float(gi.rad())


@pytest.mark.slow
def test_compass_gaits_proved():
    """Slow (~60 s): two compass proofs and two float gaits at tight tolerance, each compiled.
    The compass at 2.87°, through its walker: each verdict, and the tight float gait in its box.
    The fast cases check every refusal on the simplest walker and the compass's ball programs."""
    m = gc.models.compass
    integ = gc.Integrator(rtol=1e-13, atol=1e-15)
    for name, verdict in (("stable", "proved-stable"), ("unstable", "proved-unstable")):
        r = gc.prove(m, params={"slope": np.deg2rad(2.87)}, gait=name)
        assert r.verdict == verdict, r.reason
        g = gc.find_gait(m, params={"slope": np.deg2rad(2.87)}, gait=name, integrator=integ)
        assert inside(g.state, r.box_midpoint, r.box_radius)
        assert r.step_time[0] <= float(g.step_times[0]) <= r.step_time[1]
        assert 0 < r.step_time[1] - r.step_time[0] < STEP_TIME_WIDTH
        assert len(r.multipliers) == 3 and all(0 < d.radius < DISC_RADIUS for d in r.multipliers)


def test_rimless_closed_form_in_the_proof():
    """The rimless wheel's closed forms (Coleman et al.; the model's docstring): ω* = cot 2α ·
    √(4 (g/l) sin α sin γ) lies in the proved box and cos² 2α in the proved multiplier disc."""
    m = gc.models.rimless
    r = gc.prove(m)
    assert r.verdict == "proved-stable", r.reason
    p = {k: float(v) for k, v in r.params.items()}
    a, g_, gl = p["alpha"], p["slope"], p["gravity"] / p["leg_length"]
    omega = np.sqrt(4 * gl * np.sin(a) * np.sin(g_)) / np.tan(2 * a)
    assert abs(omega - r.box_midpoint[1]) <= r.box_radius[1] + 1e-15
    (d,) = r.multipliers
    assert abs(np.cos(2 * a) ** 2 - complex(*d.center)) <= d.radius + 1e-15 and d.radius < 1e-6


@pytest.mark.slow
def test_report_shows_the_verdict(tmp_path):
    """Slow (~17 s, most of it drawing the report's figures): `gaitcycle report --prove` adds the
    proof's table to the page and its verdict to the JSON. The verdicts themselves are tested fast."""
    from typer.testing import CliRunner

    from gaitcycle.cli.main import app

    out = tmp_path / "r.html"
    res = CliRunner().invoke(app, ["report", "simplest", "--set", "slope=0.009", "--gait", "short", "--steps", "2",
                                   "--out", str(out), "--prove", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["proof"]["verdict"] == "proved-unstable"
    page = out.read_text()
    assert "Computer-assisted proof" in page and "proved-unstable" in page
