"""``pip install .`` gives a working package: the wheel, installed alone, runs a paper's reproduction.

The wheel is built from a copy of the source tree (what git tracks, without the virtual
environment and caches), checked against the source (every module and every package-data file
of ``src/gaitcycle`` is in it, ``py.typed`` included), installed into a fresh virtual environment
in a temporary folder outside the repository (with its dependencies, from the package index pip
is configured with, pinned by ``constraints.txt``; no access to this environment's
site-packages), and then ``gaitcycle reproduce makarenkov`` runs from another temporary folder.
The import must come from the wheel: ``gaitcycle.__file__`` lies inside the new environment.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SKIP = shutil.ignore_patterns(".git", ".venv", ".cache", "build", "dist", "*.egg-info", "__pycache__", "site",
                              "reproduction", "*.zarr", ".pytest_cache", ".mypy_cache", ".import_linter_cache")


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}:\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}"
    return r


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("source") / "gaitcycle"
    shutil.copytree(ROOT, src, ignore=SKIP)
    out = tmp_path_factory.mktemp("wheelhouse")
    # pip's own build frontend (an isolated build environment from the configured index)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)], timeout=600)
    (whl,) = out.glob("gaitcycle-*.whl")
    return whl


def test_wheel_holds_the_whole_package(wheel):
    """Every file under src/gaitcycle (modules and package data) is in the wheel, and the
    metadata carries the classifiers, the project URLs and the console script."""
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        scripts = z.read(next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    pkg = ROOT / "src"
    expected = {p.relative_to(pkg).as_posix() for p in (pkg / "gaitcycle").rglob("*")
                if p.is_file() and "__pycache__" not in p.parts and not p.name.endswith(".pyc")}
    assert "gaitcycle/py.typed" in expected
    missing = sorted(expected - names)
    assert not missing, f"files of src/gaitcycle missing from the wheel: {missing}"
    assert "Typing :: Typed" in meta and "Programming Language :: Python :: 3.11" in meta
    assert "Project-URL: Documentation" in meta and "Project-URL: Changelog" in meta
    assert "Provides-Extra: docs" in meta
    assert "gaitcycle = gaitcycle.cli.main:main" in scripts


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_reproduces_makarenkov(wheel, tmp_path):
    """Installed alone into a new environment outside the repository, the wheel's
    ``gaitcycle reproduce makarenkov`` prints the paper's table with every verdict explained.

    Slow (minutes): it installs the dependencies (JAX, scipy, matplotlib, Dask, ...) into the
    new environment and runs the reproduction; no fast case can show that the wheel alone,
    without the source tree, has everything a command needs."""
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], timeout=300)
    py, exe = venv / "bin" / "python", venv / "bin" / "gaitcycle"
    _run([str(py), "-m", "pip", "install", "-q", "-c", str(ROOT / "constraints.txt"), str(wheel)], timeout=1500)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = _run([str(py), "-c", "import gaitcycle, json; print(json.dumps([gaitcycle.__file__, gaitcycle.__version__]))"],
                 cwd=work, env=env, timeout=120)
    file, version = json.loads(where.stdout)
    assert Path(file).resolve().is_relative_to(venv.resolve()), file
    assert not Path(file).resolve().is_relative_to(ROOT), file
    assert (Path(file).parent / "py.typed").is_file()
    r = _run([str(exe), "reproduce", "makarenkov", "--json", "--out", str(work / "figures")], cwd=work, env=env,
             timeout=1200)
    table = json.loads(r.stdout)["makarenkov"]
    assert table["unexplained"] == 0
    verdicts = [row["verdict"] for row in table["rows"]]
    assert len(verdicts) > 20 and verdicts.count("matches to printed digits") > 20
    assert any((work / "figures").glob("makarenkov_*.svg"))
    assert version


def test_one_version():
    """pyproject.toml's version is ``gaitcycle.__version__``, which every written file records."""
    import tomllib

    import gaitcycle
    from gaitcycle.io.meta import package_version

    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert version == gaitcycle.__version__ == package_version()
