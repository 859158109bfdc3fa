"""A model's own vector field, guard, arming surfaces, reset, chart and lift, evaluated on balls.

The model's JAX functions are traced to jaxprs and read into SymPy expressions by the
reader of ``mechanics.symbolic`` (``to_sympy``): the equations are the model's, written
once, not a second copy. Their derivatives (Df, ∇h, DΔ, Dchart, Dlift) are taken
symbolically. Each list of expressions is compiled into a ``Program``: a straight-line
list of operations over its distinct subexpressions (common subexpressions shared), run
on any number type that has the arithmetic and the elementary functions: Arb balls
(``flint.arb``), where every operation returns a ball containing the exact result, and
truncated Taylor series with ball coefficients (``flint.arb_series``), the automatic
differentiation of ``taylor``.

Parameters enter as exact rationals: the proof is about the float64 parameter values the
model receives (``slope=0.009`` is the binary number nearest 0.009).

What the reader cannot read exactly (a branch such as ``jnp.where`` on the state, a linear
solve, a primitive without a rule) or what has no ball rule raises ``NotEvaluable`` with
the reason; ``prove`` reports it as ``not-proved``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NotEvaluable", "Program", "BallModel", "ball_model"]


class NotEvaluable(Exception):
    """The model's functions cannot be read into SymPy or evaluated on balls; ``args[0]`` says why."""


def _flint():
    import flint

    return flint


def _exact(value):
    """An exact ball for a SymPy number (rationals exactly; π and friends as balls)."""
    import sympy as sp

    fl = _flint()
    if value.is_Integer:
        return fl.arb(int(value))
    if value.is_Rational:
        return fl.arb(int(value.p)) / fl.arb(int(value.q))
    if value == sp.pi:
        return fl.arb.pi()
    if value == sp.E:
        return fl.arb.const_e()
    raise NotEvaluable(f"the constant {value} has no ball value")


_FUNCS = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "asin": "asin",
          "acos": "acos", "atan": "atan"}
_HYPERBOLIC = {"sinh", "cosh", "tanh"}


class Program:
    """Expressions ``exprs`` in the symbols ``inputs``, as a list of operations run on any ring.

    ``run(values)`` takes one value per input (arb balls or arb_series) and returns one value
    per expression; numbers are exact balls (rationals exactly, π as a ball).
    """

    def __init__(self, exprs, inputs):
        import sympy as sp

        self.inputs = tuple(inputs)
        self.ops: list[tuple] = []
        self._index: dict = {}
        for i, s in enumerate(self.inputs):
            self._index[s] = len(self.ops)
            self.ops.append(("in", i))
        self.outputs = [self._node(sp.sympify(e)) for e in exprs]

    def _node(self, e):
        import sympy as sp

        if e in self._index:
            return self._index[e]
        if e.free_symbols - set(self.inputs):
            raise NotEvaluable(f"the expression {e} has unknown symbols {sorted(map(str, e.free_symbols))}")
        if e.is_Number or e in (sp.pi, sp.E):
            op = ("const", _exact(e))
        elif e.is_Add:
            op = ("add", [self._node(a) for a in e.args])
        elif e.is_Mul:
            op = ("mul", [self._node(a) for a in e.args])
        elif e.is_Pow:
            base, ex = self._node(e.base), e.exp
            if ex.is_Integer:
                op = ("pow", base, int(ex))
            elif ex == sp.Rational(1, 2):
                op = ("fn", "sqrt", base)
            elif ex == sp.Rational(-1, 2):
                op = ("fn", "rsqrt", base)
            else:
                op = ("fn", "exp", self._node(ex * sp.log(e.base)))
        elif isinstance(e, sp.Function) and len(e.args) == 1:
            name = type(e).__name__
            if name in _FUNCS:
                op = ("fn", _FUNCS[name], self._node(e.args[0]))
            elif name in _HYPERBOLIC:
                return self._node(e.rewrite(sp.exp))
            else:
                raise NotEvaluable(f"the function {name} has no ball rule")
        else:
            raise NotEvaluable(f"the expression {type(e).__name__} ({e}) has no ball rule "
                               "(a branch, an absolute value or a special function of the state)")
        self._index[e] = len(self.ops)
        self.ops.append(op)
        return self._index[e]

    def _run_ops(self, values):
        vals = []
        for op in self.ops:
            kind = op[0]
            if kind == "in":
                v = values[op[1]]
            elif kind == "const":
                v = op[1]
            elif kind == "add":
                v = vals[op[1][0]]
                for a in op[1][1:]:
                    v = v + vals[a]
            elif kind == "mul":
                v = vals[op[1][0]]
                for a in op[1][1:]:
                    v = v * vals[a]
            elif kind == "pow":
                b, k = vals[op[1]], op[2]
                v = b ** k if k >= 0 else 1 / (b ** (-k))
            else:  # fn
                v = getattr(vals[op[2]], op[1])()
            vals.append(v)
        return vals

    def run(self, values):
        vals = self._run_ops(list(values))
        return [vals[i] for i in self.outputs]

    def __len__(self):
        return len(self.ops)


