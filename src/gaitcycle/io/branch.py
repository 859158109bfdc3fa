"""Branches as files: CSV (metadata on a leading ``#`` line) and Parquet (schema metadata).

One row per gait. Columns: ``param``, ``arclength``, ``period``, ``stable``,
``iterations``, then ``x<j>.<state name>`` for the j-th post-impact state of the
period-k orbit, ``z.<section name>``, ``step_time.<j>``, ``mu<i>.re``/``mu<i>.im``.
The model, parameter name, base parameters, k, special points, stop reason and
origin travel as one JSON object, so a loaded branch equals the saved one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["branch_to_frame", "load_branch", "save_branch"]

_MAGIC = "# gaitcycle-branch "


def _meta(br) -> dict:
    return {
        "format": 1,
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


def save_branch(br, path) -> None:
    """Write ``br`` to ``path`` (.csv or .parquet); floats keep 17 significant digits."""
    path = Path(path)
    kind = _kind(path)
    df = branch_to_frame(br)
    meta = json.dumps(_meta(br))
    if kind == "csv":
        with open(path, "w", newline="") as f:
            f.write(_MAGIC + meta + "\n")
            df.to_csv(f, index=False, float_format="%.17g")
        return
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError("writing Parquet needs pyarrow: `pip install pyarrow`, or save as .csv") from None
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"gaitcycle": meta.encode()})
    pq.write_table(table, path)


def load_branch(path):
    """Read a branch written by ``save_branch``."""
    import pandas as pd

    path = Path(path)
    kind = _kind(path)
    if not path.exists():
        raise ValueError(f"branch file {str(path)!r} does not exist")
    if kind == "csv":
        with open(path) as f:
            first = f.readline()
        if not first.startswith(_MAGIC):
            raise ValueError(f"{str(path)!r} is not a gaitcycle branch CSV (no '{_MAGIC.strip()}' header line)")
        meta = json.loads(first[len(_MAGIC):])
        df = pd.read_csv(path, skiprows=1)
        return _from_frame(df, meta)
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError("reading Parquet needs pyarrow: `pip install pyarrow`") from None
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(b"gaitcycle")
    if raw is None:
        raise ValueError(f"{str(path)!r} is not a gaitcycle branch Parquet file (no 'gaitcycle' metadata)")
    return _from_frame(table.to_pandas(), json.loads(raw.decode()))
