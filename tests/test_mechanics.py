"""Mechanics from energies: derived M, C, G and impact map against the compass gait's closed forms.

The compass model is built only from point positions and masses (models/compass.py);
the paper's p1..p7 formulas live in compass_oracle.py.
"""

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import compass_oracle as oracle
import gaitcycle as gc
from gaitcycle.mechanics import Lagrangian, Walker, plastic_impact, point_masses

from gaitcycle.models import _compass as C
RNG = np.random.default_rng(20261213)


def random_params(rng):
    a = rng.uniform(0.2, 0.8)
    l = rng.uniform(0.8, 1.5)
    return dict(hip_mass=rng.uniform(1, 20), leg_mass=rng.uniform(1, 20), a=a, b=l - a, leg_length=l,
                gravity=rng.uniform(5, 15), slope=rng.uniform(-0.1, 0.1))


def random_states(rng, n=64):
    return np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, (n, 2))])


@jax.jit
def derived(xs, p):
    w = C.walker

    def one(x):
        q, qd = x[:2], x[2:]
        qdot_e, impulse = w.impact(x, p)
        return dict(
            M=w.mass_matrix(q, p),
            V=w.stance.potential(q, p) - w.stance.potential(jnp.zeros(2), p),
            G=w.gravity(q, p),
            c=w.coriolis(q, qd, p),
            f=C.system.flow(x, p),
            reset=C.system.reset(x, p),
            E=w.energy(x, p),
            qdot_e=qdot_e,
            impulse=impulse,
            J=jax.jacfwd(C.swing_foot)(w.extend(q), p),
        )

    return jax.vmap(one)(xs)


@pytest.fixture(scope="module")
def cases():
    out = []
    for _ in range(3):
        prm = random_params(RNG)
        xs = random_states(RNG)
        p = {k: jnp.asarray(v) for k, v in prm.items()}
        out.append((prm, xs, jax.tree.map(np.asarray, derived(jnp.asarray(xs), p))))
    return out


def test_mass_matrix_potential_gravity_equal_paper(cases):
    for prm, xs, d in cases:
        c = oracle.coefficients(**prm)
        for x, M, V in zip(xs, d["M"], d["V"]):
            np.testing.assert_allclose(M, oracle.M(x[:2], c), rtol=1e-14, atol=1e-13)
            assert V == pytest.approx(oracle.V(x[:2], c), rel=1e-13, abs=1e-12)
        # G = ∇V: −p4 sin q1, p5 sin q2
        G = np.column_stack([-c["p4"] * np.sin(xs[:, 0]), c["p5"] * np.sin(xs[:, 1])])
        np.testing.assert_allclose(d["G"], G, rtol=1e-14, atol=1e-12)


def test_coriolis_and_flow_equal_paper(cases):
    for prm, xs, d in cases:
        c = oracle.coefficients(**prm)
        s = np.sin(xs[:, 0] - xs[:, 1])
        Cqd = np.column_stack([-c["p2"] * s * xs[:, 3] ** 2, c["p2"] * s * xs[:, 2] ** 2])
        np.testing.assert_allclose(d["c"], Cqd, rtol=1e-13, atol=1e-12)
        f_ref = np.array([oracle.rhs(0.0, x, c) for x in xs])
        np.testing.assert_allclose(d["f"], f_ref, rtol=1e-12, atol=1e-12)


def test_impact_map_equals_paper_reset_4(cases):
    for prm, xs, d in cases:
        c = oracle.coefficients(**prm)
        ref = np.array([oracle.reset(x, c) for x in xs])
        np.testing.assert_allclose(d["reset"], ref, rtol=1e-12, atol=1e-12)


def test_impact_constraint_and_dissipation(cases):
    for prm, xs, d in cases:
        # (6): the new stance foot is at rest after the strike
        v_foot = np.einsum("nij,nj->ni", d["J"], d["qdot_e"])
        np.testing.assert_allclose(v_foot, 0.0, atol=1e-12)
        # a plastic impact never adds kinetic energy; the old stance foot leaves at the velocity qdot_e[2:]
        c = oracle.coefficients(**prm)
        T_minus = np.array([0.5 * x[2:] @ oracle.M(x[:2], c) @ x[2:] for x in xs])
        T_plus = np.array([0.5 * y[2:] @ oracle.M(y[:2], c) @ y[2:] for y in d["reset"]])
        assert np.all(T_plus <= T_minus * (1 + 1e-12))