@dataclass(frozen=True)
class BallModel:
    """One model at one parameter value, as ball programs in the full state x (n) and section z (m).

    ``flow``: f(x) (n) then Df(x) (n·n, row by row); ``surfaces``: for each watched crossing in
    order (the arming crossings, then the guard) the value s(x), ṡ = ∇s·f and ∇s (n);
    ``reset``: Δ(x) (n) then DΔ(x) (n·n); ``chart``: c(x) (m) then Dc (m·n); ``lift``: ℓ(z) (n)
    then Dℓ (n·m); ``fall``: the fall surface (and its rate along f where it is smooth), or None
    where it cannot be evaluated on balls. ``directions``: +1 (UP) or −1 (DOWN) per
    surface.
    """

    n: int
    m: int
    flow: Program
    flow_only: Program
    surfaces: tuple
    directions: tuple
    reset: object  # Program or WalkerReset: run(x) -> [*Δ(x), *DΔ(x)]
    chart: Program
    lift: Program
    fall: Program | None
    state_names: tuple
    section_names: tuple
    operations: int
    start_not_fallen: bool = False  # fall(ℓ(z)) is a number ≤ 0, identically in z (exact, SymPy)


def _trace(fn, n_in, p, extra_rules=False):
    """fn(v, p) as a list of SymPy expressions in symbols v0.. (n_in), the parameters as exact numbers."""
    import jax
    import jax.numpy as jnp
    import sympy as sp

    from ..mechanics import symbolic

    vs = np.array([sp.Symbol(f"v{i}", real=True) for i in range(n_in)], dtype=object)
    leaves = jax.tree.leaves(p)
    psyms = [np.empty(np.shape(leaf), dtype=object) for leaf in leaves]
    subs = {}
    for k, (leaf, arr) in enumerate(zip(leaves, psyms)):
        vals = np.asarray(leaf, dtype=np.float64)
        for idx in np.ndindex(vals.shape):
            s = sp.Symbol(f"p{k}_{'_'.join(map(str, idx))}", real=True)
            arr[idx] = s
            v = float(vals[idx])
            if not np.isfinite(v):
                raise NotEvaluable(f"a non-finite parameter value {v}")
            subs[s] = sp.Rational(v)
    try:
        closed = symbolic._trace(fn, (jnp.zeros((n_in,)), p))
        if extra_rules:
            out = _read_with_abs(symbolic, closed, (vs, *psyms))
        else:
            out = symbolic._read(closed, (vs, *psyms))
    except symbolic.Declined as e:
        raise NotEvaluable(f"{getattr(fn, '__name__', 'a function')}: {e.args[0] if e.args else 'declined'}") from None
    except Exception as e:  # a trace that fails (shapes, Python control flow on values)
        raise NotEvaluable(f"{getattr(fn, '__name__', 'a function')} could not be traced: {e}") from None
    flat = [e for o in out for e in np.asarray(o, dtype=object).reshape(-1)]
    return [sp.sympify(e).subs(subs) for e in flat], list(vs)


def _read_with_abs(symbolic, closed, symbols):
    """The reader with ``abs`` read as SymPy's Abs (for the fall surface only, which is evaluated
    on balls, never differentiated or emitted as code)."""
    import sympy as sp

    return symbolic._read(closed, symbols, rules={"abs": symbolic._elementwise(sp.Abs)})


class _AbsProgram(Program):
    """A Program that also knows |·| on balls (the fall surface)."""

    def _node(self, e):
        import sympy as sp

        if isinstance(e, sp.Abs):
            if e in self._index:
                return self._index[e]
            op = ("fn", "__abs__", self._node(e.args[0]))
            self._index[e] = len(self.ops)
            self.ops.append(op)
            return self._index[e]
        return super()._node(e)


