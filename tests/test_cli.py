"""The CLI end to end: JSON contract, both gaits, and every error path (no tracebacks)."""

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from gaitcycle.cli.main import app

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_cycle_json_prints_the_long_gait():
    r = run("cycle", "simplest", "--set", "slope=0.009", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for key in ("model", "params", "state", "period", "multipliers", "trivial_multipliers", "stable", "residual", "iterations"):
        assert key in out
    assert out["model"] == "simplest" and out["stable"] is True
    assert out["state"][0] == pytest.approx(0.2003109005, abs=1e-9)
    assert out["period"] == pytest.approx(3.882464, abs=1e-6)
    re_, im_ = out["multipliers"][0]
    assert re_ == pytest.approx(-0.19010, abs=1e-5) and abs(im_) == pytest.approx(0.55760, abs=1e-5)
    assert len(out["trivial_multipliers"]) == 2


def test_cycle_with_guess_prints_the_short_gait():
    r = run("cycle", "simplest", "--set", "slope=0.009", "--guess", "0.1939,-0.2039,0.3879,-0.0151", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["state"][0] == pytest.approx(0.1939373698, abs=1e-9)
    assert out["period"] == pytest.approx(3.096106, abs=1e-6)
    mods = sorted(abs(complex(*m)) for m in out["multipliers"])
    assert mods == pytest.approx([0.45959, 4.00386], abs=1e-5)
    assert out["stable"] is False


def test_slope_in_degrees_is_converted():
    r = run("cycle", "simplest", "--set", "slope=0.5156620156deg", "--json")  # 0.009 rad
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["params"]["slope"] == pytest.approx(0.009, rel=1e-9)


def test_text_output_and_gaits_command():
    r = run("gaits", "simplest")
    assert r.exit_code == 0, r.output
    assert "[long]" in r.stdout and "[short]" in r.stdout and "stable" in r.stdout


def test_models_lists_parameters_with_units():
    r = run("models", "--json")
    assert r.exit_code == 0
    models = {m["name"]: m for m in json.loads(r.stdout)}
    assert "simplest" in models and "rimless" in models
    slope = models["simplest"]["params"][0]
    assert slope["name"] == "slope" and slope["unit"] == "rad" and slope["default"] == 0.009


def test_simulate_reports_strikes_and_writes_csv(tmp_path):
    out = tmp_path / "walk.csv"
    r = run("simulate", "simplest", "--steps", "3", "--out", str(out), "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["steps_completed"] == 3 and res["fell"] is False and len(res["strike_times"]) == 3
    lines = out.read_text().splitlines()
    assert lines[0].startswith("t,stride,theta") and len(lines) > 100


def test_simulate_reports_a_fall():
    r = run("simulate", "simplest", "--steps", "5", "--x0", "0.2,0.3,0.4,0.0", "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["fell"] is True and res["fell_at_stride"] == 0 and "hip" in res["reason"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (("cycle", "nosuchmodel"), "unknown model"),
        (("cycle", "simplest", "--set", "mass=2"), "no parameter 'mass'"),
        (("cycle", "simplest", "--set", "slope=abc"), "not a number"),
        (("cycle", "simplest", "--set", "slope"), "NAME=VALUE"),
        (("cycle", "simplest", "--set", "slope=-0.01"), "outside its valid range"),
        (("cycle", "rimless", "--set", "gravity=3deg"), "only allowed on angles"),
        (("cycle", "simplest", "--guess", "0.2,-0.2"), "needs 4 values"),
        (("cycle", "simplest", "--guess", "0.2,0.3,0.4,0.0"), "does not complete"),
        (("cycle", "simplest", "--guess", "0.2,-0.2,0.4,-0.0158", "--max-iter", "1"), "did not converge"),
        (("cycle", "rimless", "--set", "alpha=0.3", "--set", "slope=0.02", "--set", "leg_length=0.7"), "rolled back"),
        (("cycle", "simplest", "--period", "0"), "--period"),
        (("simulate", "simplest", "--steps", "0"), "--steps"),
        (("simulate", "simplest", "--x0", "1,2"), "needs 4 values"),
        (("simulate", "simplest", "--out", "/nonexistent/dir/x.csv", "--steps", "1"), "cannot write"),
        (("cycle", "rimless", "--set", "slope=0.5", "--set", "alpha=0.4"), "smaller than alpha"),
    ],
)
def test_errors_are_one_line_reasons_with_hints(args, needle):
    r = run(*args)
    # exit 1: the computation failed (no gait from the guess); exit 2: the input is wrong
    failed = needle in ("does not complete", "did not converge", "rolled back")
    assert r.exit_code == (1 if failed else 2), r.output
    err = r.stderr
    assert err.startswith("error: ") and needle in err, err
    assert "hint: " in err
    assert "Traceback" not in r.output


def test_every_command_has_help():
    for cmd in ("models", "cycle", "gaits", "simulate"):
        r = run(cmd, "--help")
        assert r.exit_code == 0 and "--json" in r.stdout


def test_installed_script_runs():
    r = subprocess.run([sys.executable, "-m", "gaitcycle", "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "cycle" in r.stdout


@pytest.mark.parametrize("args, read", [(["models", "--json"], 5), (["cycle", "simplest", "--json"], 0)])
def test_a_reader_that_closes_stdout_early_is_not_an_error(args, read):
    """`gaitcycle models --json | head -c 5`: the pipe closes under the command's output. The
    computing command (JAX imported: it ends through ``cli.main._exit``'s flush and
    ``os._exit``) finds its pipe closed before it writes anything."""
    proc = subprocess.Popen([sys.executable, "-m", "gaitcycle", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    if read:
        proc.stdout.read(read)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0
    assert "error" not in err.lower() and "Traceback" not in err


EXIT_DRIVER = r"""
import atexit, sys
atexit.register(lambda: print("exit handlers ran", file=sys.stderr))
sys.argv = ["gaitcycle", *sys.argv[1:]]
from gaitcycle.cli.main import main
main()
"""


@pytest.mark.parametrize("args, code", [(["cycle", "simplest", "--json"], 0),
                                        (["cycle", "simplest", "--max-iter", "1", "--json"], 1)])
def test_a_command_that_computed_ends_with_its_status_its_whole_output_and_its_exit_handlers(args, code):
    """A command that imported JAX ends with ``os._exit`` (``cli.main._exit``: no interpreter
    teardown), after the exit handlers ran and stdout and stderr were flushed: the same status,
    the whole JSON result or error, and a handler registered by the caller still runs."""
    r = subprocess.run([sys.executable, "-c", EXIT_DRIVER, *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == code, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert ("state" in out) if code == 0 else (out["kind"] == "computation" and "Newton" in out["error"])
    assert r.stderr.strip().splitlines()[-1] == "exit handlers ran"
    if code:
        assert r.stderr.startswith("error: no gait found")


def test_the_exit_status_is_the_one_sys_exit_gives(capsys):
    from gaitcycle.cli.main import _exit_status

    assert [_exit_status(c) for c in (None, 0, 2, 130)] == [0, 0, 2, 130]
    assert _exit_status("stopped") == 1 and capsys.readouterr().err == "stopped\n"
