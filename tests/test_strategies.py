"""Integrators as one abstract strategy, the one k-stride loop, statuses that carry their messages,
one encoding of falls, and the basin engine writing to a sink it is given (never to io)."""

import ast
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaitcycle as gc
from gaitcycle.hybrid.integrate import AbstractIntegrator
from gaitcycle.hybrid.status import Status
from gaitcycle.maps.stride import _iterate, iterate

M = gc.models.simplest
P = M.make_params({"slope": 0.009})
X_LONG = M.section.lift(jnp.array([0.2003109005, -0.1998324730]), P)
FALLING = M.section.lift(jnp.array([0.2, 0.3]), P)  # moving backwards: falls in its first stride
SRC = Path(gc.__file__).parent


class _Halved(AbstractIntegrator):
    """A user's stepper: diffrax at tolerances it chooses; no batch of its own (the default vmap)."""

    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-12)
    t_max: float = eqx.field(static=True, default=20.0)
    max_steps: int = eqx.field(static=True, default=4096)

    def flow_to_guard(self, system, x0, p, dense=0):
        return gc.Integrator(rtol=self.rtol, atol=self.atol).flow_to_guard(system, x0, p, dense)


def test_the_abstract_integrator_cannot_be_built_and_a_subclass_must_define_flow_to_guard():
    with pytest.raises(TypeError):
        AbstractIntegrator()

    class NoFlow(AbstractIntegrator):
        rtol: float = 1e-10
        atol: float = 1e-12
        t_max: float = 20.0
        max_steps: int = 4096

    with pytest.raises(TypeError):
        NoFlow()
    assert isinstance(gc.Integrator(), AbstractIntegrator) and isinstance(gc.LeanDOP853(), AbstractIntegrator)


def test_a_user_integrator_works_in_stride_and_the_default_batch():
    s = gc.stride(M.system, X_LONG, P, integrator=_Halved())
    ref = gc.stride(M.system, X_LONG, P, integrator=gc.Integrator())
    np.testing.assert_array_equal(s.x_plus, ref.x_plus)
    b = gc.stride_batch(M.system, jnp.stack([X_LONG, FALLING]), P, integrator=_Halved())
    assert list(np.asarray(b.status)) == [gc.StrideStatus.STRIKE, gc.StrideStatus.FELL]
    np.testing.assert_allclose(b.x_plus[0], ref.x_plus, rtol=0, atol=1e-12)
    assert _Halved(rtol=1e-9).settings() == {"solver": "_Halved", "rtol": 1e-9, "atol": 1e-12, "t_max": 20.0, "max_steps": 4096}
    assert gc.Integrator().settings()["solver"] == "Dopri8" and gc.LeanDOP853().settings()["solver"] == "LeanDOP853"


@pytest.mark.parametrize("cls", [gc.Integrator, gc.LeanDOP853, _Halved])
@pytest.mark.parametrize("name", ["rtol", "atol", "t_max", "max_steps"])
def test_one_settings_check_for_every_integrator_and_a_bool_is_no_number(cls, name):
    with pytest.raises(gc.UsageError, match=name):
        cls(**{name: True})
    with pytest.raises(gc.UsageError, match=name):
        cls(**{name: math.nan if name != "max_steps" else 0})


def test_an_object_that_is_not_an_integrator_is_a_usage_error():
    for call in (lambda: gc.stride(M.system, X_LONG, P, integrator="lean"),
                 lambda: gc.stride_batch(M.system, X_LONG[None], P, integrator=object()),
                 lambda: gc.simulate(M.system, X_LONG, P, 1, integrator=1e-10)):
        with pytest.raises(gc.UsageError, match="integrator must be"):
            call()
    with pytest.raises(gc.UsageError, match="dense"):
        gc.Integrator().flow_to_guard(M.system, X_LONG, P, dense=-1)


def test_no_hasattr_or_isinstance_dispatch_on_integrators_is_left():
    for f in SRC.rglob("*.py"):
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if "hasattr(" in line and ("integ" in line or "flow_to_guard" in line):
                pytest.fail(f"{f.relative_to(SRC)}:{i}: {line.strip()}")


