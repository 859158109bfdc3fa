"""Equations of motion derived symbolically (SymPy), emitted as small JAX functions.

The same energies as ``Lagrangian`` (T(q, q̇, p) quadratic in q̇, V(q, p)), written by
the user as JAX functions, are traced once to a jaxpr (``jax.make_jaxpr``) and the
jaxpr is read primitive by primitive into SymPy expressions (``to_sympy``). Then

    M_ij = ∂²T/∂q̇_i∂q̇_j,
    c_i  = Σ_jk Γ_ijk q̇_j q̇_k,   Γ_ijk = ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)   (Christoffel),
    G_i  = ∂V/∂q_i,

and the expressions, common subexpressions eliminated (``sympy.cse`` through
``sympy.lambdify(..., modules="jax", cse=True)``), become one JAX function of scalars.
For the compass gait this is its closed form: a handful of sines and products, where
the autodiff derivation (``PointKinetic.inertia_terms``) traces Jacobians and nested jvps.

Anything the reader does not know (a primitive outside ``_RULES``, a branch on a
coordinate, a kinetic energy that is not quadratic in q̇) *declines*: ``derive`` returns
None with the reason in a ``SymbolicFallbackWarning``, and ``Lagrangian`` uses the
autodiff derivation, which stays the reference (tests/test_symbolic.py compares both).

SymPy is imported at the first derivation, never by ``import gaitcycle``. A derivation
is looked up in memory by (energies, parameter structure), then on disk (the generated
code under ``GAITCYCLE_CACHE``/symbolic, keyed by the traced jaxprs, this module's source
and SymPy's version), and only then made. A kernel found in the disk cache
(``gaitcycle._kernels``) is not traced at all, so a warm process derives nothing, and a
process that traces a new kernel reads the code without importing SymPy.
"""

from __future__ import annotations

import json
import math
import operator
import os
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Declined", "Equations", "SymbolicFallbackWarning", "derive", "derive_jacobian", "to_sympy"]


class SymbolicFallbackWarning(UserWarning):
    """The symbolic derivation declined; the autodiff derivation is used instead."""


class Declined(Exception):
    """The jaxpr cannot be read into SymPy exactly; ``args[0]`` says why."""


# -- jaxpr -> SymPy -----------------------------------------------------------------------

def _sympy():
    import sympy

    return sympy


def _number(x):
    """An exact SymPy number for a float64/int/bool value (floats as exact binary rationals)."""
    sp = _sympy()
    if isinstance(x, (bool, np.bool_)):
        return sp.Integer(int(x))
    if isinstance(x, (int, np.integer)):
        return sp.Integer(int(x))
    x = float(x)
    if not math.isfinite(x):
        raise Declined(f"a non-finite constant {x!r}")
    return sp.Integer(int(x)) if x.is_integer() else sp.Rational(x)  # Rational(float) is exact


def _const(value) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind not in "biuf":
        raise Declined(f"a constant of dtype {a.dtype}")
    out = np.empty(a.shape, dtype=object)
    for idx in np.ndindex(a.shape):
        out[idx] = _number(a[idx].item())
    return out


def _obj(x) -> np.ndarray:
    return x if isinstance(x, np.ndarray) and x.dtype == object else np.asarray(x, dtype=object)


def _elementwise(fn):
    vec = np.vectorize(fn, otypes=[object])
    return lambda *xs, **_: [_obj(vec(*xs))]


def _is_number(a) -> bool:
    return all(getattr(v, "is_Number", False) for v in np.asarray(a, dtype=object).flat)


def _py(v):
    return int(v) if v.is_Integer else float(v)


def _concrete(fn, what):
    """A comparison: exact on numbers, declined on expressions."""

    def rule(*xs, **_):
        if not all(_is_number(x) for x in xs):
            raise Declined(f"{what} of a value that depends on the coordinates or parameters "
                           "(a branch such as jnp.where, abs, max or min is not smooth)")
        return [_const(np.vectorize(lambda *a: bool(fn(*map(_py, a))), otypes=[bool])(*xs))]

    return rule


