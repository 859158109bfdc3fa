"""Multi-stride simulation with dense trajectories, for plots, animations and fall reports."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit, prefetch
from ..errors import ComputationError, UsageError
from ..hybrid.integrate import DEFAULT_INTEGRATOR, AbstractIntegrator, StrideStatus, check_integrator, fell_on_entry
from ..hybrid.system import HybridSystem, MultiDomainSystem

__all__ = ["Walk", "simulate", "simulate_system"]


@dataclass(frozen=True)
class Walk:
    """A simulated walk.

    ``strike_times``: absolute times of the strikes; ``post_impact``: the state after
    each strike (row 0 is the start). ``t``, ``x``: dense samples of the whole walk
    (time increasing; the state jumps at strikes). ``fell_at``: index of the stride in
    which the walk ended without a strike (None if all ``steps`` strides completed),
    with ``reason`` (text for people) and ``fall_status`` (the ``StrideStatus`` of that
    stride, None if none: for code, which never reads ``reason``).

    With several domains (``MultiDomainSystem``) the samples of every domain are kept in
    order: ``domain`` is each sample's domain index, ``x`` holds each sample's state in its
    own domain's coordinates, padded with NaN to the largest domain dimension (``in_domain``
    gives one domain's samples unpadded), ``pre_impact`` the last domain's state before its
    event, and ``events`` lists every event as ``(time, stride, domain, label)``, the intermediate
    ones included. For one domain, ``domain`` is all zeros and ``events`` lists the strikes.
    ``domain_state_names`` names each domain's coordinates; ``model`` and ``params`` are the
    model's name and the full parameter set when the walk came from ``simulate(model, ...)``.
    """

    strike_times: np.ndarray
    post_impact: np.ndarray
    pre_impact: np.ndarray
    t: np.ndarray
    x: np.ndarray
    stride_index: np.ndarray
    fell_at: int | None
    reason: str
    fall_status: StrideStatus | None = None
    domain: np.ndarray | None = None
    events: tuple = ()
    domain_names: tuple[str, ...] = ()
    domain_dims: tuple[int, ...] = ()
    domain_state_names: tuple[tuple[str, ...], ...] = ()
    model: str = ""
    params: dict = dataclasses.field(default_factory=dict)

    def truncated(self, strides: int, *, reason: str, fell_at: int | None = None) -> "Walk":
        """The walk's first ``strides`` strides (their samples, impacts and events), ending with
        ``reason``; ``fell_at`` is the stride it ended in (None: it did not end early)."""
        keep = self.stride_index < strides
        return dataclasses.replace(
            self, strike_times=self.strike_times[:strides], post_impact=self.post_impact[: strides + 1],
            pre_impact=self.pre_impact[:strides], t=self.t[keep], x=self.x[keep], stride_index=self.stride_index[keep],
            domain=None if self.domain is None else self.domain[keep],
            events=tuple(e for e in self.events if e[1] < strides), fell_at=fell_at, reason=reason)

    def in_domain(self, j: int):
        """``(t, x, stride_index)`` of the samples in domain j, x in that domain's own coordinates."""
        sel = (self.domain if self.domain is not None else np.zeros(self.t.shape, int)) == j
        n = self.domain_dims[j] if self.domain_dims else self.x.shape[1]
        return self.t[sel], self.x[sel, :n], self.stride_index[sel]

    def to_frame(self):
        """The walk as a tidy ``pandas.DataFrame``: one row per sample, columns ``t``, ``stride``,
        ``domain`` (the domain's name) and the named state coordinates, each in its own domain's
        coordinates (NaN where the sample's domain does not have it). ``frame.attrs`` holds the
        model, the parameters and the strikes' times. (pandas is imported here, on first use.)"""
        import pandas as pd

        names = self.domain_state_names or (tuple(f"x{i}" for i in range(self.x.shape[1])),)
        dom = self.domain if self.domain is not None else np.zeros(self.t.shape, int)
        cols = {"t": np.asarray(self.t, float), "stride": np.asarray(self.stride_index, int),
                "domain": pd.Categorical.from_codes(dom.astype(int), list(self.domain_names or ("stride",)))}
        for n in dict.fromkeys(n for ns in names for n in ns):  # the union, in the order the domains give them
            col = np.full(self.t.shape, np.nan)
            for j, ns in enumerate(names):
                if n in ns:
                    sel = dom == j
                    col[sel] = self.x[sel, ns.index(n)]
            cols[n] = col
        frame = pd.DataFrame(cols)
        frame.attrs.update(model=self.model, params=dict(self.params), strike_times=self.strike_times.tolist(),
                           fell_at=self.fell_at, reason=self.reason)
        return frame

    @property
    def fell(self) -> bool:
        return self.fell_at is not None

    @property
    def steps(self) -> int:
        return len(self.strike_times)