def test_angular_momentum_about_new_stance_foot_conserved(cases):
    for prm, xs, d in cases:
        for x, y in zip(xs, d["reset"]):
            foot = oracle.points(x[:2], **prm)[3]
            L_minus = oracle.angular_momentum(x, foot, prm)
            L_plus = oracle.angular_momentum(y, np.zeros(2), prm)  # the new stance foot is the origin
            assert L_plus == pytest.approx(L_minus, rel=1e-12, abs=1e-12)
            # the trailing leg, pinned only at the hip, keeps its angular momentum about the hip
            hip = oracle.points(x[:2], **prm)[1]
            v = oracle.point_velocities(x, **prm)
            r = oracle.points(x[:2], **prm)[0] - hip
            L_leg_minus = prm["leg_mass"] * (r[0] * v[0, 1] - r[1] * v[0, 0])
            vp = oracle.point_velocities(y, **prm)
            rp = oracle.points(y[:2], **prm)[2] - oracle.points(y[:2], **prm)[1]
            L_leg_plus = prm["leg_mass"] * (rp[0] * vp[2, 1] - rp[1] * vp[2, 0])
            assert L_leg_plus == pytest.approx(L_leg_minus, rel=1e-11, abs=1e-11)


def test_reset_jacobian_ad_vs_central_differences(cases):
    prm, xs, _ = cases[0]
    p = {k: jnp.asarray(v) for k, v in prm.items()}
    reset = jax.jit(C.system.reset)
    jac = jax.jit(jax.jacfwd(C.system.reset))
    h = 1e-6
    for x in xs[:4]:
        J = np.asarray(jac(jnp.asarray(x), p))
        fd = np.column_stack([(np.asarray(reset(x + h * e, p)) - np.asarray(reset(x - h * e, p))) / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(J, fd, rtol=1e-7, atol=1e-7)


def test_jit_vmap_agree_with_eager(cases):
    prm, xs, d = cases[0]
    p = {k: jnp.asarray(v) for k, v in prm.items()}
    x = jnp.asarray(xs[5])
    np.testing.assert_allclose(np.asarray(C.system.flow(x, p)), d["f"][5], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(C.system.reset(x, p)), d["reset"][5], rtol=1e-12)


# -- the engine is not compass-specific --------------------------------------------------------


def test_double_pendulum_with_inertia_and_torque():
    """A double pendulum of rods (point masses at their centres plus inertia ml²/12), torque at the elbow."""
    m1, m2, l1, l2, g = 1.3, 0.7, 0.9, 0.6, 9.81

    def pos(q, p):
        e1 = jnp.stack([jnp.sin(q[0]), -jnp.cos(q[0])])
        e2 = jnp.stack([jnp.sin(q[1]), -jnp.cos(q[1])])
        return jnp.stack([0.5 * l1 * e1, l1 * e1 + 0.5 * l2 * e2])

    T, V = point_masses(pos, lambda p: jnp.array([m1, m2]), lambda p: g,
                        angles=lambda q, p: q, inertias=lambda p: jnp.array([m1 * l1**2, m2 * l2**2]) / 12)
    lag = Lagrangian(T, V, 2, input_matrix=lambda q, p: jnp.array([[-1.0], [1.0]]))
    q, qd, u = jnp.array([0.4, -0.9]), jnp.array([1.1, -0.3]), jnp.array([0.25])
    c12 = np.cos(0.4 + 0.9)
    M_ref = np.array([[m1 * l1**2 / 3 + m2 * l1**2, m2 * l1 * l2 / 2 * c12],
                      [m2 * l1 * l2 / 2 * c12, m2 * l2**2 / 3]])
    np.testing.assert_allclose(np.asarray(lag.mass_matrix(q, None)), M_ref, rtol=1e-14)
    s12 = np.sin(0.4 + 0.9)
    c_ref = np.array([m2 * l1 * l2 / 2 * s12 * (-0.3) ** 2, -m2 * l1 * l2 / 2 * s12 * 1.1**2])
    np.testing.assert_allclose(np.asarray(lag.coriolis(q, qd, None)), c_ref, rtol=1e-13)
    G_ref = np.array([(m1 / 2 + m2) * g * l1 * np.sin(0.4), m2 * g * l2 / 2 * np.sin(-0.9)])
    np.testing.assert_allclose(np.asarray(lag.gravity(q, None)), G_ref, rtol=1e-14)
    qdd = np.linalg.solve(M_ref, np.array([-0.25, 0.25]) - c_ref - G_ref)
    np.testing.assert_allclose(np.asarray(lag.accelerations(q, qd, None, u)), qdd, rtol=1e-13)
    flow = lag.flow(control=lambda x, p: jnp.array([0.25]))
    np.testing.assert_allclose(np.asarray(flow(jnp.concatenate([q, qd]), None))[2:], qdd, rtol=1e-13)


def test_plastic_impact_solves_fridman_5_6():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5))
    D = A @ A.T + 5 * np.eye(5)
    J = rng.normal(size=(2, 5))
    v = rng.normal(size=5)
    w = rng.normal(size=5)
    vp, I = plastic_impact(jnp.asarray(D), jnp.asarray(J), jnp.asarray(v), jnp.asarray(w))
    np.testing.assert_allclose(D @ (np.asarray(vp) - v), J.T @ np.asarray(I) + w, atol=1e-12)  # (5)
    np.testing.assert_allclose(J @ np.asarray(vp), 0.0, atol=1e-12)  # (6)