def _div(x, y, **_):
    return [_obj(np.vectorize(lambda a, b: a / b, otypes=[object])(x, y))]


def _integer_pow(x, *, y, **_):
    return [_obj(np.vectorize(lambda a: a ** int(y), otypes=[object])(x))]


def _broadcast_in_dim(x, *dyn, shape, broadcast_dimensions, **_):
    if dyn:
        raise Declined("broadcast_in_dim with dynamic shapes")
    tmp = [1] * len(shape)
    for i, d in enumerate(broadcast_dimensions):
        tmp[d] = x.shape[i]
    return [np.broadcast_to(x.reshape(tmp), tuple(shape)).copy()]


def _reshape(x, *dyn, new_sizes, dimensions=None, **_):
    if dyn or dimensions is not None:
        raise Declined("reshape with dynamic shapes or a transposition")
    return [x.reshape(tuple(new_sizes))]


def _slice(x, *, start_indices, limit_indices, strides=None, **_):
    strides = strides or (1,) * len(start_indices)
    return [x[tuple(slice(s, l, st) for s, l, st in zip(start_indices, limit_indices, strides))].copy()]


def _dynamic_slice(x, *starts, slice_sizes, **_):
    idx = []
    for s, size, dim in zip(starts, slice_sizes, x.shape):
        if not _is_number(s):
            raise Declined("dynamic_slice at an index that depends on the coordinates or parameters")
        s = int(np.asarray(s, dtype=object).item())
        s = min(max(s, 0), dim - size)  # XLA clamps the start into range
        idx.append(slice(s, s + size))
    return [x[tuple(idx)].copy()]


def _squeeze(x, *, dimensions, **_):
    return [_obj(np.squeeze(x, axis=tuple(dimensions)))]


def _concatenate(*xs, dimension, **_):
    return [np.concatenate(xs, axis=dimension)]


def _stack(*xs, axis, **_):
    return [np.stack(xs, axis=axis)]


def _transpose(x, *, permutation, **_):
    return [np.transpose(x, permutation).copy()]


def _reduce_sum(x, *, axes, **_):
    out = x
    for ax in sorted(axes, reverse=True):
        out = _obj(np.sum(out, axis=ax))
    return [_obj(out)]


def _dot_general(x, y, *, dimension_numbers, **_):
    (lc, rc), (lb, rb) = dimension_numbers
    lf = [d for d in range(x.ndim) if d not in lc and d not in lb]
    rf = [d for d in range(y.ndim) if d not in rc and d not in rb]
    xt = np.transpose(x, [*lb, *lf, *lc])
    yt = np.transpose(y, [*rb, *rc, *rf])
    bshape = xt.shape[: len(lb)]
    k = len(lc)
    out = np.empty(bshape + xt.shape[len(lb): len(lb) + len(lf)] + yt.shape[len(rb) + k:], dtype=object)
    for b in np.ndindex(bshape):
        xb, yb = xt[b], yt[b]
        lfs, rfs = xb.shape[: len(lf)], yb.shape[k:]
        for i in np.ndindex(lfs):
            for j in np.ndindex(rfs):
                terms = (xb[i + c] * yb[c + j] for c in np.ndindex(xb.shape[len(lf):]))
                out[b + i + j] = sum(terms, _number(0))
    return [out]


def _convert(x, *, new_dtype, **_):
    kind = np.dtype(new_dtype).kind
    if kind == "f":
        return [x.copy()]
    if _is_number(x):  # integer or boolean conversion of numbers: truncation, as XLA
        return [_const(np.vectorize(_py, otypes=[float])(x).astype(new_dtype))]
    raise Declined(f"a conversion of a symbolic value to {np.dtype(new_dtype)}")


def _iota(*dyn, dtype, shape, dimension, **_):
    idx = np.indices(tuple(shape))[dimension]
    return [_const(idx)]


def _select_n(pred, *cases, **_):
    if not _is_number(pred):
        raise Declined("select_n (jnp.where) on a condition that depends on the coordinates or parameters")
    which = np.vectorize(lambda v: int(v), otypes=[int])(pred)
    cases = np.broadcast_arrays(*cases)
    out = np.empty(cases[0].shape, dtype=object)
    for idx in np.ndindex(out.shape):
        out[idx] = cases[which[idx] if which.ndim else int(which)][idx]
    return [out]


