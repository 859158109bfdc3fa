"""A basin's results: the grid, the gaits of its legend, the labels, and their metadata.

Label codes (``LABEL_CODES``): a gait's index ``>= 0``, ``FELL = -1``, ``UNDECIDED = -2``,
``MISSING = -3`` (a chunk not yet computed; only seen in an unfinished store). A fall is
recorded as ``fell_at``, the 0-based index of the failed stride, with ``NO_FALL = -1``
where an array must hold "no fall" (the encoding of ``maps.stride.iterate`` and
``OrbitDiagram``); stores keep the 1-based ``fall_step`` (``fall_step_of``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FELL", "LABEL_CODES", "MISSING", "NO_FALL", "UNDECIDED", "Basin", "BasinGait", "BasinGrid",
           "fall_step_of", "fell_at_of"]

FELL = -1  #: a stride ended without a strike
UNDECIDED = -2  #: neither converged nor fell within the stride budget
MISSING = -3  #: not computed yet (an unfinished store)
LABEL_CODES = {FELL: "fell", UNDECIDED: "undecided", MISSING: "not computed"}
NO_FALL = -1  #: ``fell_at`` where no stride failed


def fall_step_of(fell_at):
    """The stores' 1-based ``fall_step`` (-1: no fall) from the 0-based ``fell_at`` (-1: no fall)."""
    fell_at = np.asarray(fell_at)
    return np.where(fell_at >= 0, fell_at + 1, -1).astype(fell_at.dtype)


def fell_at_of(fall_step):
    """The 0-based ``fell_at`` from the stores' 1-based ``fall_step`` (-1 both ways: no fall)."""
    fall_step = np.asarray(fall_step)
    return np.where(fall_step >= 1, fall_step - 1, NO_FALL).astype(fall_step.dtype)


@dataclass(frozen=True)
class BasinGrid:
    """A grid over section coordinates ``axes``: ``shape[i]`` points from ``lo[i]`` to ``hi[i]``.

    ``fixed`` gives the other section coordinates (default: the reference gait's values).
    """

    axes: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        for name in ("axes", "lo", "hi", "shape"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "lo", tuple(float(v) for v in self.lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in self.hi))
        object.__setattr__(self, "fixed", {str(k): float(v) for k, v in dict(self.fixed).items()})
        n = len(self.axes)
        if n < 1:
            raise ValueError("BasinGrid: axes must name at least one section coordinate")
        if len(set(self.axes)) != n:
            raise ValueError(f"BasinGrid: axes must be distinct, got {self.axes}")
        if not (len(self.lo) == len(self.hi) == len(self.shape) == n):
            raise ValueError(
                f"BasinGrid: lo, hi and shape need one value per axis ({n}), got {len(self.lo)}, {len(self.hi)}, {len(self.shape)}"
            )
        for a, lo, hi, s in zip(self.axes, self.lo, self.hi, self.shape):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"BasinGrid: axis {a} needs finite lo < hi, got {lo:g}, {hi:g}")
            if not (isinstance(s, (int, np.integer)) and s >= 2):
                raise ValueError(f"BasinGrid: axis {a} needs at least 2 points, got {s!r}")
        for a in self.fixed:
            if a in self.axes:
                raise ValueError(f"BasinGrid: {a} is both an axis and fixed")

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def coords(self) -> list[np.ndarray]:
        return [np.linspace(lo, hi, int(s)) for lo, hi, s in zip(self.lo, self.hi, self.shape)]

    def check(self, names: Sequence[str]) -> None:
        """Every axis and fixed coordinate must be a section coordinate."""
        for a in (*self.axes, *self.fixed):
            if a not in names:
                raise ValueError(f"{a!r} is not a section coordinate; the model's section coordinates are: {', '.join(names)}")

    def to_dict(self) -> dict:
        return {"axes": list(self.axes), "lo": list(self.lo), "hi": list(self.hi), "shape": [int(s) for s in self.shape],
                "fixed": dict(sorted(self.fixed.items()))}


@dataclass(frozen=True)
class BasinGait:
    """A gait in a basin's legend: its k post-impact section states (``orbit``, (k, m)) and stability."""

    name: str
    k: int
    orbit: np.ndarray
    state: np.ndarray
    multipliers: np.ndarray
    stable: bool
    source: str  #: "catalogue" or "discovered"

    @property
    def label(self) -> str:
        return f"{self.name} (period {self.k})"

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "k": int(self.k),
            "orbit": np.asarray(self.orbit, dtype=float).tolist(),
            "state": np.asarray(self.state, dtype=float).tolist(),
            "multipliers": [[float(v.real), float(v.imag)] for v in np.asarray(self.multipliers, dtype=complex)],
            "stable": bool(self.stable),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "BasinGait":
        return cls(
            name=d["name"], k=int(d["k"]), orbit=np.asarray(d["orbit"], dtype=float), state=np.asarray(d["state"], dtype=float),
            multipliers=np.asarray([complex(a, b) for a, b in d["multipliers"]], dtype=complex),
            stable=bool(d["stable"]), source=d["source"],
        )


