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


# -- a dense, grazing-aware oracle for one stride (tests/test_grazing.py) -------------------


def dense_stride(rhs, x0, phases, fall=None, t_max=20.0, rtol=1e-12, atol=1e-13, per_step=40):
    """The first armed strike, by scipy's DOP853 stepped by hand and its dense output sampled finely.

    ``rhs(t, x)``; ``phases``: [(surface, direction), ...], the arming crossings then the guard,
    each surface a vectorised function of states (n, m) -> (m,); ``fall``: the same for the fall
    surface (crossed upward), or None. Each step's dense output is sampled at ``per_step``
    interior points. A crossing is the first passage of direction * surface from <= 0 to > 0:
    a sign change between samples (refined by brentq), or a local maximum among the samples,
    on the before side, that bounded Brent minimisation finds on the after side (a dip through
    and back between two samples). A tangency (the maximum exactly 0) is not a crossing. A
    crossing ends its phase at its root; the next phase's surface is watched from there (its
    value there 0 if it is the same surface). The fall is watched in every phase, the earlier
    event wins. One continuous scipy solution, never restarted.

    Returns (status, t, x_minus): status 0 strike, 1 fell, 2 no strike before t_max, 3 failed.
    """
    from scipy.integrate import DOP853
    from scipy.optimize import brentq, minimize_scalar

    solver = DOP853(rhs, 0.0, np.asarray(x0, float), t_max, rtol=rtol, atol=atol)
    k, t_start = 0, 0.0
    prev = None  # (t, x, dense output) of the previous step's last interior sample

    def root(value, a, b):
        if value(a) > 0:  # a start taken as 0 (on the previous root) that rounds to the after side
            return a
        return brentq(value, a, b, xtol=1e-15, rtol=1e-15)

    def first(ts, vals, value):
        for i in range(1, len(ts)):
            if vals[i - 1] <= 0 < vals[i]:
                return root(value, ts[i - 1], ts[i])
            if i < len(ts) - 1 and -1e-2 < vals[i] <= 0 and vals[i - 1] <= vals[i] >= vals[i + 1]:
                r = minimize_scalar(lambda t: -value(t), bounds=(ts[i - 1], ts[i + 1]), method="bounded",
                                    options={"xatol": 1e-14})
                if -r.fun > 0:
                    return root(value, ts[i - 1], r.x)
        return None

    while True:
        solver.step()
        if solver.status == "failed":
            return 3, solver.t, solver.y
        sol, t0, t1 = solver.dense_output(), solver.t_old, solver.t
        ts = np.linspace(t0, t1, per_step + 2)
        X = sol(ts)
        if prev is not None:  # a maximum can straddle the step's start
            ts, X = np.concatenate([[prev[0]], ts]), np.column_stack([prev[1], X])
        back = prev[2] if prev is not None else sol

        def state(t, sol=sol, t0=t0, back=back):
            return sol(t) if t >= t0 else back(t)

        keep = ts >= t_start
        ts, X = ts[keep], X[:, keep]
        same = ts[0] == t_start  # the phase's start (its previous root) is the first sample
        while True:
            surf, d = phases[k]

            def value(t, surf=surf, d=d):
                return float(d * np.asarray(surf(state(t)[:, None]), float)[0])

            vals = d * np.asarray(surf(X), float)
            if same and k > 0 and surf is phases[k - 1][0]:
                vals[0] = 0.0  # the phase starts on its own surface, at the previous phase's root
            tc = first(ts, vals, value)
            tf = None
            if fall is not None:
                tf = first(ts, np.asarray(fall(X), float), lambda t: float(np.asarray(fall(state(t)[:, None]))[0]))
            if tf is not None and (tc is None or tf <= tc):
                return 1, tf, state(tf)
            if tc is None:
                break
            if k == len(phases) - 1:
                return 0, tc, state(tc)
            k, t_start = k + 1, tc
            keep = ts > tc
            ts, X, same = np.concatenate([[tc], ts[keep]]), np.column_stack([state(tc), X[:, keep]]), True
        if solver.status == "finished":
            return 2, solver.t, solver.y
        i = -2 if len(ts) >= 2 else -1  # a phase's start, if it is the last sample before t1, among them
        prev = (ts[i], X[:, i], sol)


def simplest_phases(gamma):
    h = lambda X: X[2] - 2.0 * X[0]  # noqa: E731
    return (lambda t, x: simplest_rhs(t, x, gamma)), [(h, -1), (h, +1)], (lambda X: np.abs(X[0] - gamma) - 0.5 * np.pi)


def compass_phases(slope, c):
    """Freidovich et al. (5), with the 2x2 mass matrix inverted in closed form."""

    def rhs(t, x):
        q1, q2, w1, w2 = x
        s, k = np.sin(q1 - q2), -c["p2"] * np.cos(q1 - q2)
        r1 = c["p2"] * s * w2**2 + c["p4"] * np.sin(q1)
        r2 = -c["p2"] * s * w1**2 - c["p5"] * np.sin(q2)
        det = c["p1"] * c["p3"] - k * k
        return [w1, w2, (c["p3"] * r1 - k * r2) / det, (c["p1"] * r2 - k * r1) / det]

    cross = lambda X: X[1] - X[0]  # noqa: E731
    strike = lambda X: X[0] + X[1] + 2.0 * slope  # noqa: E731
    return rhs, [(cross, +1), (strike, -1)], (lambda X: np.abs(X[0] + slope) - 0.5 * np.pi)


def rimless_phases(alpha, slope, g, l):
    rhs = lambda t, x: [x[1], g / l * np.sin(x[0])]  # noqa: E731
    return rhs, [(lambda X: X[0] - (slope + alpha), +1)], (lambda X: (slope - alpha) - X[0])