def test_stride_status_members_carry_their_messages():
    msgs = [s.describe() for s in gc.StrideStatus]
    assert len(set(msgs)) == len(msgs) == 4 and all(msgs)
    assert gc.StrideStatus.of(jnp.asarray(1, jnp.int32)) is gc.StrideStatus.FELL
    assert gc.StrideStatus.FELL.message == "the walker fell before the next strike"
    assert isinstance(gc.StrideStatus.FELL, Status) and int(gc.StrideStatus.SOLVER_FAILED) == 3
    from gaitcycle.families.kernel import CorrectorStatus

    assert CorrectorStatus.SINGULAR.describe() == "the bordered matrix is singular"


def test_iterate_is_k_strides_and_marks_the_first_fall_by_its_0_based_index():
    it = iterate(M.system, X_LONG, P, k=3)
    x = X_LONG
    for i in range(3):
        np.testing.assert_array_equal(it.states[i], x)
        s = gc.stride(M.system, x, P)
        x = s.x_plus
    assert int(it.status) == gc.StrideStatus.STRIKE and int(it.fell_at) == -1
    np.testing.assert_allclose(it.x, x, rtol=0, atol=1e-13)
    x_end, times, status = _iterate(M.system, X_LONG, P, 3, None)  # the former name and return value
    np.testing.assert_array_equal(x_end, it.x)
    np.testing.assert_array_equal(times, it.times)
    fall = iterate(M.system, FALLING, P, k=3)
    assert int(fall.status) == gc.StrideStatus.FELL and int(fall.fell_at) == 0
    assert np.all(np.isnan(np.asarray(fall.x)))
    # a traced k with its buffer size: one compilation for every k <= kmax
    run = jax.jit(lambda k: iterate(M.system, X_LONG, P, k=k, kmax=4))
    two = run(2)
    np.testing.assert_allclose(two.states[1], it.states[1], rtol=0, atol=1e-13)
    assert np.all(np.isnan(np.asarray(two.times[2:]))) and np.all(np.isfinite(np.asarray(two.times[:2])))
    with pytest.raises(gc.UsageError, match="kmax"):
        jax.jit(lambda k: iterate(M.system, X_LONG, P, k=k))(2)


def test_falls_are_0_based_stride_indices_everywhere():
    walk = gc.simulate(M.system, FALLING, P, 3)
    assert walk.fell_at == 0 and walk.fall_status is gc.StrideStatus.FELL
    ok = gc.simulate(M.system, X_LONG, P, 2)
    assert ok.fell_at is None and ok.fall_status is None
    from gaitcycle.families.basin import NO_FALL, fall_step_of, fell_at_of

    fa = np.array([NO_FALL, 0, 7], np.int32)
    np.testing.assert_array_equal(fall_step_of(fa), [-1, 1, 8])
    np.testing.assert_array_equal(fell_at_of(fall_step_of(fa)), fa)


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    pkg = ".".join(path.relative_to(SRC.parent).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                yield ".".join(base + ([node.module] if node.module else []))
            else:
                yield node.module


def test_the_basin_engine_imports_no_io():
    for f in (SRC / "families" / "basin").rglob("*.py"):
        bad = [m for m in _imports(f) if m and (m == "gaitcycle.io" or m.startswith("gaitcycle.io."))]
        assert not bad, f"{f.relative_to(SRC)} imports {bad}"


def test_the_basin_driver_writes_to_the_sink_it_is_given():
    from gaitcycle.families.basin import FELL, BasinGrid, BasinStorage, MemorySink, compute_basin

    made = []

    class Recording(BasinStorage):
        def open_existing(self, fingerprint):
            return None

        def create(self, fingerprint, grid, section_names, block, meta):
            made.append(MemorySink(grid, len(section_names), block, meta))
            return made[-1]

    grid = BasinGrid(("theta", "theta_dot"), (0.15, -0.03), (0.25, 0.0), (2, 2))
    b = compute_basin(M, grid, params={"slope": 0.009}, steps=5, workers=0, chunk=4, store=Recording(), discover_new=False)
    assert len(made) == 1 and bool(np.all(made[0].done))
    assert np.all(b.labels == FELL)
    np.testing.assert_array_equal(b.fell_at, 0)  # standing almost still: falls in stride 0
    np.testing.assert_array_equal(b.fall_step, 1)  # the stores' 1-based form
    np.testing.assert_array_equal(b.steps, b.fell_at)
    with pytest.raises(gc.UsageError, match="store"):
        compute_basin(M, grid, params={"slope": 0.009}, steps=5, workers=0, store=3)
