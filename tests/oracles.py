"""Independent reference computations in numpy/scipy (no JAX, no gaitcycle code)."""

import numpy as np
from scipy.integrate import solve_ivp


def simplest_rhs(t, x, gamma):
    th, thd, ph, phd = x
    thdd = np.sin(th - gamma)
    return [thd, thdd, phd, thdd + thd**2 * np.sin(ph) - np.cos(th - gamma) * np.sin(ph)]


def simplest_stride(x0, gamma, rtol=1e-12, atol=1e-13):
    """Scuff (φ − 2θ falling through 0), then heel strike (rising through 0), then reset (1.2)."""

    def scuff(t, x, g):
        return x[2] - 2 * x[0]

    scuff.terminal, scuff.direction = True, -1
    s1 = solve_ivp(simplest_rhs, (0, 20), x0, args=(gamma,), method="DOP853", rtol=rtol, atol=atol, events=scuff)
    t1, x1 = s1.t_events[0][0], s1.y_events[0][0]

    def strike(t, x, g):
        return x[2] - 2 * x[0]

    strike.terminal, strike.direction = True, +1
    s2 = solve_ivp(simplest_rhs, (t1, 20), x1, args=(gamma,), method="DOP853", rtol=rtol, atol=atol, events=strike)
    T, xm = s2.t_events[0][0], s2.y_events[0][0]
    th, thd = xm[0], xm[1]
    c = np.cos(2 * th)
    return np.array([-th, c * thd, -2 * th, c * (1 - c) * thd]), T, xm


def simplest_lift(z):
    th, thd = z
    return np.array([th, thd, 2 * th, (1 - np.cos(2 * th)) * thd])


def simplest_gait(z0, gamma, h=1e-7):
    """Newton on (θ, θ̇) with a central-difference Jacobian; returns z, T, multipliers."""
    z = np.array(z0, float)

    def P(z):
        xp, T, _ = simplest_stride(simplest_lift(z), gamma)
        return xp[:2], T

    for _ in range(20):
        Pz, _ = P(z)
        J = np.column_stack([(P(z + h * e)[0] - P(z - h * e)[0]) / (2 * h) for e in np.eye(2)])
        dz = np.linalg.solve(J - np.eye(2), -(Pz - z))
        z = z + dz
        if np.linalg.norm(dz) < 1e-13:
            break
    J = np.column_stack([(P(z + h * e)[0] - P(z - h * e)[0]) / (2 * h) for e in np.eye(2)])
    return z, P(z)[1], np.linalg.eigvals(J)
