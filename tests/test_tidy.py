"""Tidy data: results as pandas/xarray objects, and files that plain readers read correctly.

* ``Walk.to_frame()``: one row per sample, against the walk's own arrays (one domain, and the
  SLIP runner's three domains, each in its own coordinates);
* ``Gait.to_series()`` / ``to_dict()`` against the gait's fields;
* a branch CSV read by plain ``pandas.read_csv(path)`` (no ``comment=``) has the right columns,
  dtypes and values; its JSON sidecar carries the metadata and the provenance; the first
  format (a ``#`` line) still loads, with a DeprecationWarning;
* every file the CLI writes records the package version, the model, the parameters and the
  integrator settings (simulate's CSV sidecar, a basin's Zarr attributes)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle import families
from gaitcycle.cli.main import app
from gaitcycle.io import load_branch, save_branch, sidecar_path
from gaitcycle.io.meta import package_version

runner = CliRunner()
SLOPE = 0.009


@pytest.fixture(scope="module")
def gait():
    return gc.find_gait("simplest", params={"slope": SLOPE})


@pytest.fixture(scope="module")
def branch(gait):
    prob = families.GaitProblem(gc.models.simplest, "slope", start=gait)
    opts = families.ContinuationOptions(p_max=0.0093, ds=2e-4, ds_max=2e-4, max_points=3)
    return families.continuation(prob, families.PseudoArclength(), opts)


def test_walk_to_frame_one_domain(gait):
    w = gc.simulate("simplest", gait.state, {"slope": SLOPE}, 2)
    f = w.to_frame()
    assert list(f.columns) == ["t", "stride", "domain", "theta", "theta_dot", "phi", "phi_dot"]
    assert len(f) == len(w.t)
    np.testing.assert_array_equal(f["t"].to_numpy(), w.t)
    np.testing.assert_array_equal(f[["theta", "theta_dot", "phi", "phi_dot"]].to_numpy(), w.x)
    np.testing.assert_array_equal(f["stride"].to_numpy(), w.stride_index)
    assert f.attrs["model"] == "simplest" and f.attrs["params"] == {"slope": SLOPE}
    assert f.attrs["strike_times"] == pytest.approx(list(w.strike_times))
    # each stride's samples lie between the strikes that bound it
    edges = np.concatenate([[0.0], w.strike_times])
    for i in range(w.steps):
        t = f.loc[f["stride"] == i, "t"].to_numpy()
        assert len(t) and edges[i] <= t.min() and t.max() <= edges[i + 1] + 1e-12


def test_walk_to_frame_domains():
    m = gc.models.slip
    w = gc.simulate(m, m.guess("period1", m.make_params()), None, 1)  # the catalogue's guess: no Newton to compile
    assert w.fell_at is None, w.reason
    f = w.to_frame()
    assert list(f.columns[:3]) == ["t", "stride", "domain"]
    assert set(f["domain"].cat.categories) == {"descent", "stance", "ascent"}
    for j, (name, names) in enumerate(zip(w.domain_names, w.domain_state_names)):
        t, x, _ = w.in_domain(j)
        rows = f[f["domain"] == name]
        np.testing.assert_array_equal(rows["t"].to_numpy(), t)
        np.testing.assert_array_equal(rows[list(names)].to_numpy(), x)
        others = [c for c in f.columns[3:] if c not in names]
        assert rows[others].isna().all().all()  # a coordinate the domain does not have is NaN


def test_gait_series_and_dict(gait):
    s = gait.to_series()
    d = gait.to_dict()
    assert s["model"] == "simplest" and s["k"] == 1 and s["param.slope"] == SLOPE
    assert [s[f"x.{n}"] for n in gc.models.simplest.state_names] == d["state"]
    assert s["period"] == pytest.approx(d["period"]) == pytest.approx(float(np.sum(gait.step_times)))
    assert complex(s["mu0.re"], s["mu0.im"]) == gait.multipliers[0]
    frame = pd.DataFrame([s, s])  # rows of a table of gaits
    assert frame.shape == (2, len(s))


def test_branch_csv_reads_with_plain_pandas(branch, tmp_path):
    path = tmp_path / "b.csv"
    save_branch(branch, path)
    df = pd.read_csv(path)  # no comment="#", no skiprows
    assert df.columns[0] == "param" and len(df) == len(branch)
    assert df["stable"].dtype == bool and df["param"].dtype == np.float64
    np.testing.assert_array_equal(df["param"].to_numpy(), branch.param)  # 17 digits: exact
    np.testing.assert_array_equal(df["x0.theta"].to_numpy(), branch.orbit[:, 0, 0])
    with open(path) as f:
        assert not f.readline().startswith("#")
    meta = json.loads(sidecar_path(path).read_text())
    prov = meta["provenance"]
    assert prov["model"] == "simplest" and prov["params"] == {"slope": SLOPE}
    assert prov["gaitcycle"] and prov["integrator"]["rtol"] > 0
    back = load_branch(path)
    np.testing.assert_array_equal(back.orbit, branch.orbit)
    assert back.special_points == branch.special_points


def test_old_branch_csv_still_loads(branch, tmp_path):
    from gaitcycle.io.branch import _MAGIC, _meta, branch_to_frame

    path = tmp_path / "old.csv"
    meta = {**_meta(branch), "format": 1}
    with open(path, "w", newline="") as f:
        f.write(_MAGIC + json.dumps(meta) + "\n")
        branch_to_frame(branch).to_csv(f, index=False, float_format="%.17g")
    with pytest.warns(DeprecationWarning, match="first format"):
        back = load_branch(path)
    np.testing.assert_array_equal(back.param, branch.param)
    (tmp_path / "bare.csv").write_text("param\n1\n")
    with pytest.raises(ValueError, match="sidecar"):
        load_branch(tmp_path / "bare.csv")


def test_cli_files_record_provenance(tmp_path):
    out = tmp_path / "walk.csv"
    res = runner.invoke(app, ["simulate", "simplest", "--steps", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert list(df.columns) == ["t", "stride", "theta", "theta_dot", "phi", "phi_dot"]
    meta = json.loads(sidecar_path(out).read_text())
    assert meta["model"] == "simplest" and meta["params"]["slope"] == SLOPE and meta["integrator"]["type"]
    assert meta["columns"]["t"] == "1"  # the simplest walker's time is dimensionless
    store = tmp_path / "b.zarr"
    res = runner.invoke(app, ["basin", "simplest", "--range", "theta=0.18:0.22", "--range", "theta_dot=-0.22:-0.18",
                              "--shape", "2,2", "--steps", "10", "--workers", "0", "--no-discover", "--store", str(store)])
    assert res.exit_code == 0, res.output
    import xarray as xr

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(store)
    assert ds.attrs["gaitcycle"] == package_version()
    from gaitcycle.families.basin import Basin

    assert Basin.from_dataset(ds).to_dataset().attrs["gaitcycle"] == package_version()  # in memory too
    inner = json.loads(ds.attrs["gaitcycle_basin"])
    assert inner["model"] == "simplest" and inner["params"] == {"slope": SLOPE} and inner["integrator"]
