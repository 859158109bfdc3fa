"""The symbolic derivation (mechanics.symbolic, SymPy) against the autodiff one, its oracle.

Both start from the same point positions and energies: the autodiff derivation
differentiates the traced JAX functions numerically (jacfwd, jvp), the symbolic one reads
the same functions into SymPy, differentiates and simplifies the expressions and emits
new code. They share nothing past the user's functions, so agreement to 1e-12 on random
states checks the jaxpr reader, the Christoffel symbols, the symbolic solve and the code
printer at once.
"""

import dataclasses
import importlib
import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import gaitcycle as gc
from gaitcycle.mechanics import Lagrangian, Walker, point_masses, symbolic
from gaitcycle.mechanics.symbolic import Declined, SymbolicFallbackWarning

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _user_walker():
    spec = importlib.util.spec_from_file_location("user_walker_symbolic", EXAMPLES / "user_walker.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _case(name):
    if name == "user_walker":
        mod = _user_walker()
        return mod.walker, mod.model
    mod = importlib.import_module(f"gaitcycle.models._{name}")
    return mod.walker, mod.model


def _compass_by(C, derivation):
    """The compass model with its flow and reset from ``derivation``."""
    w = dataclasses.replace(C.walker, derivation=derivation)
    return dataclasses.replace(C.model, name=f"compass_{derivation}",
                               system=dataclasses.replace(C.model.system, flow=w.flow(), reset=w.reset()))


def test_the_compass_runs_on_the_symbolic_equations_and_the_others_on_autodiff():
    """The compass model opts in to the symbolic equations (a cold find_gait 22.9 -> 14.8 s,
    benchmarks/RESULTS.md); the torso biped stays on autodiff (little gained), and so does a
    ``Walker`` by default. Its batch bits no longer depend on the batch size: that came from FMA
    contraction, off since ``gaitcycle._config``'s ISA pin (tests/test_determinism.py runs the
    compass batch at 1024, 16, 12 and 1 lanes)."""
    assert _case("compass")[0].derivation == "symbolic"
    assert _case("torso3")[0].derivation == "autodiff"
    assert {f.name: f.default for f in dataclasses.fields(Walker)}["derivation"] == "autodiff"


@pytest.fixture(scope="module", params=["compass", "torso3", "user_walker"])
def case(request):
    walker, model = _case(request.param)
    return (dataclasses.replace(walker, derivation="symbolic"), dataclasses.replace(walker, derivation="autodiff"),
            model.make_params())


def _close(a, b, tol=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol * max(1.0, float(np.max(np.abs(b)))))


def test_no_fallback_for_the_walkers(case):
    """The derivation does not decline for the built-in models and the user walker (a silent
    fallback would make every comparison below compare autodiff with itself)."""
    sym, _, p = case
    n = sym.n
    with warnings.catch_warnings():
        warnings.simplefilter("error", SymbolicFallbackWarning)
        eqs = sym.stance.equations(jnp.zeros(n), p)
        assert eqs is not None and eqs.solved is not None
        assert symbolic.derive(sym.free.kinetic, sym.free.potential, n + 2, jnp.zeros(n + 2), p,
                               forces=False) is not None
        assert symbolic.derive_jacobian(sym.swing_foot, jnp.zeros(n + 2), p) is not None
    assert "sin(" in eqs.source and "jacfwd" not in eqs.source


def test_M_c_G_flow_and_impact_agree_with_autodiff(case):
    sym, ad, p = case
    n = sym.n
    rng = np.random.default_rng(17)
    for _ in range(20):
        q = jnp.asarray(rng.uniform(-1.2, 1.2, n))
        qd = jnp.asarray(rng.uniform(-3.0, 3.0, n))
        x = jnp.concatenate([q, qd])
        M, f = sym.stance.mass_and_forces(q, qd, p)
        _close(M, ad.stance.mass_matrix(q, p))
        _close(f, ad.stance.coriolis(q, qd, p) + ad.stance.gravity(q, p))
        _close(sym.flow()(x, p), ad.flow()(x, p))
        qe = sym.extend(q)
        D, J = sym.impact_matrices(qe, p)
        D_ad, J_ad = ad.impact_matrices(qe, p)
        _close(D, D_ad)
        _close(J, J_ad)
        _close(sym.reset()(x, p), ad.reset()(x, p))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=2, max_size=2), st.lists(st.floats(-4.0, 4.0), min_size=2, max_size=2),
       st.floats(0.5, 20.0), st.floats(0.5, 20.0), st.floats(0.1, 0.9), st.floats(0.5, 2.0))
