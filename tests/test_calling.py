"""One calling shape: every entry point takes a Model or its registered name; simulate takes
find_gait's arguments (defaults filled, parameters validated) and the old spelling warns; one
range syntax on the CLI (``--range NAME=LO:HI``), the old forms with a deprecation notice;
shell completion."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle import families
from gaitcycle.cli.main import app
from gaitcycle.errors import UsageError
from gaitcycle.maps import simulate_system

runner = CliRunner()
M = gc.models.simplest


@pytest.fixture(scope="module")
def gait():
    return gc.find_gait(M, params={"slope": 0.009})


def test_find_gait_takes_a_name(gait):
    by_name = gc.find_gait("simplest", params={"slope": 0.009})
    np.testing.assert_array_equal(by_name.state, gait.state)
    with pytest.raises(UsageError, match="unknown model 'nope'"):
        gc.find_gait("nope")
    with pytest.raises(UsageError, match="must be a Model or a registered model's name, got int"):
        gc.find_gait(3)


def test_other_entry_points_take_a_name(gait):
    prob = families.GaitProblem("simplest", "slope", start=gait)
    assert prob.model is M
    assert gc.models.as_model("simplest") is M and gc.models.as_model(M) is M
    od = families.orbit_diagram("simplest", "slope", [0.009], n_transient=2, n_keep=2)
    assert od.model == "simplest"
    # the other entry points resolve a name through the same as_model (checked before any work)
    for call in (lambda: gc.sensitivity(gait, "slope", model="nope"), lambda: gc.identify("nope", {}, []),
                 lambda: gc.optimize("nope", "speed", {}), lambda: families.orbit_diagram("nope", "slope", [0.01])):
        with pytest.raises(UsageError, match="unknown model 'nope'"):
            call()


def test_simulate_takes_find_gaits_arguments(gait):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new spelling does not warn
        w = gc.simulate("simplest", gait.state, {"slope": 0.009}, 2)
        w_default = gc.simulate(M, gait.state, None, 2)  # defaults filled: slope = 0.009 is the default
    old = simulate_system(M.system, gait.state, M.make_params({"slope": 0.009}), 2)
    np.testing.assert_array_equal(w.x, old.x)
    np.testing.assert_array_equal(w_default.x, old.x)
    assert w.params == {"slope": 0.009} and w.model == "simplest"
    with pytest.deprecated_call(match="simulate\\(system, x, params, steps\\) is deprecated"):
        w_old = gc.simulate(M.system, gait.state, M.make_params({"slope": 0.009}), 2)
    np.testing.assert_array_equal(w_old.x, old.x)
    with pytest.raises(UsageError, match="no parameter 'slop'"):
        gc.simulate("simplest", gait.state, {"slop": 0.01}, 1)
    with pytest.raises(UsageError, match="outside its valid range"):
        gc.simulate("simplest", gait.state, {"slope": -1.0}, 1)


def _od(*rng, extra=()):
    return runner.invoke(app, ["orbit-diagram", "simplest", *rng, "--n", "2", "--transient", "2", "--keep", "2", *extra])


def test_one_range_syntax_orbit_diagram():
    new = _od("--range", "slope=0.009:0.0095")
    assert new.exit_code == 0 and "deprecated" not in new.stderr, new.output
    old = _od("--param", "slope", "--range", "0.009", "0.0095")
    assert old.exit_code == 0, old.output
    assert "deprecated: --range 0.009 0.0095 is the old spelling; write --range slope=0.009:0.0095" in old.stderr
    assert old.stdout == new.stdout
    deg = _od("--range", "slope=0.5deg:0.55deg")
    assert deg.exit_code == 0 and "[0.00872665, 0.00959931]" in deg.stdout


@pytest.mark.parametrize("rng, message", [
    (["--range", "slope=0.0095:0.009"], "is reversed"),
    (["--range", "slope=0.009:0.009"], "is empty"),
    (["--range", "slope=0.009-0.0095"], "expects NAME=LO:HI"),
    (["--range", "0.009:0.0095"], "names no parameter"),
    (["--range", "slop=0.009:0.0095"], "no parameter 'slop'"),
    (["--range", "slope=0.009:nan"], "not a number"),
    (["--range", "slope=0.009:0.0095", "--range", "slope=0.01:0.02"], "one axis"),
    (["--param", "phi", "--range", "slope=0.009:0.0095"], "name different parameters"),
])
def test_bad_ranges(rng, message):
    res = _od(*rng)
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: ") and message in res.stderr


@pytest.mark.parametrize("rng, message", [
    (["--range", "theta=0.18:0.22", "--range", "theta=0.1:0.2"], "given twice"),
    (["--range", "theta=0.18:0.22", "--range", "phi=0.1:0.2"], "'phi' is not a section coordinate"),
    (["--axes", "theta,theta_dot", "--range", "theta=0.18:0.22"], "differ"),
    (["--range", "0.18,0.22,-0.22,-0.18"], "names no axes"),
])
def test_bad_basin_ranges(rng, message, tmp_path):
    res = runner.invoke(app, ["basin", "simplest", *rng, "--shape", "2,2", "--store", str(tmp_path / "b.zarr")])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: ") and message in res.stderr


def test_basin_old_range_form_still_works(tmp_path):
    args = ["basin", "simplest", "--shape", "2,2", "--steps", "10", "--workers", "0", "--no-discover", "--json"]
    new = runner.invoke(app, args + ["--range", "theta=0.18:0.22", "--range", "theta_dot=-0.22:-0.18",
                                     "--store", str(tmp_path / "a.zarr")])
    old = runner.invoke(app, args + ["--axes", "theta,theta_dot", "--range", "0.18,0.22,-0.22,-0.18",
                                     "--store", str(tmp_path / "b.zarr")])
    assert new.exit_code == old.exit_code == 0, old.output
    assert "deprecated: --range 0.18,0.22,-0.22,-0.18" in old.stderr and "deprecated" not in new.stderr
    import json

    a, b = json.loads(new.stdout), json.loads(old.stdout)
    assert a["grid"] == b["grid"] and a["counts"] == b["counts"]


def test_shell_completion_is_offered():
    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.stdout and "--show-completion" in res.stdout
