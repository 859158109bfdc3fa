"""The public API type-checks: ``mypy --strict`` on the public surface, and ``py.typed`` shipped.

Checked strictly (every error reported):
- the modules that make up the public namespaces: ``gaitcycle`` (its lazy ``__getattr__`` and
  the ``TYPE_CHECKING`` imports that give each public name its type), ``gaitcycle.errors``, and
  the ``__init__`` of ``models``, ``maps``, ``cycles``, ``hybrid``, ``families``,
  ``families.basin``, ``mechanics``, ``io`` and ``theory``;
- ``tests/typecheck_public_api.py``: client code that calls the public functions as the
  documentation does and annotates what they return. Through it, the signatures of the
  modules behind the names (``cycles/gait.py``'s ``find_gait``, ``maps/simulate.py``'s
  ``simulate``, ...) are checked as a user's checker sees them: a missing annotation, a renamed
  keyword or a changed result type fails.

Not checked strictly (``follow_imports = silent``: read for their types, errors not reported):
the implementation modules. Under ``--strict`` the whole package gives about 1,860 errors in
81 of 101 files, nearly all from JAX-traced helpers without annotations (``no-untyped-def``,
``no-untyped-call``) and from untyped third-party packages (pandas, pyarrow, zarr, diffrax's
internals); pyright in basic mode gives about 190 on the whole package. mypy is the one run
here because it installs from PyPI alone (pyright needs Node.js and fetches its own code at
first run) and its strict mode on the public surface passes honestly.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "src" / "gaitcycle"
PUBLIC = ["__init__.py", "errors.py", "models/__init__.py", "maps/__init__.py", "cycles/__init__.py",
          "hybrid/__init__.py", "families/__init__.py", "families/basin/__init__.py", "mechanics/__init__.py",
          "io/__init__.py", "theory/__init__.py"]


def test_py_typed_is_shipped():
    """The PEP 561 marker is in the package and declared as package data."""
    assert (PKG / "py.typed").is_file()
    assert '[tool.setuptools.package-data]\ngaitcycle = ["py.typed"]' in (ROOT / "pyproject.toml").read_text()


# The large untyped or partly typed dependencies are not followed (their names are Any to mypy):
# analysing JAX, diffrax, scipy, matplotlib, pandas and Dask took about 50 s per cold run, for
# errors that are theirs; numpy is followed (arrays appear in the public signatures)
CONFIG = """
[mypy]
python_version = 3.11
[mypy-jax.*,jaxlib.*,diffrax.*,equinox.*,optimistix.*,lineax.*,jaxtyping.*,scipy.*,matplotlib.*,pandas.*,xarray.*,dask.*,distributed.*,zarr.*,sympy.*,typer.*,rich.*]
follow_imports = skip
"""


def test_public_api_passes_mypy_strict(tmp_path):
    files = [str(PKG / f) for f in PUBLIC] + [str(ROOT / "tests" / "typecheck_public_api.py")]
    (tmp_path / "mypy.ini").write_text(CONFIG)
    cmd = [sys.executable, "-m", "mypy", "--config-file", str(tmp_path / "mypy.ini"), "--strict",
           "--follow-imports=silent", "--cache-dir", str(tmp_path / "mypy"), "--no-error-summary",
           "--hide-error-context", *files]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"mypy --strict on the public API:\n{r.stdout[-6000:]}{r.stderr[-2000:]}"