def _passive_walker(model):
    """For a model built from a ``mechanics.Walker`` without feedback or impulses: the same walker
    with its equations derived symbolically (q̈ = −M⁻¹(c + G) solved in closed form, D_e and J_c
    as expressions), whose functions the reader can read; else None (the model's own functions
    are read as they are)."""
    import dataclasses

    from ..mechanics.lagrangian import Flow
    from ..mechanics.walker import Reset

    flow, reset = model.system.flow, model.system.reset
    if not (isinstance(reset, Reset) and isinstance(flow, Flow)):
        return None
    if reset.impulse is not None or flow.control is not None:
        raise NotEvaluable("a walker with feedback control or impulses: the proof handles passive walkers")
    return dataclasses.replace(reset.walker, derivation="symbolic")


class WalkerReset:
    """Δ(x⁻) of a walker's plastic impact (``mechanics.impact``) on balls, with DΔ.

    With q_e = (q, 0, 0), D = D_e(q_e), J = J_c(q_e): the linear system
    [[D, −Jᵀ], [J, 0]] (q̇_e⁺, I) = (D q̇_e⁻, 0) is solved by Arb (an enclosure of the exact
    solution, or a refusal where the matrix is not provably invertible), and relabelled:
    q⁺ = r(q⁻), q̇⁺ = R(q⁻) q̇_e⁺[:n] with R = ∂r/∂q. Its derivative: with K and s the matrix and
    the solution, ∂s/∂q̇⁻ = K⁻¹ (D E; 0) (E the first n columns of I_N) and
    ∂s/∂q_k = K⁻¹ ((∂D/∂q_k) q̇_e⁻ − (∂K/∂q_k) s; 0); then ∂q̇⁺/∂q_k = (∂R/∂q_k) q̇_e⁺ + R ∂q̇_e⁺/∂q_k.
    ``run(x)`` returns ``[*x⁺, *DΔ]`` as the reset ``Program`` does.
    """

    def __init__(self, walker, params):
        import jax.numpy as jnp
        import sympy as sp

        n = walker.n
        self.n, self.N = n, n + 2

        def matrices(q, p):
            D, J = walker.impact_matrices(walker.extend(q), p)
            return jnp.concatenate([jnp.reshape(D, (-1,)), jnp.reshape(J, (-1,))])

        matrices.__name__ = "impact_matrices"
        mats, qs = _trace(matrices, n, params)
        self.c = (len(mats) - self.N**2) // self.N
        relabel = lambda q, p: walker.relabel(q, p)  # noqa: E731
        relabel.__name__ = "relabel"
        r, _ = _trace(relabel, n, params)
        R = [sp.diff(ri, qj) for ri in r for qj in qs]
        exprs = [*mats, *(sp.diff(e, qk) for qk in qs for e in mats), *r, *R,
                 *(sp.diff(e, qk) for qk in qs for e in R)]
        self.program = Program(exprs, qs)
        self.ops = len(self.program)

    def __len__(self):
        return self.ops

    def run(self, x):
        fl = _flint()
        n, N, c = self.n, self.N, self.c
        out = self.program.run(list(x[:n]))
        k = 0

        def take(rows, cols):
            nonlocal k
            M = fl.arb_mat(rows, cols, [fl.arb(v) for v in out[k:k + rows * cols]])
            k += rows * cols
            return M

        D, J = take(N, N), take(c, N)
        dD, dJ = [], []
        for _ in range(n):
            dD.append(take(N, N))
            dJ.append(take(c, N))
        r = [out[k + i] for i in range(n)]
        k += n
        R = take(n, n)
        dR = [take(n, n) for _ in range(n)]

        def kkt(D_, J_):
            return fl.arb_mat([[D_[i, j] for j in range(N)] + [-J_[j, i] for j in range(c)] for i in range(N)]
                              + [[J_[i, j] for j in range(N)] + [fl.arb(0)] * c for i in range(c)])

        K = kkt(D, J)
        qd = fl.arb_mat([[x[n + i]] for i in range(n)] + [[fl.arb(0)], [fl.arb(0)]])
        rhs = fl.arb_mat([[v] for v in (D * qd).entries()] + [[fl.arb(0)]] * c)
        def solve(b):  # Arb's preconditioned solve: far tighter than K⁻¹·b on a box
            try:
                return K.solve(b)
            except ZeroDivisionError:
                raise NotEvaluable("the impact matrix is not provably invertible on this box") from None

        s = solve(rhs)
        qde = fl.arb_mat([[s[i, 0]] for i in range(n)])
        x_plus = r + list((R * qde).entries())
        # derivatives of s: columns for q_k (k < n) and for q̇_j
        ds_dq = []
        for kq in range(n):
            dK = kkt(dD[kq], dJ[kq])
            top = dD[kq] * qd
            b = fl.arb_mat([[top[i, 0]] for i in range(N)] + [[fl.arb(0)]] * c) - dK * s
            ds_dq.append(solve(b))
        DE = fl.arb_mat([[D[i, j] for j in range(n)] for i in range(N)] + [[fl.arb(0)] * n] * c)
        ds_dqd = solve(DE)
        Dx = [[fl.arb(0)] * (2 * n) for _ in range(2 * n)]
        for i in range(n):
            for j in range(n):
                Dx[i][j] = R[i, j]
        for kq in range(n):
            dqde = fl.arb_mat([[ds_dq[kq][i, 0]] for i in range(n)])
            col = dR[kq] * qde + R * dqde
            for i in range(n):
                Dx[n + i][kq] = col[i, 0]
        Rd = R * fl.arb_mat([[ds_dqd[i, j] for j in range(n)] for i in range(n)])
        for i in range(n):
            for j in range(n):
                Dx[n + i][n + j] = Rd[i, j]
        return x_plus + [v for row in Dx for v in row]