_PART = 7  # leaves of one domain's part: t, x_minus, x_plus, status, sample times, samples, valid


def _dense_kernel(system, integ, n, x0, p):
    """One stride with n dense samples per phase, flat for ``disk_jit``: for each domain in turn,
    ``t, x_minus, x_plus, status, sample times, samples, valid`` (a domain after a failed one
    starts from NaN and means nothing)."""
    out, x = [], x0
    for d in system.domains:
        t, x_minus, status, (ts, xs, valid) = integ.flow_to_guard(d, x, p, n)
        t, x_minus, status, fallen = fell_on_entry(d, x, p, t, x_minus, status)  # the rule of ``around``
        x_next = d.jump(x_minus, p)
        out += [t, x_minus, x_next, status, ts, xs, valid & ~fallen]
        x = jnp.where(status == StrideStatus.STRIKE, x_next, jnp.nan)
    return tuple(out)


def _dense_stride(system, x0, p, integ, n):
    """``_dense_kernel`` compiled once per system, integrator kind and n (kept on disk: a warm
    process neither traces nor compiles it), as ``(t, x_minus, x_plus, status, (ts, xs, valid))``
    per domain."""
    flat = disk_jit(_dense_kernel, (system, integ, n), (x0, p))
    return [(*flat[i:i + 4], tuple(flat[i + 4:i + _PART])) for i in range(0, len(flat), _PART)]


def prefetch_simulate(model, params=None, *, integrator: AbstractIntegrator | None = None,
                      samples_per_phase: int = 60) -> None:
    """Start compiling ``simulate``'s stride program for ``model`` on the second core
    (``_kernels.prefetch``), for a caller that finds the gait it walks first. Never raises:
    ``simulate`` itself reports bad arguments."""
    from ..models import as_model
    from .stride import _params, _states

    try:
        m = as_model(model, what="simulate: model")
        x = _states(m.system, np.zeros(len(m.state_names)), 1, "simulate")
        p = _params(m.make_params(params), "simulate")
        integ = DEFAULT_INTEGRATOR if integrator is None else check_integrator(integrator, "simulate")
    except Exception:
        return
    prefetch(_dense_kernel, (m.system, integ, samples_per_phase), (x, p))


def simulate(
    model,
    state,
    params=None,
    steps: int = 1,
    *,
    integrator: AbstractIntegrator | None = None,
    samples_per_phase: int = 60,
    fall_text: str | None = None,
) -> Walk:
    """Walk ``steps`` strides of ``model`` (a ``Model`` or its registered name) from the
    post-impact state ``state``, with ``params`` over the model's defaults; stops at the first
    failure (the walk says where and why: ``Walk.fell_at``, ``Walk.reason``).

    The arguments are ``find_gait``'s: the parameters are filled from the model's defaults
    and validated (``Model.make_params``), and the fall is told in the model's words.
    ``simulate(model.system, x, params, steps)``, the old spelling with a hybrid system, still
    works and warns (``DeprecationWarning``): that is ``simulate_system``.

    >>> import gaitcycle as gc
    >>> g = gc.find_gait("simplest", params={"slope": 0.009})
    >>> w = gc.simulate("simplest", g.state, {"slope": 0.009}, 2)
    >>> w.steps, list(w.to_frame().columns[:4])
    (2, ['t', 'stride', 'domain', 'theta'])
    """
    if isinstance(model, (HybridSystem, MultiDomainSystem)):
        import warnings

        warnings.warn("simulate(system, x, params, steps) is deprecated: pass the model (or its name), "
                      "simulate(model, x, params, steps), or call simulate_system(system, ...)",
                      DeprecationWarning, stacklevel=2)
        return simulate_system(model, state, params, steps, integrator=integrator, samples_per_phase=samples_per_phase,
                               fall_text=fall_text or "")
    from ..models import as_model

    m = as_model(model, what="simulate: model")
    p = m.make_params(params)
    walk = simulate_system(m.system, state, p, steps, integrator=integrator, samples_per_phase=samples_per_phase,
                           fall_text=m.fall_text if fall_text is None else fall_text)
    return dataclasses.replace(walk, model=m.name, params={k: float(v) for k, v in p.items()})


