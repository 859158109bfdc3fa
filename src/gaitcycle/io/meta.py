"""What every file gaitcycle writes records about how it was made.

``provenance(model=, params=, integrator=)`` is one JSON-ready dict::

    {"gaitcycle": "0.1.0", "model": "simplest", "params": {"slope": 0.009},
     "integrator": {"type": "Integrator", "solver": "Dopri8", "rtol": 1e-10, ...}}

Branch CSVs carry it in their JSON sidecar, Parquet files in the schema metadata, basin
stores in the Zarr attributes, figures in their own metadata (``plot.style.save_figure``).
"""

from __future__ import annotations

import math

__all__ = ["integrator_settings", "package_version", "provenance", "sidecar_path", "write_sidecar"]


def package_version() -> str:
    """gaitcycle's version, ``gaitcycle.__version__`` (the one pyproject.toml states; tested)."""
    from .. import __version__

    return __version__


def _plain(v):
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else str(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return type(v).__name__
    return f if math.isfinite(f) else str(f)


def integrator_settings(integrator=None) -> dict:
    """The integrator's type and its ``settings()`` (solver, tolerances, limits); the default
    ``Integrator()`` when None."""
    if integrator is None:
        from ..hybrid.integrate import Integrator

        integrator = Integrator()
    return {"type": type(integrator).__name__, **integrator.settings()}


def provenance(*, model=None, params=None, integrator=None, **more) -> dict:
    """``{"gaitcycle": version, "model": name, "params": {...}, "integrator": {...}, **more}``.

    ``model``: a Model or its name; ``params``: a mapping (a model's full parameter set when
    ``model`` is a Model and ``params`` is None or partial, its defaults filled in)."""
    name = getattr(model, "name", model)
    values = dict(params or {})
    if hasattr(model, "params") and not isinstance(model, str):
        values = {**{p.name: float(p.default) for p in model.params}, **values}
    return {"gaitcycle": package_version(), "model": name,
            "params": {str(k): _plain(v) for k, v in values.items()},
            "integrator": integrator_settings(integrator), **more}


def sidecar_path(path):
    """The JSON sidecar of a data file: ``NAME.csv`` -> ``NAME.csv.json``."""
    from pathlib import Path

    path = Path(path)
    return path.with_name(path.name + ".json")


def write_sidecar(path, meta: dict) -> None:
    """Write ``meta`` as the JSON document ``path`` (a sidecar: the metadata a CSV cannot carry)."""
    import json

    with open(path, "w") as f:
        json.dump(meta, f, indent=1, default=str)
        f.write("\n")
