"""Zarr stores of basins: written chunk by chunk, resumable, refused when made with other settings.

Layout (Zarr v3, a local directory), readable with ``xarray.open_zarr(path)``:

* one coordinate array per grid axis (``theta``, ``theta_dot``, ...);
* ``label`` (int16, fill ``MISSING = -3``), ``steps``, ``fall_step`` (the 1-based number of
  the failed stride, -1 if none: the sink's 0-based ``fell_at`` plus one), ``fall_status``,
  ``cycle`` on the grid, ``end_state`` on the grid × ``section``; their Zarr chunks
  are the computation's chunks, so each chunk writes its own files;
* ``chunk_done`` (uint8, one element per chunk), set after the chunk's data: a chunk
  counts as done only once all its arrays are on disk;
* group attributes: ``gaitcycle_basin`` (JSON: model, parameters, grid, tolerances,
  integrator, label codes, the gaits of the legend), ``fingerprint`` (JSON of every
  argument that changes the result), ``legend`` and ``model``.

* ``chunk_done/chunks.log``: one line ``I,J,... PID`` per chunk, appended once its done flag is set
  (the chunk's index and the process that computed it): a record of the work done, not
  part of the result (a kill between the flag and the line loses the line, never the chunk).

Zarr's local store writes each file to a temporary name and renames it, so a SIGKILL
leaves at worst a ``*.partial`` file (removed on reopening) and never a torn chunk. A
chunk's arrays are written (and their files renamed into place) before its done flag,
so a kill mid-chunk leaves it not done, to be computed again on resume; a chunk marked
done is never computed again.

    >>> from gaitcycle.io.basin_store import load_basin, open_basin   # doctest: +SKIP
    >>> ds = open_basin("basin.zarr"); ds.label.shape                   # doctest: +SKIP
    (200, 200)
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..families.basin.driver import BasinSink, BasinStorage
from ..families.basin.result import fall_step_of, fell_at_of

__all__ = ["BasinStore", "BasinStoreMismatch", "ZarrBasinStorage", "chunk_log", "load_basin", "open_basin"]

LOG_NAME = "chunks.log"

_FORMAT = 1
_VARS = {  # name: (dtype, fill value, has the section axis)
    "label": ("int16", -3, False),
    "steps": ("int32", 0, False),
    "fall_step": ("int32", -1, False),
    "fall_status": ("int8", 0, False),
    "cycle": ("int8", 0, False),
    "end_state": ("float64", float("nan"), True),
}


class BasinStoreMismatch(ValueError):
    """The store at a path was made with other settings; ``differences`` lists them."""

    def __init__(self, path, differences: list[str]):
        self.path, self.differences = str(path), differences
        super().__init__(
            f"the basin store {path} was made with other settings ({'; '.join(differences)}); "
            "it is not mixed with this run: use another store path, or delete it to start over"
        )


def _diff(old, new, prefix="") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _diff(old.get(k), new.get(k), f"{prefix}{k}.")
        return out
    if old != new:
        return [f"{prefix.rstrip('.')} = {json.dumps(old)} in the store, {json.dumps(new)} now"]
    return []


class ZarrBasinStorage(BasinStorage):
    """Basins as Zarr stores at ``path``: the ``BasinStorage`` that ``compute_basin`` writes through."""

    def __init__(self, path):
        self.path = Path(path)

    def open_existing(self, fingerprint: dict) -> "BasinStore | None":
        return BasinStore.open_existing(self.path, fingerprint)

    def create(self, fingerprint: dict, grid, section_names, block, meta: dict) -> "BasinStore":
        return BasinStore.create(self.path, fingerprint, grid, section_names, block, meta)


# the record's 0-based ``fell_at`` is stored as the 1-based ``fall_step`` (the format's field)
_TO_STORE = {"fall_step": ("fell_at", fall_step_of)}
_FROM_STORE = {"fall_step": ("fell_at", fell_at_of)}


class BasinStore(BasinSink):
    """A basin's Zarr store, opened for writing chunks (see the module docstring)."""

    def __init__(self, path, group):
        self.path = Path(path)
        self.group = group
        self.arrays = {name: group[name] for name in _VARS}
        self._done = group["chunk_done"]
        self.block = tuple(int(c) for c in self.arrays["label"].chunks)
        self.n_chunks = tuple(int(n) for n in self._done.shape)

    # -- opening
    @classmethod
    def open_existing(cls, path, fingerprint: dict) -> "BasinStore | None":
        """The store at ``path`` if it exists and matches ``fingerprint``; None if there is none."""
        import zarr

        path = Path(path)
        if not path.exists():
            return None
        if not (path / "zarr.json").exists():
            if path.is_dir() and not any(path.iterdir()):
                return None
            raise ValueError(f"{path} exists and is not a Zarr store: give a new path for the basin store")
        _remove_partials(path)
        group = zarr.open_group(str(path), mode="r+", use_consolidated=False)
        attrs = dict(group.attrs)
        if "fingerprint" not in attrs:
            raise ValueError(f"{path} is a Zarr store but not a gaitcycle basin store: give a new path")
        old = json.loads(attrs["fingerprint"])
        if old != fingerprint:
            raise BasinStoreMismatch(path, _diff(old, fingerprint))
        return cls(path, group)

    @classmethod
    def create(cls, path, fingerprint: dict, grid, section_names, block, meta: dict) -> "BasinStore":
        """A new, empty store: coordinates, fill-valued arrays, metadata; no chunk done."""
        import zarr

        import shutil

        path = Path(path)
        # built under a temporary name and renamed into place, so a kill never leaves half a store
        tmp = path.with_name(path.name + ".creating")
        shutil.rmtree(tmp, ignore_errors=True)
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        dims = list(grid.axes)
        for name, values in zip(grid.axes, grid.coords()):
            a = group.create_array(name, shape=values.shape, chunks=values.shape, dtype="float64",
                                   fill_value=float("nan"), dimension_names=[name])
            a[...] = values
        shape = tuple(int(s) for s in grid.shape)
        m = len(section_names)
        for name, (dtype, fill, sec) in _VARS.items():
            group.create_array(
                name,
                shape=(*shape, m) if sec else shape,
                chunks=(*block, m) if sec else tuple(block),
                dtype=dtype,
                fill_value=fill,
                dimension_names=[*dims, "section"] if sec else dims,
            )
        n_chunks = tuple(-(-s // b) for s, b in zip(shape, block))
        group.create_array("chunk_done", shape=n_chunks, chunks=(1,) * len(n_chunks), dtype="uint8", fill_value=0,
                           dimension_names=[f"chunk_{a}" for a in dims])
        from .meta import package_version

        group.attrs.update({**meta, "fingerprint": json.dumps(fingerprint, sort_keys=True), "format": _FORMAT,
                            "section": list(section_names), "gaitcycle": package_version()})
        if path.exists():
            path.rmdir()  # an empty directory (open_existing refuses anything else)
        os.replace(tmp, path)
        return cls(path, zarr.open_group(str(path), mode="r+", use_consolidated=False))

    # -- state
    @property
    def done(self) -> np.ndarray:
        return np.asarray(self._done[...]).astype(bool)

    @property
    def meta(self) -> dict:
        return dict(self.group.attrs)

    def metadata(self) -> dict:
        return json.loads(self.group.attrs["gaitcycle_basin"])

    # -- writing
    def write_chunk(self, res: dict) -> None:
        """The chunk's arrays first, then its done flag."""
        idx = tuple(res["idx"])
        sl = tuple(slice(i * b, i * b + e) for i, b, e in zip(idx, self.block, res["label"].shape))
        for name, arr in self.arrays.items():
            key, conv = _TO_STORE.get(name, (name, None))
            arr[sl] = res[key] if conv is None else conv(res[key])  # returns once the chunk's file is renamed into place
        self._done[tuple(slice(i, i + 1) for i in idx)] = 1
        _append_log(self.path, idx)

    def read(self) -> dict:
        out = {}
        for name, arr in self.arrays.items():
            key, conv = _FROM_STORE.get(name, (name, None))
            out[key] = np.asarray(arr[...]) if conv is None else conv(np.asarray(arr[...]))
        return out

    def relabel(self, labels, steps) -> None:
        for name, new in (("label", labels), ("steps", steps)):
            if not np.array_equal(np.asarray(self.arrays[name][...]), new):
                self.arrays[name][...] = new

    def set_meta(self, **kw) -> None:
        current = dict(self.group.attrs)
        if any(current.get(k) != v for k, v in kw.items()):
            self.group.attrs.update(kw)

    def finalize(self) -> None:
        """Consolidate the metadata, so that a plain ``xarray.open_zarr(path)`` opens it quietly."""
        import warnings

        import zarr

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            zarr.consolidate_metadata(str(self.path))


def _append_log(path: Path, idx) -> None:
    line = f"{','.join(str(int(i)) for i in idx)} {os.getpid()}\n".encode()
    fd = os.open(path / "chunk_done" / LOG_NAME, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)  # one short O_APPEND write: whole lines, in order
    finally:
        os.close(fd)


def chunk_log(path) -> list[tuple[tuple[int, ...], int]]:
    """The store's completion record: ``(chunk index, pid)`` for every chunk written, in order."""
    f = Path(path) / "chunk_done" / LOG_NAME  # inside an array: not a member Zarr lists
    if not f.exists():
        return []
    out = []
    for line in f.read_text().splitlines():
        idx, pid = line.split()
        out.append((tuple(int(i) for i in idx.split(",")), int(pid)))
    return out


def _remove_partials(path: Path) -> None:
    for root, _, files in os.walk(path):
        for f in files:
            if f.endswith(".partial"):
                try:
                    os.unlink(os.path.join(root, f))
                except OSError:
                    pass


def open_basin(path):
    """The store as an xarray Dataset (lazy, dask-backed)."""
    import xarray as xr

    return xr.open_zarr(str(path), consolidated=False, mask_and_scale=False)  # consolidated may lag a running job


def load_basin(path):
    """The store as a ``gaitcycle.families.basin.Basin``."""
    from ..families.basin import Basin

    ds = open_basin(path).load()
    return Basin.from_dataset(ds)
