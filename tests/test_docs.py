"""The documentation site builds strictly, and the tutorials run.

The tutorials are jupytext percent scripts (``examples/tour_*.py``). Each is converted to a
notebook in a temporary folder by jupytext and executed there by nbmake (``pytest --nbmake
--overwrite``, in a subprocess, so the executed notebook keeps its outputs). The site is then
built with ``mkdocs build --strict`` from ``mkdocs.yml`` into a temporary folder, with those
notebooks (``GAITCYCLE_DOCS_NOTEBOOKS``): executed if their tests ran before it in this module
(the full suite), as plain conversions otherwise (``-m "not slow"``), so the tutorials run once,
not twice. ``--strict`` turns every warning into a failure: a broken link, a missing anchor, an
API name mkdocstrings cannot resolve, a nav entry without a page.

The docs tools are in the ``test`` extra (through ``gaitcycle[docs]``), so a missing one fails
these tests rather than skipping them.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TUTORIALS = ("tour_simplest", "tour_papers", "tour_own_walker")


@pytest.fixture(scope="module")
def notebooks(tmp_path_factory):
    """The tutorials as notebooks (not executed yet), in a folder of their own."""
    import jupytext

    folder = tmp_path_factory.mktemp("notebooks")
    for name in TUTORIALS:
        jupytext.write(jupytext.read(ROOT / "examples" / f"{name}.py"), folder / f"{name}.ipynb")
    return folder


def _outputs(path: Path) -> str:
    """Every text output of an executed notebook, joined."""
    nb = json.loads(path.read_text())
    out = []
    for cell in nb["cells"]:
        for o in cell.get("outputs", []):
            text = o.get("text") or o.get("data", {}).get("text/plain", "")
            out.append("".join(text) if isinstance(text, list) else text)
    return "\n".join(out)


def _execute(notebooks: Path, name: str) -> str:
    """Run one notebook with nbmake; return its text outputs."""
    nb = notebooks / f"{name}.ipynb"
    # a fresh pytest in the notebooks' folder: no repository config (addopts, xdist), no cache dir
    cmd = [sys.executable, "-m", "pytest", "--nbmake", "--overwrite", "--nbmake-timeout=900", "-q",
           "-p", "no:cacheprovider", "-o", "addopts=", str(nb)]
    r = subprocess.run(cmd, cwd=notebooks, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, f"{name} failed under nbmake:\n{r.stdout[-6000:]}\n{r.stderr[-2000:]}"
    return _outputs(nb)


# Each tutorial, executed cold, takes 40-120 s (mostly compiling: continuation, the reduced VHC
# equation, the nested Melnikov jets); the fast tier still builds the site with them unexecuted.
@pytest.mark.slow
def test_tutorial_simplest_runs(notebooks):
    """The simplest walker end to end, as published: the gait, multipliers, the period doubling
    on the slope branch, the cascade and the basin, with the numbers its text quotes."""
    out = _execute(notebooks, "tour_simplest")
    assert "period (dimensionless): 3.882464" in out
    assert "stable: True" in out
    assert re.search(r"period-doubling at slope 0\.015088", out)
    assert "period 2:" in out
    assert "long (period 1)" in out


@pytest.mark.slow
def test_tutorial_papers_runs(notebooks):
    """The compass gait and the three papers' methods, with the printed values they compare to."""
    out = _execute(notebooks, "tour_papers")
    assert "q(0+), qdot(0+): [ 0.21689 -0.31708 -1.08428 -0.39728]" in out
    assert "theta0 = 0.9709561" in out
    assert "lambda* = -66.842" in out
    assert "the printed 0.8377 possible: False" in out


@pytest.mark.slow
def test_tutorial_own_walker_runs(notebooks):
    """A walker from its energies: the same gait as the built-in compass model (closed forms)."""
    out = _execute(notebooks, "tour_own_walker")
    m = re.search(r"max state difference: ([0-9.e+-]+)", out)
    assert m and float(m.group(1)) < 1e-8, out


def test_site_builds_strictly(notebooks, tmp_path):
    """``mkdocs build --strict``: every page, the API reference from the docstrings, the CLI
    reference from the commands' help, the tutorials, the benchmarks and the changelog."""
    site = tmp_path / "site"
    env = {**os.environ, "GAITCYCLE_DOCS_NOTEBOOKS": str(notebooks), "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                        "-d", str(site)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"mkdocs build --strict failed:\n{r.stdout[-4000:]}\n{r.stderr[-8000:]}"
    assert not re.search(r"^(WARNING|ERROR)", r.stderr, re.M), r.stderr[-8000:]

    def page(path):
        return (site / path / "index.html").read_text()

    # the API reference: every top-level public name has its own heading
    import gaitcycle as gc

    api = page("api")
    documented = {n for n in gc.__all__ if n != "models"}
    missing = sorted(n for n in documented if f'id="gaitcycle.{n}"' not in api)
    assert not missing, f"top-level names without an API entry: {missing}"
    assert "Find a period-k gait" in api  # find_gait's docstring, rendered
    # the CLI reference: every registered command, from its own help
    import typer.main

    from gaitcycle.cli.main import app

    cli = page("cli")
    commands = sorted(typer.main.get_command(app).commands)
    assert len(commands) > 10
    absent = [c for c in commands if f"gaitcycle {c}" not in cli]
    assert not absent, f"commands missing from the CLI reference: {absent}"
    # the benchmarks page includes benchmarks/RESULTS.md; the changelog is CHANGELOG.md
    assert "numba DOP853" in page("benchmarks")
    assert "Keep a Changelog" in page("changelog")
    # the tutorials: rendered, with their outputs where they were executed
    for name in TUTORIALS:
        html = page(f"tutorials/{name}")
        out = _outputs(notebooks / f"{name}.ipynb")
        if out.strip():
            line = next(s for s in out.splitlines() if len(s.strip()) > 12)
            assert line.strip()[:12].replace("<", "&lt;") in html, f"{name}: outputs not shown"