def _identity(x, **_):
    return [x.copy()]


def _rules() -> dict[str, Callable]:
    sp = _sympy()
    return {
        "add": _elementwise(operator.add), "sub": _elementwise(operator.sub), "mul": _elementwise(operator.mul),
        "div": _div, "neg": _elementwise(operator.neg), "pow": _elementwise(operator.pow),
        "integer_pow": _integer_pow, "square": _elementwise(lambda a: a**2),
        "sqrt": _elementwise(sp.sqrt), "rsqrt": _elementwise(lambda a: 1 / sp.sqrt(a)),
        "sin": _elementwise(sp.sin), "cos": _elementwise(sp.cos), "tan": _elementwise(sp.tan),
        "asin": _elementwise(sp.asin), "acos": _elementwise(sp.acos), "atan": _elementwise(sp.atan),
        "sinh": _elementwise(sp.sinh), "cosh": _elementwise(sp.cosh), "tanh": _elementwise(sp.tanh),
        "exp": _elementwise(sp.exp), "log": _elementwise(sp.log),
        "log1p": _elementwise(lambda a: sp.log(1 + a)), "expm1": _elementwise(lambda a: sp.exp(a) - 1),
        "atan2": _elementwise(sp.atan2),
        "broadcast_in_dim": _broadcast_in_dim, "reshape": _reshape, "squeeze": _squeeze,
        "slice": _slice, "dynamic_slice": _dynamic_slice, "concatenate": _concatenate, "stack": _stack,
        "transpose": _transpose, "reduce_sum": _reduce_sum, "dot_general": _dot_general,
        "convert_element_type": _convert, "copy": _identity, "copy_p": _identity,
        "iota": _iota, "select_n": _select_n,
        "eq": _concrete(operator.eq, "a comparison"), "ne": _concrete(operator.ne, "a comparison"),
        "lt": _concrete(operator.lt, "a comparison"), "le": _concrete(operator.le, "a comparison"),
        "gt": _concrete(operator.gt, "a comparison"), "ge": _concrete(operator.ge, "a comparison"),
    }


_RULE_TABLE: dict[str, Callable] = {}
# call-like primitives whose body is read in place (jnp functions wrapped in jit; the primal
# of a custom_jvp function, which is the same function)
_CALLS = {"pjit": "jaxpr", "jit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "remat": "jaxpr", "checkpoint": "jaxpr"}


def _eval_jaxpr(jaxpr, consts, args, rules=None):
    """Read ``jaxpr`` on SymPy object arrays ``args``. ``rules``: primitive rules beside the
    library's own (a caller reading for another purpose, e.g. ``abs`` on a fall surface that is
    evaluated on balls and never differentiated); they apply inside nested calls too."""
    import jax.extend.core as jc

    if not _RULE_TABLE:
        _RULE_TABLE.update(_rules())
    table = {**_RULE_TABLE, **rules} if rules else _RULE_TABLE
    env = {}

    def read(v):
        if isinstance(v, jc.Literal):
            return _const(v.val)
        return env[v]

    for v, c in zip(jaxpr.constvars, consts):
        env[v] = c if isinstance(c, np.ndarray) and c.dtype == object else _const(c)
    for v, a in zip(jaxpr.invars, args):
        env[v] = a
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        invals = [read(v) for v in eqn.invars]
        if name in _CALLS:
            inner = eqn.params[_CALLS[name]]
            inner_jaxpr = getattr(inner, "jaxpr", inner)
            outs = _eval_jaxpr(inner_jaxpr, getattr(inner, "consts", ()), invals, rules)
        elif name in table:
            outs = table[name](*invals, **eqn.params)
        elif invals and all(_is_number(x) for x in invals):
            outs = _fold(eqn, invals)
        else:
            raise Declined(f"the primitive {name!r} has no symbolic rule")
        for v, o in zip(eqn.outvars, outs):
            if not isinstance(v, jc.DropVar):
                o = _obj(o)
                if tuple(o.shape) != tuple(v.aval.shape):
                    raise Declined(f"internal: {name} gave shape {o.shape}, expected {v.aval.shape}")
                env[v] = o
    return [read(v) for v in jaxpr.outvars]


def _fold(eqn, invals):
    """A primitive without a rule on numbers only (e.g. max in relu(2.0)): evaluated by JAX itself."""
    args = [np.vectorize(_py, otypes=[object])(x).astype(v.aval.dtype) for x, v in zip(invals, eqn.invars)]
    with jax.ensure_compile_time_eval():
        outs = eqn.primitive.bind(*args, **eqn.params)
    outs = outs if eqn.primitive.multiple_results else [outs]
    return [_const(np.asarray(o)) for o in outs]


def to_sympy(fn: Callable, args: tuple, symbols: tuple) -> list[np.ndarray]:
    """``fn(*args)`` as SymPy expressions: object arrays, one per output leaf.

    ``args`` are example arguments (arrays or pytrees of arrays; only shapes and dtypes are
    read), ``symbols`` the same pytrees with an object array of SymPy symbols (or numbers)
    in place of each leaf. Raises ``Declined`` with the reason when a primitive has no rule.
    """
    return _read(_trace(fn, args), symbols)


def _trace(fn, args):
    specs = jax.tree.map(lambda a: jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a)), args)
    return jax.make_jaxpr(fn)(*specs)


