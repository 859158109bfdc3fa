"""Basins of attraction: label rules on closed-form cases, the Zarr store, Dask = one process (kill-and-resume: test_basin_resume.py)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle.cli.main import app
from gaitcycle.families.basin import FELL, UNDECIDED, BasinGrid, compute_basin
from gaitcycle.hybrid import StrideStatus
from gaitcycle.io.basin_store import BasinStoreMismatch, ZarrBasinStorage, load_basin

SLOPE = 0.009
Z_LONG = (0.2003108998, -0.1998324723)  # the long gait at slope 0.009 (test_simplest)


def test_rimless_basin_is_the_closed_form_energy_threshold():
    # From θ = γ − α the wheel passes the vertical iff ½ ω² > (g/l)(1 − cos(α − γ)); past it,
    # every start converges to steady rolling (ω₁ = cos 2α √(ω² + 4 (g/l) sin α sin γ) > threshold).
    m = gc.models.rimless
    params = {"alpha": 0.4, "slope": 0.08, "gravity": 9.81, "leg_length": 1.0}
    grid = BasinGrid(("theta_dot",), (0.05,), (2.5,), (50,))
    b = compute_basin(m, grid, params=params, steps=60, workers=0, chunk=25)
    w = grid.coords()[0]
    passes = 0.5 * w**2 > 9.81 * (1.0 - np.cos(0.4 - 0.08))
    assert 0 < passes.sum() < len(w)
    assert [g.name for g in b.gaits] == ["steady"]
    np.testing.assert_array_equal(b.labels, np.where(passes, 0, FELL))
    np.testing.assert_array_equal(b.fall_step, np.where(passes, -1, 1))
    np.testing.assert_array_equal(b.fall_status[~passes], StrideStatus.FELL)
    np.testing.assert_array_equal(b.steps[~passes], 0)
    assert np.all(b.steps[passes] >= 1) and np.all(b.steps[passes] <= 60)
    assert b.fraction_converged == pytest.approx(passes.mean())


def _simplest(grid, **kw):
    return compute_basin(gc.models.simplest, grid, params={"slope": SLOPE}, steps=40, workers=0, chunk=16, **kw)


def test_simplest_walker_on_the_gait_converges_at_once_and_too_little_energy_falls():
    th, om = Z_LONG
    on = _simplest(BasinGrid(("theta", "theta_dot"), (th - 0.004, om - 0.004), (th + 0.004, om + 0.004), (3, 3)))
    long_ = [g.name for g in on.gaits].index("long")
    assert on.gaits[long_].stable and on.gaits[long_].k == 1
    assert on.labels[1, 1] == long_ and on.steps[1, 1] == 0 and on.fall_step[1, 1] == -1
    np.testing.assert_allclose(on.end_state[1, 1], Z_LONG, atol=1e-9)
    short = [g.name for g in on.gaits].index("short")
    assert not on.gaits[short].stable and not np.any(on.labels == short)  # unstable gaits are no targets
    # standing almost still: the walker falls back in its first stride
    low = _simplest(BasinGrid(("theta", "theta_dot"), (0.15, -0.03), (0.25, 0.0), (4, 4)))
    assert np.all(low.labels == FELL)
    assert np.all(low.fall_step == 1) and np.all(low.steps == 0)
    assert low.counts() == {"fell": 16}


def test_lean_integrator_basin_matches_diffrax():
    """The same grid with LeanDOP853 (strides through stride_batch, lanes refilled as they
    finish) and with diffrax, both at rtol 1e-11: the same labels and fall steps (at the
    basins' default 1e-8 a point that wanders for five strides may fall one stride apart)."""
    grid = BasinGrid(("theta", "theta_dot"), (0.16, -0.26), (0.26, -0.16), (6, 6))
    ref = _simplest(grid, integrator=gc.Integrator(rtol=1e-11, atol=1e-13))
    lean = _simplest(grid, integrator=gc.LeanDOP853(rtol=1e-11, atol=1e-13))
    assert 0 < np.sum(ref.labels == FELL) < grid.size  # both outcomes on the grid
    np.testing.assert_array_equal(lean.labels, ref.labels)
    np.testing.assert_array_equal(lean.fall_step, ref.fall_step)
    converged = ref.labels >= 0
    np.testing.assert_allclose(lean.end_state[converged], ref.end_state[converged], atol=1e-6)


def _lift(m, z, p):
    import jax

    return jax.vmap(lambda zi: m.section.lift(zi, p))(np.asarray(z))


def _walk(integ, xs, p, limit, lanes, walk=None):
    """walk_batch with a visitor that stops item i after limit[i] strides, keeping the last state."""
    import jax

    def visit(x_plus, status, mem):
        n, _, _, lim = mem
        return n + 1 >= lim, (n + 1, x_plus, status, lim)

    mem0 = (np.zeros(len(xs), np.int32), xs, np.full(len(xs), -1, np.int32), limit)
    run = walk or (lambda *a: integ.walk_batch(*a, lanes))
    return jax.tree.map(np.asarray, jax.jit(lambda xs, p, mem: run(gc.models.simplest.system, xs, p, visit, mem, 9))(xs, p, mem0))


def test_walk_batch_is_strides_composed_and_the_same_bits_on_any_lanes():
    """``walk_batch`` against strides composed by hand (``stride_batch`` k times), for items that
    stop after 1 to 6 strides, one that falls in its first stride and one whose budget (9) ends
    it: LeanDOP853's walk refilled by item on 1, 3 and all 12 lanes (the same bits), the default
    walk a stride at a time (``walk_by_strides``), and the composition agree."""
    from gaitcycle.hybrid.integrate import walk_by_strides

    m, integ = gc.models.simplest, gc.LeanDOP853(rtol=1e-9, atol=1e-11)
    p = m.make_params({"slope": SLOPE})
    z = np.array(Z_LONG) + np.linspace(-0.004, 0.004, 12)[:, None] * np.array([1.0, -0.5])
    z[5] = (0.2, -0.02)  # too little energy: falls back in its first stride
    xs = np.asarray(_lift(m, z, p))
    limit = np.array([1, 2, 3, 4, 5, 6, 6, 5, 4, 3, 99, 1], np.int32)
    runs = [_walk(integ, xs, p, limit, lanes) for lanes in (1, 3, 12)]
    for r in runs[1:]:
        for a, b in zip(runs[0], r):
            np.testing.assert_array_equal(a, b)
    n, x, status, _ = runs[0]
    expect_n = np.minimum(limit, 9)
    expect_n[5] = 1
    np.testing.assert_array_equal(n, expect_n)
    assert status[5] == StrideStatus.FELL and np.all(np.isnan(x[5]))
    assert np.all(np.delete(status, 5) == StrideStatus.STRIKE)
    by_strides = _walk(integ, xs, p, limit, None, walk=lambda *a: walk_by_strides(a[0], integ, *a[1:]))
    np.testing.assert_array_equal(by_strides[0], n)
    np.testing.assert_array_equal(by_strides[2], status)
    np.testing.assert_allclose(by_strides[1], x, rtol=0, atol=1e-12)
    y = xs.copy()  # the composition: every item walked k strides, each item read at its own count
    for k in range(1, 10):
        y = np.asarray(gc.stride_batch(m.system, y, p, integrator=integ).x_plus)
        for i in np.flatnonzero(expect_n == k):
            if i != 5:
                np.testing.assert_allclose(x[i], y[i], rtol=0, atol=1e-12, err_msg=f"item {i}, {k} strides")


def test_a_basin_is_the_same_bits_on_any_number_of_lanes():
    """Lanes refilled point by point (2 and 5 lanes for 16-point chunks) give the arrays of 16
    lanes, where no lane is refilled: the speed knob does not touch the labels."""
    grid = BasinGrid(("theta", "theta_dot"), (0.17, -0.24), (0.24, -0.17), (8, 8))
    ref = _simplest(grid)
    assert np.any(ref.labels == 0) and np.any(ref.labels == FELL)
    for lanes in (2, 5):
        b = _simplest(grid, lanes=lanes)
        for name in ("labels", "steps", "fall_step", "fall_status", "cycle", "end_state"):
            np.testing.assert_array_equal(getattr(b, name), getattr(ref, name), err_msg=f"{name}, {lanes} lanes")
    with pytest.raises(ValueError, match="lanes must be a positive integer"):
        _simplest(grid, lanes=0)


# Kill-and-resume (SIGKILL at random moments, 3 kills here, 20 in the slow tier): tests/test_basin_resume.py


def test_store_opens_as_xarray_and_refuses_other_parameters(tmp_path):
    store = tmp_path / "b.zarr"
    grid = BasinGrid(("theta", "theta_dot"), (0.18, -0.22), (0.22, -0.18), (4, 4))
    b = _simplest(grid, store=ZarrBasinStorage(store))
    import xarray as xr

    ds = xr.open_zarr(store)
    assert ds.label.dims == ("theta", "theta_dot") and ds.label.dtype == np.int16
    np.testing.assert_allclose(ds.theta.values, grid.coords()[0])
    np.testing.assert_array_equal(ds.label.values, b.labels)
    np.testing.assert_array_equal(ds.steps.values, b.steps)
    meta = json.loads(ds.attrs["gaitcycle_basin"])
    assert meta["model"] == "simplest" and meta["params"] == {"slope": SLOPE}
    assert meta["tol"] == 1e-4 and meta["integrator"]["rtol"] == 1e-8 and meta["label_codes"]["-1"] == "fell"
    assert [g["name"] for g in meta["gaits"]] == ["long", "short"]
    back = load_basin(store)
    np.testing.assert_array_equal(back.labels, b.labels)
    assert back.counts() == b.counts()
    with pytest.raises(BasinStoreMismatch, match="slope = 0.009 in the store, 0.01 now"):
        compute_basin(gc.models.simplest, grid, params={"slope": 0.01}, steps=40, workers=0, chunk=16,
                      store=ZarrBasinStorage(store))
    with pytest.warns(DeprecationWarning, match="ZarrBasinStorage"):  # the path form: deprecated, still works
        with pytest.raises(BasinStoreMismatch):
            compute_basin(gc.models.simplest, grid, params={"slope": 0.01}, steps=40, workers=0, chunk=16, store=store)
    r = CliRunner().invoke(app, ["basin", "simplest", "--set", "slope=0.009", "--axes", "theta,theta_dot",
                                 "--range", "0.18,0.22,-0.22,-0.18", "--shape", "4,4", "--steps", "50",
                                 "--chunk", "16", "--workers", "0", "--store", str(store)])
    assert r.exit_code == 2
    assert "error: the basin store" in r.output and "steps = 40 in the store, 50 now" in r.output
    assert "hint:" in r.output and "Traceback" not in r.output


def test_cli_rejects_bad_grids_without_traceback(tmp_path):
    base = ["basin", "simplest", "--store", str(tmp_path / "x.zarr"), "--workers", "0"]
    for args, text in [
        (["--axes", "theta,phi", "--range", "0,1,0,1", "--shape", "4,4"], "not a section coordinate"),
        (["--axes", "theta,theta_dot", "--range", "0,1,0", "--shape", "4,4"], "--range needs 4 numbers"),
        (["--axes", "theta,theta_dot", "--range", "0,1,1,0", "--shape", "4,4"], "lo < hi"),
        (["--axes", "theta,theta_dot", "--range", "0,1,0,1", "--shape", "4,x"], "--shape"),
    ]:
        r = CliRunner().invoke(app, base + args)
        assert r.exit_code == 2, r.output
        assert "error:" in r.output and text in r.output and "Traceback" not in r.output


def test_two_dask_workers_give_the_single_process_result():
    grid = BasinGrid(("theta", "theta_dot"), (0.17, -0.24), (0.24, -0.17), (8, 8))
    one = _simplest(grid)
    two = compute_basin(gc.models.simplest, grid, params={"slope": SLOPE}, steps=40, workers=2, chunk=16)
    assert one.chunks_computed == two.chunks_computed == 4
    for name in ("labels", "steps", "fall_step", "fall_status", "cycle", "end_state"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    assert one.summary()["gaits"] == two.summary()["gaits"]
    assert np.any(one.labels == 0) and np.any(one.labels == FELL)


@pytest.mark.slow
def test_new_period_two_attractor_is_found_confirmed_and_labelled():
    """Past the walker's period doubling (slope 0.0165) the basin discovers a stable period-2 gait that is not
    in the catalogue, confirms it and labels points with it. The only test that asserts a discovered gait:
    no fast basin is run past a doubling (the walker at 0.009, the rimless wheel, the compass at 2.87 deg)."""
    # past the period doubling (slope ~0.0151) the long gait is unstable; its basin belongs to a period-2 gait
    grid = BasinGrid(("theta", "theta_dot"), (0.22, -0.26), (0.27, -0.21), (12, 12))
    b = compute_basin(gc.models.simplest, grid, params={"slope": 0.0165}, steps=150, workers=0, chunk=144)
    found = [g for g in b.gaits if g.source == "discovered"]
    assert found and found[0].k == 2 and found[0].stable
    i = list(b.gaits).index(found[0])
    assert np.any(b.labels == i)
    assert not b.gaits[[g.name for g in b.gaits].index("long")].stable
    assert "undecided" not in b.counts() or b.counts()["undecided"] < (b.labels == i).sum()
    assert UNDECIDED == -2


def test_docstring_example():
    """The package docstring's 8×8 basin: its counts are what compute_basin gives (it was a skipped example)."""
    import doctest
    import importlib

    assert doctest.testmod(importlib.import_module("gaitcycle.families.basin")).failed == 0
