"""Branches as files: CSV with a JSON sidecar, and Parquet (schema metadata).

A branch CSV ``NAME.csv`` is a plain table that ``pandas.read_csv(path)`` reads as it is; its
metadata is the JSON sidecar ``NAME.csv.json`` beside it (``sidecar_path``). Files of the
first format, with the metadata on a leading ``# gaitcycle-branch {json}`` line, still load,
with a ``DeprecationWarning``.

One row per gait. Columns: ``param``, ``arclength``, ``period``, ``stable``,
``iterations``, then ``x<j>.<state name>`` for the j-th post-impact state of the
period-k orbit, ``z.<section name>``, ``step_time.<j>``, ``mu<i>.re``/``mu<i>.im``.
The model, parameter name, base parameters, k, special points, stop reason and
origin travel as one JSON object, so a loaded branch equals the saved one; with them the
provenance (``gaitcycle.io.meta.provenance``: package version, model, parameters, integrator
settings).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .meta import sidecar_path, write_sidecar

__all__ = ["branch_to_frame", "load_branch", "save_branch", "save_branch_meta", "sidecar_path"]

_MAGIC = "# gaitcycle-branch "  # the first format's metadata line (read, deprecated; no longer written)


def _meta(br, integrator=None) -> dict:
    from .meta import provenance

    return {
        "format": 2,
        "provenance": provenance(model=br.model, params=br.params, integrator=integrator),
        "model": br.model,
        "param_name": br.param_name,
        "k": br.k,
        "params": {a: float(b) for a, b in br.params.items()},
        "state_names": list(br.state_names),
        "section_names": list(br.section_names),
        "special_points": [sp.to_dict() for sp in br.special_points],
        "stop_reason": br.stop_reason,
        "origin": br.origin,
    }


def branch_to_frame(br):
    import pandas as pd

    cols = {
        "param": br.param,
        "arclength": br.arclength,
        "period": br.period,
        "stable": br.stable.astype(bool),
        "iterations": br.iterations.astype(int),
    }
    for j in range(br.k):
        for i, name in enumerate(br.state_names):
            cols[f"x{j}.{name}"] = br.orbit[:, j, i]
    for i, name in enumerate(br.section_names):
        cols[f"z.{name}"] = br.section_state[:, i]
    for j in range(br.k):
        cols[f"step_time.{j}"] = br.step_times[:, j]
    for i in range(br.multipliers.shape[1]):
        cols[f"mu{i}.re"] = br.multipliers[:, i].real
        cols[f"mu{i}.im"] = br.multipliers[:, i].imag
    return pd.DataFrame(cols)


def _from_frame(df, meta):
    from ..families.branch import Branch, SpecialPoint

    k, names, zn = int(meta["k"]), meta["state_names"], meta["section_names"]
    N = len(df)
    orbit = np.stack([np.stack([df[f"x{j}.{n}"].to_numpy(float) for n in names], axis=-1) for j in range(k)], axis=1)
    m = len([c for c in df.columns if c.startswith("mu") and c.endswith(".re")])
    mu = np.stack([df[f"mu{i}.re"].to_numpy(float) + 1j * df[f"mu{i}.im"].to_numpy(float) for i in range(m)], axis=-1)
    return Branch(
        model=meta["model"],
        param_name=meta["param_name"],
        k=k,
        params=dict(meta["params"]),
        state_names=tuple(names),
        section_names=tuple(zn),
        param=df["param"].to_numpy(float),
        orbit=orbit.reshape(N, k, len(names)),
        section_state=np.stack([df[f"z.{n}"].to_numpy(float) for n in zn], axis=-1).reshape(N, len(zn)),
        period=df["period"].to_numpy(float),
        step_times=np.stack([df[f"step_time.{j}"].to_numpy(float) for j in range(k)], axis=-1).reshape(N, k),
        multipliers=mu.reshape(N, m),
        stable=df["stable"].to_numpy(bool),
        arclength=df["arclength"].to_numpy(float),
        iterations=df["iterations"].to_numpy(int),
        special_points=tuple(SpecialPoint.from_dict(d) for d in meta["special_points"]),
        stop_reason=meta.get("stop_reason", ""),
        origin=meta.get("origin", {}),
    )


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix in (".parquet", ".pq"):
        return "parquet"
    raise ValueError(f"branch file {str(path)!r}: unknown extension {suffix!r}; use .csv or .parquet")


def save_branch_meta(br, path, *, integrator=None) -> None:
    """Write the JSON sidecar of ``br`` (model, parameters, special points, provenance) to ``path``."""
    write_sidecar(path, _meta(br, integrator))


def save_branch(br, path, *, integrator=None, sidecar: bool = True) -> None:
    """Write ``br`` to ``path`` (.csv or .parquet); floats keep 17 significant digits.

    A CSV gets its metadata in the sidecar ``sidecar_path(path)`` (``sidecar=False`` leaves it
    to the caller, who writes it with ``save_branch_meta``, e.g. atomically beside the CSV).
    ``integrator``: the settings the branch was computed with, for the provenance (default:
    ``Integrator()``'s)."""
    path = Path(path)
    kind = _kind(path)
    df = branch_to_frame(br)
    if kind == "csv":
        df.to_csv(path, index=False, float_format="%.17g")
        if sidecar:
            save_branch_meta(br, sidecar_path(path), integrator=integrator)
        return
    meta = json.dumps(_meta(br, integrator))
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError("writing Parquet needs pyarrow: `pip install pyarrow`, or save as .csv") from None
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"gaitcycle": meta.encode()})
    pq.write_table(table, path)


def load_branch(path):
    """Read a branch written by ``save_branch`` (a CSV with its sidecar, an old-format CSV, or Parquet)."""
    import pandas as pd

    path = Path(path)
    kind = _kind(path)
    if not path.exists():
        raise ValueError(f"branch file {str(path)!r} does not exist")
    if kind == "csv":
        side = sidecar_path(path)
        with open(path) as f:
            first = f.readline()
        if first.startswith(_MAGIC):
            import warnings

            warnings.warn(f"{path}: a branch CSV of the first format (metadata on a '#' line); save it again with "
                          "gaitcycle.io.save_branch to get a plain CSV and its JSON sidecar", DeprecationWarning,
                          stacklevel=2)
            return _from_frame(pd.read_csv(path, skiprows=1), json.loads(first[len(_MAGIC):]))
        if not side.exists():
            raise ValueError(f"{str(path)!r} has no metadata sidecar {side.name!r}: a gaitcycle branch CSV is "
                             "written with one (gaitcycle.io.save_branch)")
        with open(side) as f:
            meta = json.load(f)
        return _from_frame(pd.read_csv(path), meta)
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError("reading Parquet needs pyarrow: `pip install pyarrow`") from None
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(b"gaitcycle")
    if raw is None:
        raise ValueError(f"{str(path)!r} is not a gaitcycle branch Parquet file (no 'gaitcycle' metadata)")
    return _from_frame(table.to_pandas(), json.loads(raw.decode()))