def _read(closed, symbols, rules=None):
    flat_syms = [_obj(s) for s in jax.tree.leaves(symbols, is_leaf=lambda s: isinstance(s, np.ndarray))]
    return _eval_jaxpr(closed.jaxpr, closed.consts, flat_syms, rules)


# -- generated code on disk --------------------------------------------------------------
# The derivation depends only on the traced jaxprs (their text, literals and constants), this
# module's source and SymPy's version; the generated code is kept under that key, so a process
# that must trace a kernel again (a new shape, a new command) neither imports SymPy nor derives.

def _jaxpr_digest(h, closed):
    import jax.extend.core as jc

    h.update(str(closed.jaxpr).encode())
    for c in closed.consts:
        h.update(np.asarray(c).tobytes())

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            for v in eqn.invars:
                if isinstance(v, jc.Literal):  # the text rounds long literals; their bytes do not
                    h.update(np.asarray(v.val).tobytes())
            for val in eqn.params.values():
                for sub in (val if isinstance(val, (tuple, list)) else (val,)):
                    if isinstance(sub, jc.ClosedJaxpr):
                        _jaxpr_digest(h, sub)
                    elif isinstance(sub, jc.Jaxpr):
                        walk(sub)

    walk(closed.jaxpr)


def _disk_path(kind, closed_jaxprs, extra):
    import hashlib
    import importlib.metadata

    from .._config import cache_dir

    root = cache_dir()
    if root is None:
        return None
    h = hashlib.sha256()
    try:
        h.update(Path(__file__).read_bytes())
        h.update(importlib.metadata.version("sympy").encode())
    except (OSError, importlib.metadata.PackageNotFoundError):
        return None
    h.update(repr((kind, extra)).encode())
    for closed in closed_jaxprs:
        _jaxpr_digest(h, closed)
    return root / "symbolic" / f"{h.hexdigest()[:32]}.json"


def _load(path):
    if path is None or not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _store(path, record):
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(record))
        tmp.replace(path)
    except OSError:  # a read-only cache: derive again next time
        pass


def _on_disk(path, derive_sources):
    """The record at ``path`` (sources, or the reason it declined), else derived and stored."""
    record = _load(path)
    if record is None:
        try:
            record = derive_sources()
        except Declined as e:
            record = {"declined": e.args[0] if e.args else "declined"}
        _store(path, record)
    if "declined" in record:
        raise Declined(record["declined"])
    return record


_NAMESPACE: dict = {}


def _compile(source):
    """The function defined by generated ``source``, with jax.numpy's names (as lambdify's "jax")."""
    if not _NAMESPACE:
        _NAMESPACE.update({k: getattr(jnp, k) for k in dir(jnp) if not k.startswith("_")})
    ns = dict(_NAMESPACE)
    exec(compile(source, "<gaitcycle.mechanics.symbolic>", "exec"), ns)
    return ns["_lambdifygenerated"]