def test_torque_impulse_enters_the_impact():
    """A hip torque impulse w (B = (-1, 1)) changes the post-impact velocities; w = 0 is the passive map."""
    w = Walker(C.kinetic, C.potential, C.swing_foot, C.relabel, ("q1", "q2"),
               input_matrix=lambda q, p: jnp.array([[-1.0], [1.0]]), derivation=C.walker.derivation)
    p = gc.get_model("compass").make_params()
    x = jnp.array([-0.3, 0.2, -1.4, -1.7])
    passive = np.asarray(C.system.reset(x, p))
    zero = np.asarray(w.reset(lambda x, p: jnp.zeros(1))(x, p))
    np.testing.assert_allclose(zero, passive, rtol=1e-14)
    pushed = np.asarray(w.reset(lambda x, p: jnp.array([0.5]))(x, p))
    assert np.all(pushed[:2] == passive[:2]) and np.linalg.norm(pushed[2:] - passive[2:]) > 1e-3


def test_bad_walker_arguments_raise():
    with pytest.raises(ValueError, match="coordinates"):
        Walker(C.kinetic, C.potential, C.swing_foot, C.relabel, ("q 1",))
    with pytest.raises(ValueError, match="kinetic"):
        Walker(None, C.potential, C.swing_foot, C.relabel, ("q1", "q2"))
    with pytest.raises(ValueError, match="input_matrix"):
        C.walker.stance.flow(control=lambda x, p: jnp.zeros(1))
    with pytest.raises(ValueError, match="both angles and inertias"):
        point_masses(C.positions, C.masses, lambda p: 9.81, angles=lambda q, p: q)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 8])
def test_spd_solve(n):
    from gaitcycle.mechanics.lagrangian import spd_solve

    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    A = A @ A.T + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(np.asarray(spd_solve(jnp.asarray(A), jnp.asarray(b))), np.linalg.solve(A, b), rtol=1e-12)


def test_walker_docstring_example_runs():
    import doctest

    import gaitcycle.mechanics.walker as mod

    assert doctest.testmod(mod).failed == 0


@pytest.mark.parametrize("name", ["compass", "torso3"])
def test_point_mass_inertia_terms_equal_the_lagrangian_derivatives(name):
    """PointKinetic.inertia_terms (Σ m JᵀJ and Σ m Jᵀ r''[q̇, q̇], forward mode only), which the
    flow uses, against M = ∂²T/∂q̇² and c = (∂²T/∂q̇∂q) q̇ − ∂T/∂q differentiated from T, for the
    free walker and the pinned stance (torso3 with rigid-body inertias)."""
    mod = importlib.import_module(f"gaitcycle.models._{name}")
    p = mod.model.make_params()
    rng = np.random.default_rng(7)
    for lag in (mod.walker.free, mod.walker.stance):
        assert callable(lag.kinetic.inertia_terms)
        for _ in range(5):
            q = jnp.asarray(rng.uniform(-1.0, 1.0, lag.n))
            qd = jnp.asarray(rng.uniform(-2.0, 2.0, lag.n))
            M, c = lag.kinetic.inertia_terms(q, qd, p)
            np.testing.assert_allclose(M, lag.mass_matrix(q, p), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(c, lag.coriolis(q, qd, p), rtol=1e-12, atol=1e-12)