def simulate_system(
    system: HybridSystem | MultiDomainSystem,
    x0,
    p,
    steps: int,
    *,
    integrator: AbstractIntegrator | None = None,
    samples_per_phase: int = 60,
    fall_text: str = "",
) -> Walk:
    """Walk ``steps`` strides of the hybrid ``system`` from the post-impact state ``x0`` with the
    parameters ``p`` as given (no defaults filled); stops at the first failure.

    Raises ``UsageError`` for a start state of the wrong shape or dtype or with NaN/inf, params
    that are not a mapping, or ``steps`` that is not an integer ≥ 1.
    """
    from .stride import _missing_key, _params, _states

    if not (isinstance(steps, (int, np.integer)) and not isinstance(steps, bool) and steps >= 1):
        raise UsageError(f"simulate: steps must be an integer ≥ 1, got {steps!r}", "e.g. steps=10")
    if not (isinstance(samples_per_phase, int) and not isinstance(samples_per_phase, bool) and samples_per_phase >= 2):
        raise UsageError(f"simulate: samples_per_phase must be an int ≥ 2, got {samples_per_phase!r}", "e.g. samples_per_phase=60")
    x = _states(system, x0, 1, "simulate")
    p = _params(p, "simulate")
    if not bool(jnp.all(jnp.isfinite(x))):
        raise UsageError(f"simulate: the start state must be finite, got {np.asarray(x).tolist()}", "pass a finite post-impact state")
    # an integrator's tolerances are runtime values of the kernel (``disk_jit``): one program for every tolerance
    integ = DEFAULT_INTEGRATOR if integrator is None else check_integrator(integrator, "simulate")
    doms = system.domains
    dims = tuple(d.dim or x.shape[0] for d in doms)  # a domain without state names: domain 0's size
    width = max(dims)
    t0 = 0.0
    strikes, posts, pres, ts, xs, idx, dom, events = [], [np.asarray(x)], [], [], [], [], [], []
    fell_at, reason, fall_status = None, f"completed {steps} strides", None
    for i in range(int(steps)):
        try:
            parts = _dense_stride(system, x, p, integ, samples_per_phase)
        except KeyError as e:
            raise _missing_key(e, "simulate") from None
        for j, (t, x_minus, x_plus, status, (st, sx, valid)) in enumerate(parts):
            status = StrideStatus.of(status)
            valid, sx = np.asarray(valid), np.asarray(sx)
            if status == StrideStatus.STRIKE and not np.all(np.isfinite(sx[valid])):
                raise ComputationError(
                    f"simulate: stride {i} struck, but its dense samples are not all finite",
                    "this is a defect of the dense output; report it with the start state",
                )
            for k in range(valid.shape[0]):
                if valid[k]:
                    ts.append(t0 + np.asarray(st[k]))
                    xs.append(np.pad(sx[k], ((0, 0), (0, width - sx.shape[-1])), constant_values=np.nan))
                    idx.append(np.full(samples_per_phase, i))
                    dom.append(np.full(samples_per_phase, j))
            if status != StrideStatus.STRIKE:
                fell_at, fall_status = i, status
                where = f" in domain {doms[j].name!r}" if len(doms) > 1 else ""
                reason = f"stride {i}{where}: {status.describe()}"
                if status == StrideStatus.FELL and fall_text:
                    reason += f" ({fall_text})"
                break
            t0 += float(t)
            events.append((t0, i, j, doms[j].event or doms[j].name))
        if fell_at is not None:
            break
        strikes.append(t0)
        pres.append(np.asarray(x_minus))
        posts.append(np.asarray(x_plus))
        x = x_plus
    return Walk(
        strike_times=np.asarray(strikes),
        post_impact=np.asarray(posts),
        pre_impact=np.asarray(pres).reshape(-1, dims[-1]),
        t=np.concatenate(ts) if ts else np.zeros(0),
        x=np.concatenate(xs) if xs else np.zeros((0, width)),
        stride_index=np.concatenate(idx) if idx else np.zeros(0, int),
        fell_at=fell_at,
        reason=reason,
        fall_status=fall_status,
        domain=np.concatenate(dom) if dom else np.zeros(0, int),
        events=tuple(events),
        domain_names=tuple(d.name for d in doms),
        domain_dims=dims,
        domain_state_names=tuple(tuple(d.state_names) or tuple(system.state_names) for d in doms),
    )
