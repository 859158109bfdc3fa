"""Bad input, systematically: every class gets a clear message and its documented exit code or exception.

CLI (in process, through ``typer.testing.CliRunner``, which goes through the same group
boundary as the installed script): each case checks the exit code (2 usage, 1 the
computation failed), ``error:`` on stderr (and ``hint:`` for usage errors), no traceback
anywhere, and that nothing was written to the case's folder. API: each case checks the
documented exception type (``gc.UsageError``, a ``ValueError``) or status.

Distinct classes of bad input: 68 through the CLI (``CLI_CASES``) and 33 through the
Python API (``API_CASES``): 101 in all (``test_the_count_of_classes`` keeps the count honest).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

import gaitcycle as gc
from gaitcycle.cli.main import app

runner = CliRunner()
G = "0.2003109005,-0.1998324730,0.4006218010,-0.0158"  # near the long gait of the simplest walker at 0.009
B = ["basin", "simplest", "--axes", "theta,theta_dot", "--workers", "0"]
BR = ["--range", "0.18,0.22,-0.22,-0.18"]
BS = ["--shape", "4,4"]

# (class, args, exit code, words in the error); "{d}" is the case's own empty folder
CLI_CASES = [
    # non-numbers, NaN and inf in numeric options
    ("set: not a number", ["cycle", "simplest", "--set", "slope=abc"], 2, "not a number"),
    ("set: NaN", ["cycle", "simplest", "--set", "slope=nan"], 2, "not a number"),
    ("set: inf", ["cycle", "simplest", "--set", "slope=inf"], 2, "not a number"),
    ("set: overflows to inf", ["cycle", "simplest", "--set", "slope=1e999"], 2, "finite"),
    ("set: empty value", ["cycle", "simplest", "--set", "slope="], 2, "not a number"),
    ("float option: NaN", ["cycle", "simplest", "--tol", "nan"], 2, "--tol"),
    ("float option: inf", ["cycle", "simplest", "--tol", "inf"], 2, "--tol"),
    ("float option: not a number", ["cycle", "simplest", "--tol", "small"], 2, "--tol"),
    ("int option: not a number", ["simulate", "simplest", "--steps", "abc"], 2, "--steps"),
    ("int option: NaN", ["cycle", "simplest", "--period", "nan"], 2, "--period"),
    ("vector: NaN component", ["cycle", "simplest", "--guess", "nan,0,0,0"], 2, "not a number"),
    ("vector: inf component", ["simulate", "simplest", "--x0", "0.2,-inf,0.4,0", "--steps", "1"], 2, "not a number"),
    ("range: NaN", B + ["--range", "nan,0.2,-0.2,-0.1", "--store", "{d}/b.zarr"] + BS, 2, "not a number"),
    ("continue --to: NaN", ["continue", "simplest", "--param", "slope", "--to", "nan"], 2, "not a number"),
    ("continue --ds: NaN", ["continue", "simplest", "--param", "slope", "--to", "0.01", "--ds", "nan"], 2, "--ds"),
    ("orbit range: inf", ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.01", "inf"], 2, "not a number"),
    # physical parameters
    ("negative mass", ["cycle", "compass", "--set", "hip_mass=-1"], 2, "masses must be positive"),
    ("zero mass", ["cycle", "compass", "--set", "leg_mass=0"], 2, "masses must be positive"),
    ("negative length", ["cycle", "compass", "--set", "a=-0.5"], 2, "lengths must be positive"),
    ("zero length", ["cycle", "rimless", "--set", "leg_length=0"], 2, "outside its valid range"),
    ("a + b != leg_length", ["cycle", "compass", "--set", "a=0.3"], 2, "must equal leg_length"),
    ("rimless: slope not below alpha", ["cycle", "rimless", "--set", "slope=0.5"], 2, "must be smaller than alpha"),
    ("torso3: r not below L", ["cycle", "torso3", "--set", "r=0.7"], 2, "must be below L"),
    ("slope at 90 deg", ["cycle", "compass", "--set", "slope=90deg"], 2, "below 90 deg"),
    ("slope beyond 90 deg", ["simulate", "compass", "--set", "slope=-120deg"], 2, "below 90 deg"),
    ("uphill slope, simplest", ["cycle", "simplest", "--set", "slope=-0.01"], 2, "downhill"),
    ("uphill slope, rimless", ["cycle", "rimless", "--set", "slope=-0.05"], 2, "downhill"),
    ("deg suffix on a non-angle", ["cycle", "rimless", "--set", "gravity=3deg"], 2, "only allowed on angles"),
    # guesses
    ("guess: too few values", ["cycle", "simplest", "--guess", "0.2,-0.2"], 2, "needs 4 values"),
    ("guess: too many values", ["cycle", "simplest", "--guess", "0.2,-0.2,0.4,0,1"], 2, "needs 4 values"),
    ("guess: empty", ["cycle", "simplest", "--guess", ","], 2, "needs 4 values"),
    ("guess: far from any gait", ["cycle", "simplest", "--guess", "0.2,0.3,0.4,0.0"], 1, "does not complete"),
    ("guess: Newton out of iterations", ["cycle", "simplest", "--guess", "0.2,-0.2,0.4,-0.0158", "--max-iter", "1"], 1,
     "--max-iter"),
    # periods, steps and shapes
    ("period 0", ["cycle", "simplest", "--period", "0"], 2, "--period must be in 1..1000"),
    ("period negative", ["cycle", "simplest", "--period", "-3"], 2, "--period"),
    ("period not an integer", ["cycle", "simplest", "--period", "1.5"], 2, "--period"),
    ("period absurdly large", ["cycle", "simplest", "--period", "1000000000000"], 2, "--period must be in 1..1000"),
    ("steps 0", ["simulate", "simplest", "--steps", "0"], 2, "--steps must be >= 1"),
    ("steps negative", ["animate", "simplest", "--steps", "-2", "--out", "{d}/w.gif"], 2, "--steps"),
    ("steps absurdly large", ["simulate", "simplest", "--steps", "1000000000"], 2, "too large for this machine"),
    ("steps large: needs --yes", ["simulate", "simplest", "--steps", "200000"], 2, "--yes"),
    ("shape 0", B + BR + ["--shape", "0,10", "--store", "{d}/b.zarr"], 2, "--shape must be >= 2"),
    ("shape not an integer", B + BR + ["--shape", "4,x", "--store", "{d}/b.zarr"], 2, "not an integer"),
    ("shape wrong count", B + BR + ["--shape", "4", "--store", "{d}/b.zarr"], 2, "--shape needs 2 integers"),
    ("shape absurdly large", B + BR + ["--shape", "100000,100000", "--store", "{d}/b.zarr"], 2, "too large for this machine"),
    ("orbit --n absurdly large", ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.01", "0.02", "--n", "100000000"],
     2, "too large for this machine"),
    ("continue --max-points 0", ["continue", "simplest", "--param", "slope", "--to", "0.01", "--max-points", "0"], 2,
     "--max-points must be in 2..100000"),
    ("continue: a long job needs --yes", ["continue", "simplest", "--param", "slope", "--to", "0.01", "--max-points", "50000"],
     2, "--yes"),
    # ranges
    ("range reversed", B + ["--range", "0.22,0.18,-0.22,-0.18", "--store", "{d}/b.zarr"] + BS, 2, "reversed"),
    ("range empty", B + ["--range", "0.2,0.2,-0.22,-0.18", "--store", "{d}/b.zarr"] + BS, 2, "empty"),
    ("range wrong count", B + ["--range", "0.18,0.22,-0.22", "--store", "{d}/b.zarr"] + BS, 2, "--range needs 4 numbers"),
    ("orbit range reversed", ["orbit-diagram", "simplest", "--param", "slope", "--range", "0.02", "0.01"], 2, "LO < HI"),
    ("continue: empty interval", ["continue", "simplest", "--param", "slope", "--to", "0.009"], 2, "equals the start value"),
    # output paths, checked before any computation
    ("out: directory does not exist", ["simulate", "simplest", "--steps", "1", "--out", "{d}/no/such/w.csv"], 2, "cannot write"),
    ("out: an existing directory", ["report", "simplest", "--out", "{d}"], 2, "existing directory"),
    ("out: wrong extension", ["simulate", "simplest", "--steps", "1", "--out", "{d}/w.txt"], 2, "unknown extension"),
    ("out: no extension", ["animate", "simplest", "--out", "{d}/walk"], 2, "no file extension"),
    ("plot: wrong extension", ["continue", "simplest", "--param", "slope", "--to", "0.01", "--plot", "{d}/b.bmp"], 2,
     "unknown extension"),
    ("store: a file", B + BR + BS + ["--store", "{d}/file.txt"], 2, "is a file"),
    ("store: holds something else", B + BR + BS + ["--store", "{d}/other"], 2, "not a Zarr store"),
    # flags, names and conflicts
    ("unknown flag", ["cycle", "simplest", "--bogus"], 2, "No such option"),
    ("unknown command", ["walk", "simplest"], 2, "No such command"),
    ("unknown model", ["cycle", "nosuchmodel"], 2, "unknown model"),
    ("unknown parameter", ["cycle", "simplest", "--set", "mass=2"], 2, "no parameter 'mass'"),
    ("unknown gait name", ["cycle", "simplest", "--gait", "sprint"], 2, "no catalogued gait 'sprint'"),
    ("missing required option", ["continue", "simplest", "--to", "0.01"], 2, "Missing option"),
    ("set without '='", ["cycle", "simplest", "--set", "slope"], 2, "NAME=VALUE"),
    ("set twice", ["cycle", "simplest", "--set", "slope=0.009", "--set", "slope=0.01"], 2, "given twice"),
    ("conflict: --guess and --x0", ["animate", "simplest", "--guess", G, "--x0", G, "--out", "{d}/w.gif"], 2, "not both"),
    ("conflict: --guess and --gait", ["cycle", "simplest", "--guess", G, "--gait", "long"], 2, "not both"),
]
assert len({c[0] for c in CLI_CASES}) == len(CLI_CASES) == 70


def _files(d):
    return sorted(os.path.relpath(os.path.join(r, f), d) for r, _, fs in os.walk(d) for f in fs)


@pytest.mark.parametrize("name,args,code,words", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input(tmp_path, name, args, code, words):
    d = tmp_path / "case"
    d.mkdir()
    (d / "file.txt").write_text("not a store")
    (d / "other").mkdir()
    (d / "other" / "notes.txt").write_text("someone else's folder")
    before = _files(d)
    r = runner.invoke(app, [a.replace("{d}", str(d)) for a in args])
    assert r.exit_code == code, r.output
    assert r.stderr.startswith("error: "), r.stderr
    assert words in r.stderr, r.stderr
    if code == 2:
        assert "\nhint: " in r.stderr, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    assert _files(d) == before, "a failed command wrote a file"


def test_a_broken_model_rule_is_a_usage_error_with_its_remedy():
    """A parameter set that breaks a model's own rule (the compass's a + b = l) is reported as a bad
    parameter is: a UsageError (exit 2) whose reason names the rule and whose hint is the fix."""
    with pytest.raises(gc.UsageError) as info:
        C.make_params({"a": 0.3})
    assert "a + b = 0.3 + 0.5 = 0.8 m must equal leg_length = 1 m" in info.value.reason
    assert info.value.hint == "set b = 0.7 or leg_length = 0.8"
    r = runner.invoke(app, ["cycle", "compass", "--set", "a=0.3", "--json"])
    assert r.exit_code == 2
    err = json.loads(r.stdout)
    assert err["kind"] == "usage" and "must equal leg_length" in err["error"] and err["hint"] == "set b = 0.7 or leg_length = 0.8"
    assert gc.find_gait(C, params={"a": 0.3, "b": 0.7}, throw=False).params["b"] == 0.7  # the remedy is valid


def test_a_user_models_plain_value_error_check_is_a_usage_error():
    """A user's model whose check raises a plain ValueError: make_params reports it as a UsageError,
    with the model's name and the check's own message."""
    import dataclasses

    def check(v):
        if v["slope"] > 0.01:
            raise ValueError(f"slope = {v['slope']:g} is too steep for this walker")

    m = dataclasses.replace(M, name="steep_check", check=check)
    assert float(m.make_params({"slope": 0.005})["slope"]) == 0.005
    with pytest.raises(gc.UsageError, match="model 'steep_check': slope = 0.02 is too steep for this walker") as info:
        m.make_params({"slope": 0.02})
    assert info.value.hint


def test_json_errors_are_parseable_on_stdout():
    r = runner.invoke(app, ["cycle", "simplest", "--set", "slope=nan", "--json"])
    assert r.exit_code == 2
    err = json.loads(r.stdout)
    assert err["kind"] == "usage" and "not a number" in err["error"] and err["hint"]
    assert r.stderr.startswith("error: ")
    r = runner.invoke(app, ["cycle", "simplest", "--guess", "0.2,0.3,0.4,0.0", "--json"])
    assert r.exit_code == 1
    err = json.loads(r.stdout)
    assert err["kind"] == "computation" and "no gait found" in err["error"]


def test_a_period_that_is_a_multiple_is_reported_at_its_minimal_period():
    r = runner.invoke(app, ["cycle", "simplest", "--period", "2", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["k"] == 1 and len(out["step_times"]) == 1 and "minimal period" in out["note"]
    assert out["period"] == pytest.approx(3.882464, abs=1e-6)


# ----------------------------------------------------------------------------- the boundary


def _boom(exc):
    def f(*a, **k):
        raise exc

    return f


def test_internal_error_is_one_line_naming_exception_command_and_version(monkeypatch):
    monkeypatch.setattr(gc.models, "get_model", _boom(ZeroDivisionError("division by zero")))
    r = runner.invoke(app, ["cycle", "simplest"])
    assert r.exit_code == 1
    assert "Traceback" not in r.output
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith("error: internal error in `gaitcycle cycle` (gaitcycle ")
    assert "ZeroDivisionError: division by zero" in lines[0]
    assert "--debug" in r.stderr and "GAITCYCLE_DEBUG=1" in r.stderr


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback(monkeypatch, how):
    monkeypatch.setattr(gc.models, "get_model", _boom(ZeroDivisionError("division by zero")))
    if how == "env":
        monkeypatch.setenv("GAITCYCLE_DEBUG", "1")
    r = runner.invoke(app, (["--debug"] if how == "flag" else []) + ["cycle", "simplest"])
    assert r.exit_code == 1
    assert "Traceback" in r.stderr and "ZeroDivisionError" in r.stderr


def test_ctrl_c_exits_130_with_one_line(monkeypatch):
    monkeypatch.setattr(gc.models, "get_model", _boom(KeyboardInterrupt()))
    r = runner.invoke(app, ["cycle", "simplest"])
    assert r.exit_code == 130
    assert [ln for ln in r.stderr.splitlines() if ln.strip()] == [ln for ln in r.stderr.splitlines() if "interrupted" in ln]
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1 and "Traceback" not in r.output


def test_ctrl_c_while_writing_leaves_no_file(tmp_path, monkeypatch):
    import csv

    real = csv.writer

    class Interrupted:
        def __init__(self, fh):
            self.w, self.n = real(fh), 0

        def writerow(self, row):
            self.n += 1
            if self.n == 50:
                raise KeyboardInterrupt
            self.w.writerow(row)

    monkeypatch.setattr(csv, "writer", Interrupted)
    out = tmp_path / "walk.csv"
    r = runner.invoke(app, ["simulate", "simplest", "--steps", "1", "--out", str(out)])
    assert r.exit_code == 130 and "interrupted" in r.stderr
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_an_io_failure_is_one_line(monkeypatch):
    monkeypatch.setattr(gc.models, "get_model", _boom(OSError(28, "No space left on device")))
    r = runner.invoke(app, ["cycle", "simplest"])
    assert r.exit_code == 1 and r.stderr.startswith("error: No space left on device") and "Traceback" not in r.output


def test_a_computation_error_from_any_module_exits_1(monkeypatch):
    monkeypatch.setattr(gc.models, "get_model", _boom(gc.RefusedResult("the cycle has period 0", "start elsewhere")))
    r = runner.invoke(app, ["cycle", "simplest", "--json"])
    assert r.exit_code == 1
    assert json.loads(r.stdout) == {"error": "the cycle has period 0", "hint": "start elsewhere", "kind": "refused"}
    assert r.stderr == "error: the cycle has period 0\nhint: start elsewhere\n"


def test_json_is_strict():
    from gaitcycle.cli.common import emit_json, strict_json

    obj = {"a": float("nan"), "b": [np.inf, 1.5, -np.inf], "c": np.float64("nan"), "d": np.array([1.0, np.nan]),
           "e": np.int64(3), "f": (True, None, "x")}
    assert strict_json(obj) == {"a": None, "b": [None, 1.5, None], "c": None, "d": [1.0, None], "e": 3,
                                "f": [True, None, "x"]}

    def no_constants(name):
        raise AssertionError(f"{name} in JSON output")

    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        emit_json(obj)
    json.loads(buf.getvalue(), parse_constant=no_constants)


# ----------------------------------------------------------------------------- the real entry point


def test_real_entry_point_exit_codes_without_traceback(tmp_path):
    env = {**os.environ, "HOME": str(tmp_path)}
    for args, code in ((["cycle", "simplest", "--set", "slope=abc"], 2), (["cycle", "--bogus"], 2),
                       (["cycle", "simplest", "--set", "slope=0.009", "--guess", "0.2,0.3,0.4,0.0", "--json"], 1)):
        r = subprocess.run([sys.executable, "-m", "gaitcycle", *args], capture_output=True, text=True, timeout=300, env=env)
        assert r.returncode == code, r.stderr
        assert r.stderr.startswith("error: ") and "Traceback" not in r.stdout + r.stderr
        if "--json" in args:
            assert json.loads(r.stdout)["kind"] == "computation"


# ----------------------------------------------------------------------------- the Python API

M = gc.models.simplest
C = gc.models.compass
P = M.make_params({"slope": 0.009})
X = [0.2003109005, -0.1998324730, 0.4006218010, -0.0158]

API_CASES = [
    ("params: a list", lambda: gc.find_gait(M, params=[0.009])),
    ("params: a string value", lambda: M.make_params({"slope": "steep"})),
    ("params: an array value", lambda: M.make_params({"slope": np.ones(3)})),
    ("params: a complex value", lambda: M.make_params({"slope": 0.01j})),
    ("params: a non-string key", lambda: M.make_params({1: 0.01})),
    ("params: unknown key", lambda: M.make_params({"mass": 1.0})),
    ("params: NaN", lambda: M.make_params({"slope": math.nan})),
    ("params: out of range", lambda: C.make_params({"slope": 2.0})),
    ("params: a + b != l", lambda: C.make_params({"a": 0.3})),
    ("params: missing key in stride", lambda: gc.stride(M.system, X, {})),
    ("params: not a mapping in stride", lambda: gc.stride(M.system, X, [0.009])),
    ("params: not a mapping in simulate", lambda: gc.simulate(M.system, X, 0.009, 1)),
    ("state: wrong length", lambda: gc.stride(M.system, X[:3], P)),
    ("state: wrong ndim", lambda: gc.stride(M.system, [X], P)),
    ("state: strings", lambda: gc.stride(M.system, ["a", "b", "c", "d"], P)),
    ("state: complex", lambda: gc.stride(M.system, np.array(X) * 1j, P)),
    ("batch: wrong ndim", lambda: gc.stride_batch(M.system, np.array(X), P)),
    ("batch: wrong width", lambda: gc.stride_batch(M.system, np.zeros((2, 3)), P)),
    ("batch: no states", lambda: gc.stride_batch(M.system, np.zeros((0, 4)), P)),
    ("batch: lanes 0", lambda: gc.stride_batch(M.system, np.zeros((2, 4)), P, lanes=0)),
    ("batch: devices 0", lambda: gc.stride_batch(M.system, np.zeros((2, 4)), P, devices=0)),
    ("simulate: NaN start", lambda: gc.simulate(M.system, [math.nan, 0, 0, 0], P, 3)),
    ("simulate: steps 0", lambda: gc.simulate(M.system, X, P, 0)),
    ("simulate: steps a bool", lambda: gc.simulate(M.system, X, P, True)),
    ("find_gait: NaN guess", lambda: gc.find_gait(M, [math.nan, 0, 0, 0])),
    ("find_gait: unknown gait", lambda: gc.find_gait(M, gait="sprint")),
    ("find_gait: period 0", lambda: gc.find_gait(M, k=0)),
    ("find_gait: period absurdly large", lambda: gc.find_gait(M, k=10**6)),
    ("find_gait: period not an integer", lambda: gc.find_gait(M, k=1.5)),
    ("find_gait: not a model", lambda: gc.find_gait(42)),
    ("find_gait: no such model", lambda: gc.find_gait("no-such-walker")),
    ("simulate: not a model", lambda: gc.simulate(42, [0.2, -0.2, 0.4, -0.02], None, 1)),
    ("simulate: unknown parameter", lambda: gc.simulate("simplest", [0.2, -0.2, 0.4, -0.02], {"slop": 0.01}, 1)),
    ("integrator: bad settings", lambda: gc.Integrator(rtol=0.0)),
    ("lean integrator: bad settings", lambda: gc.LeanDOP853(t_max=math.inf)),
    ("newton: bad settings", lambda: gc.Newton(tol=math.nan)),
]
assert len({c[0] for c in API_CASES}) == len(API_CASES) == 36
PLAIN_VALUE_ERROR = {"lean integrator: bad settings"}  # the lean stepper's own


@pytest.mark.parametrize("name,call", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_bad_input(name, call):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value)  # a message
    if name not in PLAIN_VALUE_ERROR:
        assert isinstance(info.value, gc.UsageError), type(info.value)


@pytest.mark.parametrize(
    "settings",
    [dict(rtol=math.nan), dict(rtol=1.5), dict(rtol="1e-8"), dict(atol=-1.0), dict(atol=math.inf), dict(t_max=0.0),
     dict(max_steps=0), dict(max_steps=1.5), dict(max_steps=True)],
)
@pytest.mark.parametrize("cls", [gc.Integrator, gc.LeanDOP853])
def test_integrator_settings_are_checked_at_construction(cls, settings):
    with pytest.raises(ValueError, match=next(iter(settings))):
        cls(**settings)


def test_nan_state_is_a_status_not_an_exception():
    s = gc.stride(M.system, [math.nan, 0.0, 0.0, 0.0], P, integrator=gc.LeanDOP853())
    assert int(s.status) != int(gc.StrideStatus.STRIKE) and not np.any(np.isfinite(np.asarray(s.x_plus)))


def test_the_count_of_classes():
    assert len(CLI_CASES) + len(API_CASES) == 106 >= 40


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["0", "1"])
def test_ctrl_c_during_basin_prints_one_line_and_the_store_resumes(tmp_path, workers):
    """A real SIGINT to the process group of the installed ``gaitcycle basin`` script mid-run (in process and
    with one Dask worker): exit 130, one stderr line naming the resume, and a rerun completes the store.
    The fast Ctrl-C cases raise KeyboardInterrupt in process; only this one signals a live process tree."""
    import signal
    import time

    import shutil

    store = tmp_path / "b.zarr"
    script = shutil.which("gaitcycle", path=os.path.dirname(sys.executable))  # the installed script, as a user runs it
    args = [script, "basin", "simplest",
            "--range", "theta=0.15:0.25", "--range", "theta_dot=-0.25:-0.15", "--shape", "60,60", "--steps", "60", "--chunk", "16",
            "--workers", workers, "--store", str(store), "--no-discover"]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and not (store / "chunk_done").exists():
        time.sleep(0.5)
    time.sleep(3.0)
    os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group, Dask workers too
    out, err = p.communicate(timeout=240)
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("interrupted: `gaitcycle basin`") and "resume" in lines[0], err
    r = subprocess.run(args + ["--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["store"] == str(store)


def test_atomic_output_gets_the_mode_of_an_ordinary_new_file(tmp_path):
    import os
    import stat

    from gaitcycle.cli.common import write_output

    target = tmp_path / "out.csv"
    write_output(target, lambda tmp: tmp.write_text("x\n"))
    plain = tmp_path / "plain.csv"
    plain.write_text("x\n")
    assert stat.S_IMODE(os.stat(target).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "plain.csv"]  # no temporary file left
