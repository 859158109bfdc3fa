"""The reproduction tables: verdict rules, and one paper end to end through the CLI."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gaitcycle.cli.main import app
from gaitcycle.report.reproduce import EXPLAINED, MATCH, UNEXPLAINED, last_unit, make_row, verdict


def test_last_unit_of_printed_decimals():
    assert last_unit("0.970956") == pytest.approx(1e-6)
    assert last_unit("-2.95323") == pytest.approx(1e-5)
    assert last_unit("4.4") == pytest.approx(0.1)
    assert last_unit("1793.6") == pytest.approx(0.1)
    assert last_unit("1.5e-3") == pytest.approx(1e-4)


def test_verdicts():
    assert verdict("0.970956", 0.97095612)[0] == MATCH
    assert verdict("0.970956", 0.9709566)[0] == UNEXPLAINED  # 0.6 units: not a rounding
    assert verdict("0.970956", 0.9709566, "documented cause")[0] == EXPLAINED
    assert verdict(["1.0", "-2.00"], [1.04, -2.004])[0] == MATCH
    with pytest.raises(ValueError):
        verdict(["1.0"], [1.0, 2.0])


def test_rows_without_our_value():
    assert make_row("basin", "Sec. IV", ["-2.5", "-1.5"], None, "empty: see docs").verdict == EXPLAINED
    assert make_row("basin", "Sec. IV", ["-2.5", "-1.5"], None).verdict == UNEXPLAINED


def test_unknown_paper_is_a_clean_error():
    r = CliRunner().invoke(app, ["reproduce", "nosuchpaper"])
    assert r.exit_code == 2 and r.stderr.startswith("error: unknown paper")


@pytest.mark.slow
def test_reproduce_fridman_end_to_end(tmp_path):
    """``reproduce fridman --out`` through the CLI: no unexplained row, at least 8 rows, a match, and the
    time-series figure as PNG and SVG. The table itself is built fast in process (test_torso3_readings) and
    checked row by row in the snapshot test; only the figure files (a closed-loop walk drawn) are new here."""
    r = CliRunner().invoke(app, ["reproduce", "fridman", "--out", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)["fridman"]
    assert out["unexplained"] == 0 and len(out["rows"]) >= 8
    assert any(row["verdict"] == MATCH for row in out["rows"])
    assert (tmp_path / "fridman_time_series.png").exists() and (tmp_path / "fridman_time_series.svg").exists()


@pytest.mark.slow
def test_reproduce_freidovich_same_table_on_1_and_2_cpu_devices(tmp_path):
    """The table that once crashed on a fresh machine: identical rows with 1 and 2 JAX CPU devices,
    each in its own process (the device count is fixed when JAX starts), sharing the kernel cache
    of this run (the second process reads what the first compiled: cold against warm as well)."""
    import os
    import subprocess
    import sys

    rows = {}
    for n in ("1", "2"):
        env = {**os.environ, "GAITCYCLE_CPU_DEVICES": n}
        r = subprocess.run([sys.executable, "-m", "gaitcycle", "reproduce", "freidovich", "--json",
                            "--out", str(tmp_path / n)], env=env, capture_output=True, text=True, timeout=1200)
        assert r.returncode == 0, r.stderr[-2000:]
        table = json.loads(r.stdout)["freidovich"]
        assert table["unexplained"] == 0
        rows[n] = table["rows"]
    assert rows["1"] == rows["2"]
    assert any("reduced search" in row["quantity"] and row["verdict"] == MATCH for row in rows["1"])


def _numbers(text: str) -> list[float] | None:
    """The values of an ``ours``/``printed`` cell ("1.5", "[1, 2]"); None for a cell without one."""
    t = text.strip().strip("[]").replace("−", "-")
    try:
        return [float(v) for v in t.split(",")] if t and t.lower() != "none" else None
    except ValueError:
        return None


def _same_at_printed_digits(printed: str, old: str, new: str) -> bool:
    p, a, b = _numbers(printed), _numbers(old), _numbers(new)
    if a is None or b is None:
        return a is None and b is None
    if p is None or len(a) != len(b):
        return a == b
    units = [last_unit(v) for v in printed.strip().strip("[]").split(",")]
    units = units if len(units) == len(a) else [min(units)] * len(a)
    # the same at the paper's digits, and within a unit of the 7th significant digit we print;
    # both are rounded there, so a hair's change in the value can flip that digit by one: one
    # unit of it is always allowed (a change of rounding, e.g. FMA on or off, did exactly that)
    return all(abs(x - y) <= max(min(0.5 * u, 2e-6 * max(abs(x), 1e-300) + 1e-12), _seventh_digit(x)) * (1 + 1e-9)
               for x, y, u in zip(a, b, units))


def _seventh_digit(x: float) -> float:
    """One unit in the 7th significant digit of x (0 for x = 0)."""
    import math

    return 0.0 if x == 0 else 10.0 ** (math.floor(math.log10(abs(x))) - 6)


@pytest.mark.slow
def test_reproduction_tables_match_their_snapshot(tmp_path):
    """`reproduce all` against tests/data/reproduce_snapshot.json, taken from the code before the
    architecture redesign (issue 15): the same rows, the same verdicts, and every value the same at
    the paper's printed digits (and to a unit in the 7th significant digit we print)."""
    snap = json.loads((Path(__file__).parent / "data" / "reproduce_snapshot.json").read_text())
    r = CliRunner().invoke(app, ["reproduce", "all", "--out", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    now = json.loads(r.stdout)
    assert set(now) == set(snap)
    for paper, table in snap.items():
        rows = now[paper]["rows"]
        assert [(x["quantity"], x["location"], x["printed"]) for x in rows] == \
            [(x["quantity"], x["location"], x["printed"]) for x in table["rows"]], paper
        for old, new in zip(table["rows"], rows):
            where = f"{paper}: {old['quantity']} {old['location']}"
            assert new["verdict"] == old["verdict"], where
            assert _same_at_printed_digits(old["printed"], old["ours"], new["ours"]), (where, old["ours"], new["ours"])
            assert set(new["readings"]) == set(old["readings"]), where
            for k, v in old["readings"].items():
                assert new["readings"][k]["verdict"] == v["verdict"], (where, k)
                assert _same_at_printed_digits(old["printed"], v["ours"], new["readings"][k]["ours"]), (where, k)


def test_snapshot_comparison_rule():
    assert _same_at_printed_digits("0.2310", "0.231", "0.2310001")
    assert not _same_at_printed_digits("0.2310", "0.231", "0.23105")  # half a printed unit off
    assert not _same_at_printed_digits("3.14159", "3.141593", "3.141603")  # beyond the 7th digit
    # the paper printed as finely as our 7th digit: a flip of that digit by one passes, by two fails
    assert _same_at_printed_digits("-3.99563", "21.97754", "21.97753")
    assert not _same_at_printed_digits("-3.99563", "21.97754", "21.97752")
    assert _same_at_printed_digits("[1.0, 2.0]", "[1.000001, 2]", "[1.000001, 2.000001]")
    assert not _same_at_printed_digits("[1.0, 2.0]", "[1, 2]", "[1, 2, 3]")
    assert _same_at_printed_digits("0.84", "none", "none") and not _same_at_printed_digits("0.84", "none", "0.84")


def test_errors_cross_a_process_with_their_reason_hint_and_attributes():
    """A paper of ``reproduce all`` runs in a process of its own, and its error is raised in the caller
    (``reproduce_papers``): pickled, each error keeps its reason and hint (the CLI prints both) and what
    a subclass adds, not only the joined message."""
    import pickle

    from gaitcycle.cli.common import CliError
    from gaitcycle.cycles.gait import GaitNotFound
    from gaitcycle.errors import ComputationError, RefusedResult, UsageError

    for cls in (UsageError, ComputationError, RefusedResult, CliError):
        e = pickle.loads(pickle.dumps(cls("the reason", "the hint")))
        assert type(e) is cls and (e.reason, e.hint, str(e)) == ("the reason", "the hint", "the reason. the hint")
    e = pickle.loads(pickle.dumps(GaitNotFound("no gait", "try a guess", result="kept")))
    assert (e.reason, e.hint, e.result) == ("no gait", "try a guess", "kept")


def test_ctrl_c_during_reproduce_all_stops_its_paper_processes(tmp_path):
    """``reproduce all`` runs its papers in processes of their own (spawned; issue 17): a real SIGINT to
    the command's process alone, as ``gaitcycle serve`` passes one on, gives exit 130 and the one-line
    message, and leaves no paper process running (a few seconds: it stops as the papers start)."""
    import os
    import shutil
    import signal
    import subprocess
    import sys
    import time

    import psutil

    from gaitcycle.report.reproduce import PAPERS

    expected = min(len(PAPERS), os.cpu_count() or 1)
    if expected < 2:
        pytest.skip("one core: the papers run one after the other in the command's own process")
    script = shutil.which("gaitcycle", path=os.path.dirname(sys.executable))
    p = subprocess.Popen([script, "reproduce", "all", "--out", str(tmp_path / "figures")], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    me = psutil.Process(p.pid)
    deadline = time.monotonic() + 180
    papers = []
    while time.monotonic() < deadline and len(papers) < expected:
        time.sleep(0.5)
        # the paper processes run gaitcycle's engine: they have imported JAX (the resource tracker has not)
        papers = [c for c in me.children(recursive=True) if c.is_running() and "jax" in " ".join(
            m.path for m in _maps(c))]
    assert len(papers) == expected, f"{len(papers)} of the {expected} paper processes started"
    os.kill(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("interrupted: `gaitcycle reproduce") and "run it again" in lines[0], err
    gone, alive = psutil.wait_procs(papers, timeout=30)
    assert not alive, [c.pid for c in alive]


def _maps(proc):
    import psutil

    try:
        return proc.memory_maps()
    except (psutil.Error, OSError):
        return []