def test_compass_field_agrees_for_any_state_and_parameters(q, qd, mH, m, frac, l):
    """The parameters are symbols in the generated code, so one derivation serves all of them."""
    C = importlib.import_module("gaitcycle.models._compass")
    sym, ad = (dataclasses.replace(C.walker, derivation=d) for d in ("symbolic", "autodiff"))
    p = C.model.make_params({"hip_mass": mH, "leg_mass": m, "a": frac * l, "b": (1 - frac) * l, "leg_length": l})
    x = jnp.asarray(q + qd, dtype=float)
    _close(sym.flow()(x, p), ad.flow()(x, p), 1e-11)
    _close(sym.reset()(x, p), ad.reset()(x, p), 1e-11)


def test_torso3_closed_loop_flow_agrees(case):
    """The tracking controller (virtual constraints) takes M and c + G from the same derivation."""
    sym, ad, p = case
    if sym.input_matrix is None:
        pytest.skip("passive walker")
    from gaitcycle.mechanics.virtual_constraints import tracking_control

    T = importlib.import_module("gaitcycle.models._torso3")
    f_sym = sym.flow(tracking_control(sym, T.reference_coefficients))
    f_ad = ad.flow(tracking_control(ad, T.reference_coefficients))
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = jnp.asarray(np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-2, 2, 3)]))
        _close(f_sym(x, p), f_ad(x, p), 1e-11)


def test_jacfwd_through_the_symbolic_field(case):
    """∂f/∂x and ∂f/∂p by forward mode through the generated code equal those of the autodiff field."""
    sym, ad, p = case
    n = sym.n
    x = jnp.asarray(np.concatenate([np.linspace(-0.4, 0.3, n), np.linspace(-1.1, 0.8, n)]))
    _close(jax.jacfwd(sym.flow())(x, p), jax.jacfwd(ad.flow())(x, p), 1e-11)
    dp_sym = jax.jacfwd(sym.flow(), argnums=1)(x, p)
    dp_ad = jax.jacfwd(ad.flow(), argnums=1)(x, p)
    for k in p:
        _close(dp_sym[k], dp_ad[k], 1e-11)
    _close(jax.jacfwd(sym.reset())(x, p), jax.jacfwd(ad.reset())(x, p), 1e-11)


def test_compass_stride_agrees_between_the_derivations():
    """One stride by both derivations; also no KernelCacheWarning: the kernels stay keyable
    with generated code.

    At rtol 1e-13 both strides agree to 1e-12 (measured: 2e-15). At the default rtol 1e-10
    they differ by up to the integrator's tolerance (4e-10 from this start): the fields
    differ in the last bits, and the adaptive step sequence and the event's root find
    follow them, so there the agreement is bounded by the tolerance, not by 1e-12."""
    from gaitcycle._kernels import KernelCacheWarning

    C = importlib.import_module("gaitcycle.models._compass")
    model_sym, model_ad = (_compass_by(C, d) for d in ("symbolic", "autodiff"))
    p = C.model.make_params()
    x0 = C.model.section.lift(jnp.array([0.217, -1.084, -0.397]), p)
    tight = gc.Integrator(rtol=1e-13, atol=1e-15, max_steps=16384)
    with warnings.catch_warnings():
        warnings.simplefilter("error", KernelCacheWarning)
        warnings.simplefilter("error", SymbolicFallbackWarning)
        s_sym = gc.stride(model_sym.system, x0, p, integrator=tight)
        s_ad = gc.stride(model_ad.system, x0, p, integrator=tight)
        _close(s_sym.x_plus, s_ad.x_plus, 1e-12)
        assert abs(float(s_sym.time) - float(s_ad.time)) < 1e-12
        default = gc.stride(model_sym.system, x0, p), gc.stride(model_ad.system, x0, p)
        _close(default[0].x_plus, default[1].x_plus, 1e-8)


@pytest.mark.slow
def test_compass_gait_agrees_between_the_derivations():
    """The stable gait by Newton at rtol 1e-13 and Newton tol 1e-12, by both derivations: the
    states to 1e-11, the multipliers to 1e-9. Slow (about a minute of compilation: the find_gait
    kernels at this tolerance, twice); the fast stride test checks the same maps at one state,
    this one that nothing in Newton, the section or the multipliers tells the two apart."""
    from gaitcycle._kernels import KernelCacheWarning

    C = importlib.import_module("gaitcycle.models._compass")
    model_sym, model_ad = (_compass_by(C, d) for d in ("symbolic", "autodiff"))
    tight = gc.Integrator(rtol=1e-13, atol=1e-15, max_steps=16384)
    with warnings.catch_warnings():
        warnings.simplefilter("error", KernelCacheWarning)
        warnings.simplefilter("error", SymbolicFallbackWarning)
        g_sym = gc.find_gait(model_sym, gait="stable", integrator=tight, newton=gc.Newton(tol=1e-12))
        g_ad = gc.find_gait(model_ad, gait="stable", integrator=tight, newton=gc.Newton(tol=1e-12))
    _close(g_sym.state, g_ad.state, 1e-11)
    _close(np.sort_complex(g_sym.multipliers), np.sort_complex(g_ad.multipliers), 1e-9)