@dataclass(frozen=True)
class Basin:
    """Labels on a grid. Arrays have the grid's shape; ``end_state`` has a last axis of section coordinates.

    ``cycle``: the period q ≥ 1 of the cycle an undecided point ended on (0: none found).
    ``strides``: strides integrated in total (work done, for rates). ``fell_at``: the
    0-based index of the stride that failed, ``NO_FALL`` = -1 where none did (the one
    encoding of falls; ``fall_step``, the 1-based number kept in stores, is derived).
    """

    model: str
    params: dict
    grid: BasinGrid
    section_names: tuple[str, ...]
    base_state: np.ndarray  #: section state of the grid's fixed coordinates (axes at their first value)
    labels: np.ndarray
    steps: np.ndarray
    fell_at: np.ndarray  #: 0-based index of the failed stride (= steps), ``NO_FALL`` (-1) if none
    fall_status: np.ndarray
    end_state: np.ndarray
    cycle: np.ndarray
    gaits: tuple[BasinGait, ...]
    n_steps: int
    tol: float
    integrator: dict
    wall_time: float = float("nan")
    chunks_computed: int = 0
    timings: dict = field(default_factory=dict)  #: seconds spent on gaits, scout, chunks, discovery

    def legend(self) -> dict[int, str]:
        """Label value → text, for every code and gait (also those with no point)."""
        out = {i: g.label for i, g in enumerate(self.gaits)}
        out.update({FELL: LABEL_CODES[FELL], UNDECIDED: LABEL_CODES[UNDECIDED]})
        if np.any(self.labels == MISSING):
            out[MISSING] = LABEL_CODES[MISSING]
        return out

    def counts(self) -> dict[str, int]:
        """Number of points per label text."""
        values, n = np.unique(self.labels, return_counts=True)
        legend = self.legend()
        return {legend.get(int(v), str(int(v))): int(c) for v, c in zip(values, n)}

    @property
    def fraction_converged(self) -> float:
        return float(np.mean(self.labels >= 0))

    @property
    def fall_step(self) -> np.ndarray:
        """The 1-based number of the failed stride, -1 if none: the stores' form of ``fell_at``."""
        return fall_step_of(self.fell_at)

    @property
    def strides(self) -> int:
        return int(np.sum(self.steps) + np.sum(self.labels == FELL))

    def summary(self) -> dict[str, Any]:
        """The CLI's JSON summary."""
        return {
            "model": self.model,
            "params": {k: float(v) for k, v in self.params.items()},
            "grid": self.grid.to_dict(),
            "points": int(self.labels.size),
            "steps": int(self.n_steps),
            "tol": float(self.tol),
            "label_codes": {str(k): v for k, v in LABEL_CODES.items()},
            "counts": self.counts(),
            "label_counts": {str(k): int(np.sum(self.labels == k)) for k in self.legend()},
            "fraction_converged": self.fraction_converged,
            "gaits": [g.to_dict() for g in self.gaits],
            "strides": self.strides,
            "chunks_computed": int(self.chunks_computed),
            "wall_time_s": float(self.wall_time),
            "timings_s": {k: float(v) for k, v in self.timings.items()},
        }

    def to_dataset(self):
        """An xarray Dataset (coordinates, labels, steps, fall step, metadata in ``attrs``)."""
        import xarray as xr

        dims = tuple(self.grid.axes)
        coords = {a: c for a, c in zip(dims, self.grid.coords())}
        data = {
            "label": (dims, self.labels),
            "steps": (dims, self.steps),
            "fall_step": (dims, self.fall_step),  # the stores' form (1-based)
            "fall_status": (dims, self.fall_status),
            "cycle": (dims, self.cycle),
            "end_state": ((*dims, "section"), self.end_state),
        }
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(_metadata(self.model, self.params, self.grid, self.section_names, self.base_state, self.gaits,
                                  self.n_steps, self.tol, self.integrator))
        return ds

    @classmethod
    def from_dataset(cls, ds, wall_time: float = float("nan"), chunks_computed: int = 0) -> "Basin":
        a = ds.attrs
        meta = json.loads(a["gaitcycle_basin"]) if isinstance(a.get("gaitcycle_basin"), str) else a["gaitcycle_basin"]
        g = meta["grid"]
        return cls(
            model=meta["model"], params=dict(meta["params"]),
            grid=BasinGrid(tuple(g["axes"]), tuple(g["lo"]), tuple(g["hi"]), tuple(g["shape"]), g["fixed"]),
            section_names=tuple(meta["section"]), base_state=np.asarray(meta["base_state"], dtype=float),
            labels=np.asarray(ds["label"].values), steps=np.asarray(ds["steps"].values),
            fell_at=fell_at_of(np.asarray(ds["fall_step"].values)), fall_status=np.asarray(ds["fall_status"].values),
            end_state=np.asarray(ds["end_state"].values), cycle=np.asarray(ds["cycle"].values),
            gaits=tuple(BasinGait.from_dict(d) for d in meta["gaits"]), n_steps=int(meta["steps"]),
            tol=float(meta["tol"]), integrator=dict(meta["integrator"]), wall_time=wall_time, chunks_computed=chunks_computed,
        )


def _metadata(model, params, grid, section_names, base_state, gaits, n_steps, tol, integrator) -> dict:
    """Store attributes: one JSON document (exact floats) plus a few plain keys for browsing."""
    meta = {
        "model": model,
        "params": {k: float(v) for k, v in sorted(params.items())},
        "grid": grid.to_dict(),
        "section": list(section_names),
        "base_state": [float(v) for v in base_state],
        "steps": int(n_steps),
        "tol": float(tol),
        "integrator": integrator,
        "label_codes": {str(k): v for k, v in LABEL_CODES.items()},
        "gaits": [g.to_dict() for g in gaits],
    }
    legend = {str(i): g.label for i, g in enumerate(gaits)}
    from ... import __version__

    return {"gaitcycle_basin": json.dumps(meta, sort_keys=True), "model": model, "legend": json.dumps(legend),
            "gaitcycle": __version__}