# -- equations of motion ----------------------------------------------------------------

@dataclass(frozen=True)
class Equations:
    """Generated JAX functions of one Lagrangian and one parameter structure.

    ``mass_and_forces(q, qdot, p) -> (M, f)`` with f = c + G (when derived with
    ``forces``), ``mass_matrix(q, p) -> M``; ``source`` is the generated Python text.
    """

    n: int
    forces: bool
    fn: Callable          # scalars (q, q̇, p leaves) -> [M upper triangle row by row, *f]
    source: str
    solved: Callable | None = None   # scalars (q, q̇, p leaves) -> q̈ = −M⁻¹ f, solved symbolically
    solved_source: str = ""

    def _call(self, q, qdot, p, fn=None):
        leaves = [jnp.reshape(leaf, (-1,)) for leaf in jax.tree.leaves(p)]
        args = [q[i] for i in range(self.n)] + [qdot[i] for i in range(self.n)]
        args += [leaf[k] for leaf in leaves for k in range(leaf.shape[0])]
        return (fn or self.fn)(*args)

    def accelerations(self, q, qdot, p):
        """q̈ = −M⁻¹ (c + G), the solve written out symbolically (LDLᵀ, no square roots)."""
        dtype = jnp.result_type(q, float)
        return jnp.stack([jnp.broadcast_to(jnp.asarray(v, dtype), ()) for v in self._call(q, qdot, p, self.solved)])

    def _split(self, out, dtype):
        n = self.n
        tri, f = out[: n * (n + 1) // 2], out[n * (n + 1) // 2:]
        rows, k = [[None] * n for _ in range(n)], 0
        for i in range(n):
            for j in range(i, n):
                rows[i][j] = rows[j][i] = jnp.broadcast_to(jnp.asarray(tri[k], dtype), ())
                k += 1
        M = jnp.stack([jnp.stack(r) for r in rows])
        return M, (jnp.stack([jnp.broadcast_to(jnp.asarray(v, dtype), ()) for v in f]) if f else None)

    def mass_and_forces(self, q, qdot, p):
        if not self.forces:
            raise ValueError("these Equations were derived without the forces (forces=False)")
        return self._split(self._call(q, qdot, p), jnp.result_type(q, float))

    def mass_matrix(self, q, p):
        return self._split(self._call(q, jnp.zeros_like(q), p), jnp.result_type(q, float))[0]


@dataclass(frozen=True)
class Jacobian:
    """A generated function ``(x, p) -> ∂point/∂x`` (shape (k, N)) of a point ``point(x, p)``."""

    shape: tuple
    fn: Callable
    source: str

    def __call__(self, x, p):
        leaves = [jnp.reshape(leaf, (-1,)) for leaf in jax.tree.leaves(p)]
        args = [x[i] for i in range(x.shape[0])] + [leaf[k] for leaf in leaves for k in range(leaf.shape[0])]
        out = self.fn(*args)
        dtype = jnp.result_type(x, float)
        return jnp.reshape(jnp.stack([jnp.broadcast_to(jnp.asarray(v, dtype), ()) for v in out]), self.shape)


SOLVE_MAX = 3  # up to this n, q̈ = −M⁻¹ f is also written out symbolically (``Equations.accelerations``)
_LOCK = threading.RLock()
_CACHE: dict = {}
_WARNED: set = set()


def _param_symbols(p):
    sp = _sympy()
    leaves, treedef = jax.tree.flatten(p)
    syms, flat, k = [], [], 0
    for leaf in leaves:
        if jnp.result_type(leaf).kind not in "biuf":
            raise Declined(f"a parameter leaf of dtype {jnp.result_type(leaf)}")
        shape = jnp.shape(leaf)
        arr = np.empty(shape, dtype=object)
        for idx in np.ndindex(shape):
            arr[idx] = sp.Symbol(f"p{k}", real=True)
            flat.append(arr[idx])
            k += 1
        syms.append(arr)
    return jax.tree.unflatten(treedef, syms), flat, treedef


def _vector(prefix, n):
    sp = _sympy()
    return np.array([sp.Symbol(f"{prefix}{i}", real=True) for i in range(n)], dtype=object)


def _spec_key(p):
    leaves, treedef = jax.tree.flatten(p)
    return treedef, tuple((jnp.shape(a), str(jnp.result_type(a))) for a in leaves)


def _identity_key(obj):
    try:
        hash(obj)
        return obj
    except TypeError:
        return ("id", id(obj))


def _cached(key, build, keep):
    with _LOCK:
        if key in _CACHE:
            return _CACHE[key][0]
        try:
            value = build()
        except Declined as e:
            value = None
            reason = e.args[0] if e.args else "declined"
            if reason not in _WARNED:
                _WARNED.add(reason)
                warnings.warn(f"gaitcycle: the symbolic derivation declined ({reason}); "
                              "the equations are derived by autodiff instead", SymbolicFallbackWarning, stacklevel=4)
        _CACHE[key] = (value, keep)  # keep: the objects whose id is in the key stay alive
        return value


_PRINTER = []


def _printer():
    """SymPy's JAX printer, but 1/x for x**-1: the NumPy printers write negative integer powers
    as float powers (x**(-1.0)), which JAX lowers to pow = exp(y log x), ~10x a division."""
    if not _PRINTER:
        from sympy.printing.numpy import JaxPrinter

        class Printer(JaxPrinter):
            def _print_Pow(self, expr, rational=False):
                if expr.exp.is_Integer and expr.exp < 0:
                    base = _sympy().Pow(expr.base, -expr.exp)
                    return f"(1/{self.parenthesize(base, 100)})"
                return super()._print_Pow(expr, rational=rational)

        _PRINTER.append(Printer({"fully_qualified_modules": False, "inline": True, "allow_unknown_functions": True,
                                 "user_functions": {}}))
    return _PRINTER[0]


def _lambdify(args, exprs):
    sp = _sympy()
    import inspect

    fn = sp.lambdify(args, exprs, modules="jax", printer=_printer(), cse=True, docstring_limit=0)
    return inspect.getsource(fn)


def _reduce_trig(expr, qs):
    """Expanded, with sin(q)^k = sin(q)^(k mod 2) (1 − cos(q)^2)^(k div 2): the polynomial in
    sin q_i, cos q_i reduced modulo sin² + cos² = 1 (an identity, so exact), which folds the
    constant entries of M (a point's |∂r/∂q|² = l²) into constants."""
    sp = _sympy()
    expr = sp.expand(expr)
    for qi in qs:
        s, c = sp.sin(qi), sp.cos(qi)
        expr = expr.replace(lambda e: e.is_Pow and e.base == s and e.exp.is_Integer and e.exp >= 2,
                            lambda e: s ** (int(e.exp) % 2) * (1 - c**2) ** (int(e.exp) // 2))
    return sp.expand(expr)


TRIGSIMP_MAX_OPS = 400  # entries of M up to this many operations are trig-simplified


def _simplify(expr):
    """``sympy.trigsimp`` (exact identities: sin a sin b + cos a cos b = cos(a − b), ...) for
    entries small enough that it is quick; a point's |∂r/∂q_i · ∂r/∂q_j| becomes the cosine of
    a relative angle, as in the closed forms, and c, differentiated from M, follows."""
    sp = _sympy()
    if not expr.has(sp.sin, sp.cos) or sp.count_ops(expr) > TRIGSIMP_MAX_OPS:
        return expr
    return sp.trigsimp(sp.factor_terms(expr))


def derive(kinetic: Callable, potential: Callable, n: int, q, p, *, forces: bool = True) -> Equations | None:
    """M, c + G of T = ``kinetic(q, qdot, p)``, V = ``potential(q, p)`` as generated JAX code
    (only M with ``forces=False``), or None (after a ``SymbolicFallbackWarning``) where the
    derivation declines. ``q`` and ``p`` are examples of the arguments (only their shapes
    and dtypes are read)."""
    treedef, shapes = _spec_key(p)
    key = ("equations", _identity_key(kinetic), _identity_key(potential), n, forces, treedef, shapes)
    return _cached(key, lambda: _derive(kinetic, potential, n, p, forces), (kinetic, potential))


def _derive(kinetic, potential, n, p, forces):
    q = jnp.zeros((n,), float)
    cT, cV = _trace(kinetic, (q, q, p)), _trace(potential, (q, p))
    path = _disk_path("equations", (cT, cV), (n, forces, str(jax.tree.structure(p))))
    rec = _on_disk(path, lambda: _equation_sources(cT, cV, n, p, forces))
    solved = rec.get("solved")
    return Equations(n, forces, _compile(rec["source"]), rec["source"],
                     None if solved is None else _compile(solved), solved or "")


def _equation_sources(cT, cV, n, p, forces):
    sp = _sympy()
    qs, dqs = _vector("q", n), _vector("dq", n)
    psym, pflat, _ = _param_symbols(p)
    (T,) = _read(cT, (qs, dqs, psym))
    (V,) = _read(cV, (qs, psym))
    if T.shape != () or V.shape != ():
        raise Declined(f"the energies must be scalars, got shapes {T.shape} and {V.shape}")
    T, V = T.item(), V.item()
    zero = {d: 0 for d in dqs}
    dT = [sp.diff(T, d) for d in dqs]
    M = [[sp.diff(dT[i], dqs[j]) for j in range(n)] for i in range(n)]
    if any(M[i][j].has(*dqs) for i in range(n) for j in range(n)) or any(
            sp.expand(t.subs(zero)) != 0 for t in dT):
        raise Declined("the kinetic energy is not a quadratic form in the velocities")
    M = [[_simplify(_reduce_trig(M[i][j], qs)) if j >= i else None for j in range(n)] for i in range(n)]
    M = [[M[min(i, j)][max(i, j)] for j in range(n)] for i in range(n)]
    tri = [M[i][j] for i in range(n) for j in range(i, n)]
    args = [*qs, *dqs, *pflat]
    if not forces:
        return {"source": _lambdify(args, tri)}
    dM = [[[sp.diff(M[i][j], qs[k]) for k in range(n)] for j in range(n)] for i in range(n)]
    c = []
    for i in range(n):
        ci = 0
        for j in range(n):
            for k in range(j, n):
                g = dM[i][j][k] + dM[i][k][j] - dM[j][k][i]  # 2 Γ_ijk
                ci += (g / 2 if j == k else g) * dqs[j] * dqs[k]
        c.append(ci)
    f = [_reduce_trig(c[i] + sp.diff(V, qs[i]), qs) for i in range(n)]
    record = {"source": _lambdify(args, tri + f)}
    if n <= SOLVE_MAX:
        A = sp.Matrix(n, n, lambda i, j: M[min(i, j)][max(i, j)])
        record["solved"] = _lambdify(args, list(A.LDLsolve(-sp.Matrix(f))))
    return record


def derive_jacobian(point: Callable, x, p) -> Jacobian | None:
    """∂point/∂x of ``point(x, p)`` as generated JAX code, or None where it declines."""
    treedef, shapes = _spec_key(p)
    key = ("jacobian", _identity_key(point), jnp.shape(x), treedef, shapes)
    return _cached(key, lambda: _derive_jacobian(point, x, p), (point,))


def _derive_jacobian(point, x, p):
    N = jnp.shape(x)[0]
    closed = _trace(point, (jnp.zeros((N,), float), p))
    path = _disk_path("jacobian", (closed,), (N, str(jax.tree.structure(p))))
    rec = _on_disk(path, lambda: _jacobian_source(closed, N, p))
    return Jacobian(tuple(rec["shape"]), _compile(rec["source"]), rec["source"])


def _jacobian_source(closed, N, p):
    sp = _sympy()
    xs = _vector("x", N)
    psym, pflat, _ = _param_symbols(p)
    (r,) = _read(closed, (xs, psym))
    J = [sp.diff(r_k, x_i) for r_k in r.reshape(-1) for x_i in xs]
    return {"source": _lambdify([*xs, *pflat], J), "shape": [*r.shape, N]}