def test_an_unsupported_primitive_declines_and_falls_back():
    """jnp.abs (a branch) has no symbolic rule: ``to_sympy`` raises ``Declined`` with its
    name, ``derive`` warns once and returns None, and the Lagrangian uses autodiff."""
    import sympy

    x = np.array([sympy.Symbol("x0")], dtype=object)
    with pytest.raises(Declined, match="'abs'"):
        symbolic.to_sympy(lambda v: jnp.abs(v), (jnp.zeros(1),), (x,))
    with pytest.raises(Declined, match="jnp.where"):
        symbolic.to_sympy(lambda v: jnp.where(v > 0, v, 0.0), (jnp.zeros(1),), (x,))

    def pos(q, p):  # a pendulum whose bob position goes through abs: the same values as sin for q > 0
        return jnp.stack([jnp.stack([jnp.abs(jnp.sin(q[0])), -jnp.cos(q[0])])])

    T, V = point_masses(pos, lambda p: jnp.array([1.0]), "g")
    lag = Lagrangian(T, V, 1, derivation="symbolic")
    p = {"g": jnp.asarray(9.81)}
    with pytest.warns(SymbolicFallbackWarning, match="abs"):
        assert lag.equations(jnp.zeros(1), p) is None
    ad = dataclasses.replace(lag, derivation="autodiff")
    x = jnp.array([0.3, 0.7])
    np.testing.assert_array_equal(np.asarray(lag.flow()(x, p)), np.asarray(ad.flow()(x, p)))


def test_a_kinetic_energy_not_quadratic_declines():
    def T(q, qd, p):
        return 0.5 * qd[0] ** 2 + qd[0] * p["k"]  # a linear term: not M(q) quadratic

    lag = Lagrangian(T, lambda q, p: 0.0 * q[0], 1, derivation="symbolic")
    with pytest.warns(SymbolicFallbackWarning, match="quadratic"):
        assert lag.equations(jnp.zeros(1), {"k": jnp.asarray(1.0)}) is None


def test_the_reader_on_array_operations():
    """dot_general, reduce_sum, transpose, reshape, iota/eye, dynamic_slice, a jitted and a
    custom_jvp inner function: the expressions evaluate to the JAX values."""
    import sympy

    def fn(v, p):
        A = jnp.reshape(v, (2, 2)).T @ jnp.eye(2) * p["s"]
        y = A @ v[:2] + jnp.sum(v**2) + jax.jit(jnp.sin)(v[jnp.array(3)]) + jax.nn.relu(2.0) + jnp.linalg.norm(v)
        return jnp.concatenate([y, jnp.array([jnp.tan(v[1]) / (1 + v[2] ** 2)])])

    v = np.array([0.3, -0.7, 1.1, 0.4])
    p = {"s": jnp.asarray(1.7)}
    syms = np.array(sympy.symbols("v0:4"), dtype=object)
    ps = {"s": np.array(sympy.Symbol("s"), dtype=object)}
    (out,) = symbolic.to_sympy(fn, (jnp.asarray(v), p), (syms, ps))
    subs = {**dict(zip(syms, v)), ps["s"].item(): 1.7}
    got = np.array([float(e.subs(subs)) for e in out])
    np.testing.assert_allclose(got, np.asarray(fn(jnp.asarray(v), p)), rtol=1e-14)


def test_generated_code_is_the_same_in_another_process_and_kept_on_disk(tmp_path):
    """SymPy's output must not depend on the string hash seed (the kernels' disk keys do not
    contain the generated code, so two processes must generate the same code); a second
    process with the same cache reads the code from disk without importing SymPy."""
    import os

    C = importlib.import_module("gaitcycle.models._compass")
    p = C.model.make_params()
    here = symbolic.derive(C.walker.stance.kinetic, C.walker.stance.potential, 2, jnp.zeros(2), p).solved_source
    code = ("import sys, jax.numpy as jnp, gaitcycle as gc, importlib\n"
            "from gaitcycle.mechanics import symbolic\n"
            "C = importlib.import_module('gaitcycle.models._compass'); p = C.model.make_params()\n"
            "print(symbolic.derive(C.walker.stance.kinetic, C.walker.stance.potential, 2, jnp.zeros(2), p)"
            ".solved_source, end='')\n"
            "print('|sympy' if 'sympy' in sys.modules else '|no sympy', end='')\n")
    env = {**os.environ, "PYTHONHASHSEED": "12345", "GAITCYCLE_CACHE": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert first.stdout == here + "|sympy"
    assert list((tmp_path / "symbolic").glob("*.json"))
    second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                            env={**env, "PYTHONHASHSEED": "1"})
    assert second.stdout == here + "|no sympy"


def test_import_does_not_import_sympy():
    code = ("import sys, gaitcycle as gc\n"
            "gc.get_model('compass'); gc.get_model('torso3')\n"
            "assert 'sympy' not in sys.modules, 'sympy imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True)
