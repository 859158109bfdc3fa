"""Light imports: the engine and the CLI load no integrator library, plotting or storage stack
until a command needs it (checked in a fresh interpreter, never by timing)."""

import subprocess
import sys

HEAVY = ("diffrax", "optimistix", "lineax", "matplotlib", "dask", "xarray", "zarr", "pandas", "pyarrow")


def _loaded(code: str) -> list[str]:
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_import_gaitcycle_is_light():
    assert _loaded("import gaitcycle") == []


def test_cli_import_is_light():
    assert _loaded("import gaitcycle.cli.main") == []
