"""A stride loop's ``jvp``, its loop started with the tangents it will carry written out.

A stride is one ``lax.while_loop``. Its jvp rule finds which carries take a tangent by
transforming the loop's body until the answer stops changing, and under ``jacfwd`` (a ``vmap``
of that jvp) the batching rule finds which carries are batched the same way: each pass is a
trace of the whole step, the most expensive part of tracing a stride's Jacobian. The carries
that take a tangent are known from the loop itself (the state, time, the stages; not the step-size
controller, which runs under ``stop_gradient``): :func:`primed_jvp` gives the stride a
``jax.custom_jvp`` whose rule starts the loop with those carries' tangents written out, zeros
included, and batched like the arguments' (:func:`with_tangent`), so that each rule finds its
answer in one pass. The values are those of the plain jvp, to the bit: a written-out zero tangent
enters the same arithmetic as a symbolic one, and the compiled program is the same.

A carry named for priming that would take no tangent costs run time (its tangent is carried and
computed on every step); one left out costs a pass of tracing; neither changes a value.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

_ZERO = jax.custom_derivatives.SymbolicZero


@jax.custom_jvp
def with_tangent(a, v):
    """``a`` (an array of floats) itself; under ``jvp`` its tangent is written out even where it
    does not depend on ``v`` (zeros), and batched like ``v``'s tangents (under ``jacfwd``)."""
    del v
    return a


@functools.partial(with_tangent.defjvp, symbolic_zeros=True)
def _with_tangent_jvp(primals, tangents):
    a, _ = primals
    a_dot, v_dot = tangents
    # 0.0 exactly, batched like the tangents: the sum of an empty slice of them
    nought = sum((jnp.ravel(t)[:0].sum() for t in jax.tree.leaves(v_dot) if not isinstance(t, _ZERO)),
                 jnp.zeros((), jnp.float64))
    return a, jnp.zeros_like(a) + nought.astype(a.dtype) if isinstance(a_dot, _ZERO) else a_dot


def _inexact(a) -> bool:
    return jnp.issubdtype(jnp.result_type(a), jnp.inexact)


def flat(operands):
    """The array leaves of ``operands`` (a pytree) as a flat list, and the function that rebuilds
    ``operands`` from such a list (a ``custom_jvp`` or ``custom_vmap`` takes flat arrays)."""
    dyn, static = eqx.partition(operands, eqx.is_array)
    leaves, tree = jax.tree.flatten(dyn)
    return leaves, lambda args: eqx.combine(jax.tree.unflatten(tree, list(args)), static)


def primed_jvp(run: Callable, args: Sequence, taking: Callable[[list[int]], Sequence[str]], primal: Callable | None = None):
    """``run(*args)``, differentiated with the loop primed.

    ``run(*args, prime=None)`` runs a stride loop whose carry is a dict, mapped by ``prime`` (when
    given) before the loop starts; ``args`` are arrays. ``taking(live)``: the carries that take a
    tangent when the arguments at positions ``live`` are differentiated. ``primal`` (default
    ``run``): what runs undifferentiated, e.g. a ``custom_vmap`` of it; the rule runs ``run``.
    Symbolic zeros keep the arguments that are not differentiated without tangents.
    """
    stride = jax.custom_jvp(primal if primal is not None else (lambda *a: run(*a)))

    @functools.partial(stride.defjvp, symbolic_zeros=True)
    def _jvp(primals, tangents):
        live = [i for i, t in enumerate(tangents) if not isinstance(t, _ZERO)]
        keys = tuple(taking(live))

        def moved(*v):
            a = list(primals)
            for i, vi in zip(live, v):
                a[i] = vi

            def prime(c):
                def written(leaf):
                    return with_tangent(leaf, v) if _inexact(leaf) else leaf
                return {k: jax.tree.map(written, c[k]) if k in keys else c[k] for k in c}

            return run(*a, prime=prime)

        return jax.jvp(moved, tuple(primals[i] for i in live), tuple(tangents[i] for i in live))

    return stride(*args)
