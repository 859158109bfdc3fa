"""The examples run, and say what their docstrings say."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import gaitcycle as gc

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def user_walker():
    return _load("user_walker")


def test_user_walker_finds_a_stable_gait(user_walker, capsys):
    g = user_walker.main()
    out = capsys.readouterr().out
    assert g.converged and g.stable and g.k == 1
    assert "stable: True" in out
    # the printed digits of the example's docstring
    np.testing.assert_allclose(g.state, [0.227112, -0.327294, -1.077313, -0.434024], atol=1e-6)
    assert g.period == pytest.approx(0.766398, abs=1e-6)
    assert gc.get_model("compass_torso") is user_walker.model


def test_user_walker_without_torso_is_the_compass_gait(user_walker):
    """The same energies with m_T = 0 give the built-in compass model's gait."""
    slope = math.radians(2.87)
    g = gc.find_gait(user_walker.model, gait="walk", params={"torso_mass": 0.0, "slope": slope})
    ref = gc.find_gait(gc.get_model("compass"), gait="stable", params={"slope": slope})
    np.testing.assert_allclose(g.state, ref.state, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(np.sort_complex(g.multipliers), np.sort_complex(ref.multipliers), atol=1e-7)


def test_user_walker_mass_matrix_has_the_torso_terms(user_walker):
    """M of the torso walker minus the compass M is the torso's own term, derived by hand here."""
    import jax.numpy as jnp

    p = user_walker.model.make_params({"torso_mass": 1.5, "torso_length": 0.4, "lean": 0.2})
    from gaitcycle.models import _compass as C
    q = jnp.array([0.3, -0.2])
    dM = np.asarray(user_walker.walker.mass_matrix(q, p)) - np.asarray(C.walker.mass_matrix(q, {k: p[k] for k in C.model.make_params()}))
    # torso point: hip + r e(σ + β), σ = (q1 + q2)/2; ∂/∂q1 = l d(−sin q1, cos q1) + r/2 e', ∂/∂q2 = r/2 e'
    mT, r, l, th = 1.5, 0.4, 1.0, 0.05 + 0.2
    u = np.array([-np.cos(0.3), -np.sin(0.3)]) * l
    e = np.array([-np.cos(th), -np.sin(th)]) * r / 2
    J = np.column_stack([u + e, e])
    np.testing.assert_allclose(dM, mT * J.T @ J, rtol=1e-13, atol=1e-13)