_CACHE: dict = {}


def ball_model(model, params) -> BallModel:
    """The ``BallModel`` of ``model`` at validated ``params`` (cached per model and parameter values).

    Raises ``NotEvaluable`` with the reason where the model is not a one-domain system, or a
    function cannot be read into SymPy or evaluated on balls.
    """
    import sympy as sp

    from ..hybrid.system import HybridSystem

    system = model.system
    if not isinstance(system, HybridSystem):
        raise NotEvaluable(f"{model.name} is a {type(system).__name__}: the proof handles one-domain systems")
    key = (id(model), tuple((k, float(np.asarray(v))) for k, v in params.items()))
    if key in _CACHE and _CACHE[key][0] is model:
        return _CACHE[key][1]
    n, m = system.dim, model.section.dim
    guard = system.guard
    walker = _passive_walker(model)
    f, xs = _trace(system.flow if walker is None else walker.flow(), n, params)
    Df = [sp.diff(fi, xj) for fi in f for xj in xs]
    crossings = [(c.surface, c.direction) for c in guard.armed_after] + [(guard.surface, guard.direction)]
    surfaces = []
    for surface, _ in crossings:
        (s,), _ = _trace(surface, n, params)
        grad = [sp.diff(s, xj) for xj in xs]
        sdot = sum((g * fi for g, fi in zip(grad, f)), sp.Integer(0))
        surfaces.append(Program([s, sdot, *grad], xs))
    if walker is None:
        r, _ = _trace(system.reset, n, params)
        reset = Program([*r, *(sp.diff(ri, xj) for ri in r for xj in xs)], xs)
    else:
        reset = WalkerReset(walker, params)
    c, _ = _trace(model.section.chart, n, params)
    Dc = [sp.diff(ci, xj) for ci in c for xj in xs]
    lz, zs = _trace(model.section.lift, m, params)
    zs = zs[:m]
    Dl = [sp.diff(li, zj) for li in lz for zj in zs]
    fall, fall_on_lift = None, False
    if system.fall is not None:
        try:
            (fx,), _ = _trace(system.fall, n, params, extra_rules=True)
            if fx.has(sp.Abs):  # no rate: the fall is excluded where its enclosure is negative
                fall = _AbsProgram([fx], xs)
            else:  # with its rate ḟ = ∇f·f: also excluded where it starts ≤ 0 and decreases
                rate = sum((sp.diff(fx, xj) * fj for xj, fj in zip(xs, f)), sp.Integer(0))
                fall = Program([fx, rate], xs)
                on_lift = sp.simplify(fx.subs(dict(zip(xs, lz))))
                fall_on_lift = bool(on_lift.is_number and on_lift <= 0)
        except NotEvaluable:
            fall = None
    bm = BallModel(n=n, m=m, flow=Program([*f, *Df], xs), flow_only=Program(f, xs), surfaces=tuple(surfaces),
                   directions=tuple(int(d) for _, d in crossings), reset=reset,
                   chart=Program([*c, *Dc], xs), lift=Program([*lz, *Dl], zs), fall=fall,
                   state_names=tuple(system.state_names), section_names=tuple(model.section.names),
                   operations=0, start_not_fallen=fall_on_lift)
    object.__setattr__(bm, "operations", len(bm.flow) + sum(len(s) for s in bm.surfaces) + len(bm.reset))
    _CACHE[key] = (model, bm)
    return bm
