"""``gc.optimize`` (and the ``gaitcycle optimize`` CLI) against independent computations.

Oracles: a grid scan of the spectral radius re-solved by ``find_gait`` on the compass gait at
3 deg (the optimiser's value must be at or below the grid's best, its gradient ~0 in the
interior, and on a bound the projected gradient must point out of the box); a 1-D fit on the
simplest walker whose answer is known (the slope whose period was measured); a run into a
region without gaits giving the "lost" status with where.
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc

SLOPE = 0.05236  # 3 deg
VARY = {"hip_mass": (2.0, 20.0), "a": (0.6, 0.95)}
TIE = {"b": "leg_length - a"}
START = {"slope": SLOPE, "a": 0.6, "b": 0.4}


@pytest.fixture(scope="module")
def compass_opt():
    return gc.optimize(gc.models.compass, "spectral-radius", VARY, params=START, tied=TIE, gait="stable")


def test_compass_optimum_beats_the_grid(compass_opt):
    r = compass_opt
    assert r.status == "converged", r.message
    m = gc.models.compass
    best, state = np.inf, r.gait.state
    for h in np.linspace(*VARY["hip_mass"], 7):
        for a in np.linspace(*VARY["a"], 8):
            g = gc.find_gait(m, state, params={"slope": SLOPE, "hip_mass": h, "a": a, "b": 1.0 - a}, throw=False)
            if g.converged:
                best = min(best, float(np.max(np.abs(g.multipliers))))
    assert np.isfinite(best)
    assert r.value <= best + 1e-9
    # the optimum against its own definition: the gait re-solved there has this spectral radius
    g = gc.find_gait(m, r.gait.state, params=r.params)
    assert abs(float(np.max(np.abs(g.multipliers))) - r.value) < 1e-8
    assert abs(r.params["a"] + r.params["b"] - r.params["leg_length"]) < 1e-12
    # KKT in the box: zero gradient inside, or pointing outward on a bound
    for n, (lo, hi) in VARY.items():
        x, d = r.optimum[n], r.gradient[n]
        if x <= lo + 1e-9:
            assert d >= 0
        elif x >= hi - 1e-9:
            assert d <= 0
        else:
            assert abs(d) < 1e-3, (n, d)
    assert r.path[0]["hip_mass"] == 10.0 and r.path[-1]["value"] == pytest.approx(r.value)
    assert all(p["value"] >= r.value - 1e-12 for p in r.path)


def test_tied_gradient_is_the_chain_rule(compass_opt):
    """d rho/da along b = l - a equals the central difference of re-solved gaits."""
    r, m = compass_opt, gc.models.compass
    h = 1e-5

    def rho(a):
        g = gc.find_gait(m, r.gait.state, params={**r.params, "a": a, "b": r.params["leg_length"] - a})
        return float(np.max(np.abs(g.multipliers)))

    a = r.optimum["a"]
    fd = (rho(a + h) - rho(a - h)) / (2 * h)
    assert abs(r.gradient["a"] - fd) < 5e-4


def test_simplest_one_dimensional_known_answer():
    m = gc.models.simplest
    target = gc.find_gait(m, params={"slope": 0.0105}).period
    r = gc.optimize(m, lambda x, T, p: (T - target) ** 2, {"slope": (0.005, 0.012)}, params={"slope": 0.009})
    assert r.status == "converged", r.message
    assert abs(r.optimum["slope"] - 0.0105) < 1e-5
    assert abs(r.gait.period - target) < 1e-6


def test_trust_constr_agrees_with_lbfgsb():
    m = gc.models.simplest
    target = gc.find_gait(m, params={"slope": 0.0105}).period
    f = lambda x, T, p: (T - target) ** 2  # noqa: E731
    r = gc.optimize(m, f, {"slope": (0.005, 0.012)}, params={"slope": 0.009}, method="trust-constr", tol=1e-12)
    assert abs(r.optimum["slope"] - 0.0105) < 1e-5, (r.status, r.message)
    with pytest.raises(gc.UsageError, match="method"):
        gc.optimize(m, f, {"slope": (0.005, 0.012)}, method="nelder-mead")


def test_lost_gait_reports_where():
    m = gc.models.compass
    r = gc.optimize(m, lambda x, T, p: p["hip_mass"], {"hip_mass": (0.05, 10.0)},
                    params={"slope": SLOPE, "a": 0.4, "b": 0.6})
    assert r.status in ("lost", "fold"), (r.status, r.message, r.optimum)
    assert r.lost_at is not None and r.last_good is not None
    assert r.lost_at["hip_mass"] < r.last_good["hip_mass"]
    assert "lost" in r.message or "fold" in r.message
    assert r.optimum["hip_mass"] == r.last_good["hip_mass"]


def test_tie_parses_linear_rules():
    from gaitcycle.cycles.sensitivity import Tie

    m = gc.models.compass
    t = Tie.parse("b", " 2*a + 0.5 - leg_length - 1e-1 * a ", m)
    assert t.constant == 0.5 and dict(t.coefficients) == {"a": 1.9, "leg_length": -1.0}
    assert t.value({"a": 0.25, "leg_length": 1.0}) == pytest.approx(2 * 0.25 + 0.5 - 1.0 - 0.025)
    for bad in ("", "a a", "a *", "leg_length * a", "b + a", "mass - a"):
        with pytest.raises(gc.UsageError):
            Tie.parse("b", bad, m)


def test_bad_input_raises_usage_errors():
    m = gc.models.compass
    with pytest.raises(gc.UsageError, match="unknown objective"):
        gc.optimize(m, "fastness", {"hip_mass": (2.0, 20.0)})
    with pytest.raises(gc.UsageError, match="low < high"):
        gc.optimize(m, "speed", {"hip_mass": (20.0, 2.0)})
    with pytest.raises(gc.UsageError, match="outside its bounds"):
        gc.optimize(m, "speed", {"hip_mass": (12.0, 20.0)})
    with pytest.raises(gc.UsageError, match="both varied and tied"):
        gc.optimize(m, "speed", {"a": (0.3, 0.7)}, tied={"a": "leg_length - b"})
    with pytest.raises(gc.UsageError, match="cannot read"):
        gc.optimize(m, "speed", {"a": (0.3, 0.7)}, tied={"b": "leg_length * a"})
    with pytest.raises(gc.UsageError, match="parameter rules"):
        gc.optimize(m, "speed", {"a": (0.3, 0.7)})  # a + b = leg_length broken without the tie


def test_speed_is_step_length_over_step_time():
    """Compass: step length 2 l sin(q1 + psi) from the post-impact angles, independent of the geometry path."""
    m = gc.models.compass
    r = gc.optimize(m, "speed", {"hip_mass": (9.0, 11.0)}, params={"slope": SLOPE}, max_iter=1)
    g = r.gait
    d = 2 * g.params["leg_length"] * np.sin(g.state[0] + g.params["slope"])
    assert r.value == pytest.approx(d / g.period, rel=1e-12)
    c = gc.optimize(m, "cost", {"hip_mass": (9.0, 11.0)}, params={"slope": SLOPE})
    assert c.value == pytest.approx(np.sin(SLOPE), rel=1e-14) and c.gradient["hip_mass"] == 0.0


def test_cli_json_and_exit_codes():
    from gaitcycle.cli.main import app

    run = CliRunner().invoke
    res = run(app, ["optimize", "simplest", "--vary", "slope=0.005:0.012", "--objective", "step-time", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert {"status", "optimum", "value", "gradient", "path", "gait", "params"} <= set(out)
    assert out["optimum"]["slope"] == pytest.approx(0.005) and len(out["path"]) >= 1
    assert run(app, ["optimize", "simplest", "--vary", "slope=0.01"]).exit_code == 2
    assert run(app, ["optimize", "simplest", "--vary", "slope=0.005:0.012", "--objective", "bogus"]).exit_code == 2
    assert run(app, ["optimize", "simplest", "--vary", "mass=1:2"]).exit_code == 2
    assert run(app, ["optimize", "compass", "--vary", "a=0.3:0.7"]).exit_code == 2  # a + b = leg_length, untied
    assert run(app, ["optimize", "compass", "--vary", "a=0.3:0.7", "--tie", "b=leg_length*a"]).exit_code == 2
    # step time grows with the hip mass: minimising it runs the hip mass down until the walker falls
    lost = run(app, ["optimize", "compass", "--vary", "hip_mass=0.05:10", "--objective", "step-time",
                     "--set", "slope=0.05236", "--set", "a=0.4", "--set", "b=0.6", "--json"])
    assert lost.exit_code == 1, lost.output
    err = json.loads(lost.stdout)
    assert err["kind"] == "computation" and "lost at hip_mass=" in err["error"] and "last good iterate" in err["error"]
    assert err["status"] == "lost" and err["lost_at"]["hip_mass"] < err["last_good"]["hip_mass"] and err["path"]
    plain = run(app, ["optimize", "compass", "--vary", "hip_mass=0.05:10", "--objective", "step-time",
                      "--set", "slope=0.05236", "--set", "a=0.4", "--set", "b=0.6"])
    assert plain.exit_code == 1 and "error: optimize stopped (lost)" in plain.output and "Traceback" not in plain.output


def test_corner_of_the_spectral_radius():
    """A = [[a, 1], [-t, a]]: rho = a + sqrt(-t) (t < 0), sqrt(a^2 + t) (t > 0), least at the Jordan block t = 0,
    a corner of rho. A gradient method cannot converge there in its own sense: the run ends near t = 0 either
    refused ("corner": within the accuracy of the collision) or "stopped" (scipy's line search fails at the
    kink), never "converged" with a wrong gradient, and its value is the closed form at its optimum."""
    import jax.numpy as jnp

    from gaitcycle.families.discrete import discrete_map_model
    from gaitcycle.models import Param

    pair = discrete_map_model(
        "pair-o", lambda z, p: jnp.stack([p["a"] * z[0] + z[1] + 1.0, -p["t"] * z[0] + p["a"] * z[1]]), ("x", "y"),
        (Param("a", 0.5, "", "diagonal", low=-0.9, high=0.9), Param("t", -0.04, "", "coupling", low=-0.2, high=0.2)))
    r = gc.optimize(pair, "spectral-radius", {"t": (-0.1, 0.1)}, guess=[0.0, 0.0, 0.0])
    assert r.status in ("corner", "stopped"), (r.status, r.message, r.optimum)
    t = r.optimum["t"]
    assert abs(t) < 1e-3 and r.value - 0.5 < 0.02
    assert r.value == pytest.approx(0.5 + np.sqrt(-t) if t < 0 else np.sqrt(0.25 + t), abs=1e-9)
    if r.status == "corner":
        assert "no derivative" in r.message and abs(r.lost_at["t"]) < 1e-3
