"""A branch: a continued family of period-k gaits as a table, with its special points.

Each row is one gait: the parameter λ, its k post-impact states, period, step times,
the m nontrivial multipliers (by decreasing modulus) and stability. Special points
carry the bracket [λ_lo, λ_hi] in which their test function changed sign, so that
detection can be tested; ``index`` is the row after which the point lies.

    >>> from gaitcycle.io import branch_to_frame, load_branch, save_branch
    >>> branch_to_frame(br).columns[:4].tolist()        # doctest: +SKIP
    ['param', 'arclength', 'period', 'stable']
    >>> save_branch(br, "branch.csv"); load_branch("branch.csv")   # doctest: +SKIP
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Branch", "SpecialPoint"]


def _pairs(a):
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(a).ravel()]


@dataclass(frozen=True)
class SpecialPoint:
    """A located bifurcation or loss of gait on a branch.

    ``kind``: fold, branch-point, period-doubling, neimark-sacker or fall.
    ``param``: the located value; ``bracket``: (λ_lo, λ_hi) of the final bracket,
    the values at two branch points either side of the sign change (for a fold, where λ
    is extremal, both ends lie on the same side of the fold value, within O(width)).
    ``state``: full post-impact state there; ``eigenvector``: the critical
    multiplier's eigenvector in section coordinates (real part), for branch switching.
    ``test``: the test function's values at the two bracket ends.
    """

    kind: str
    param: float
    bracket: tuple[float, float]
    index: int
    state: np.ndarray
    section_state: np.ndarray
    multipliers: np.ndarray
    eigenvector: np.ndarray | None = None
    test: tuple[float, float] = (np.nan, np.nan)
    iterations: int = 0
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "param": float(self.param),
            "bracket": [float(self.bracket[0]), float(self.bracket[1])],
            "index": int(self.index),
            "state": [float(v) for v in self.state],
            "section_state": [float(v) for v in self.section_state],
            "multipliers": _pairs(self.multipliers),
            "eigenvector": None if self.eigenvector is None else [float(v) for v in self.eigenvector],
            "test": [float(v) for v in self.test],
            "iterations": int(self.iterations),
            "note": self.note,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "SpecialPoint":
        mu = np.array([complex(a, b) for a, b in d["multipliers"]])
        ev = d.get("eigenvector")
        return cls(
            kind=d["kind"],
            param=float(d["param"]),
            bracket=(float(d["bracket"][0]), float(d["bracket"][1])),
            index=int(d["index"]),
            state=np.asarray(d["state"], dtype=float),
            section_state=np.asarray(d["section_state"], dtype=float),
            multipliers=mu,
            eigenvector=None if ev is None else np.asarray(ev, dtype=float),
            test=tuple(float(v) for v in d.get("test", (np.nan, np.nan))),
            iterations=int(d.get("iterations", 0)),
            note=d.get("note", ""),
        )


@dataclass(frozen=True)
class Branch:
    """A continued family of period-k gaits (struct of arrays, one row per gait).

    Shapes, for N points, state dimension n, section dimension m:
    ``param`` (N,), ``orbit`` (N, k, n) the k post-impact states of each gait,
    ``section_state`` (N, m), ``period`` (N,), ``step_times`` (N, k),
    ``multipliers`` (N, m) complex, ``stable`` (N,), ``arclength`` (N,),
    ``iterations`` (N,) corrector iterations.
    """

    model: str
    param_name: str
    k: int
    params: dict
    state_names: tuple[str, ...]
    section_names: tuple[str, ...]
    param: np.ndarray
    orbit: np.ndarray
    section_state: np.ndarray
    period: np.ndarray
    step_times: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    arclength: np.ndarray
    iterations: np.ndarray
    special_points: tuple[SpecialPoint, ...] = ()
    stop_reason: str = ""
    origin: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.param.shape[0])

    @property
    def state(self) -> np.ndarray:
        """(N, n): the first post-impact state of each gait (the one on the section)."""
        return self.orbit[:, 0, :]

    def special(self, kind: str) -> list[SpecialPoint]:
        return [sp for sp in self.special_points if sp.kind == kind]

    def to_dict(self) -> dict[str, Any]:
        """The CLI's JSON form: ``branch`` arrays and the ``special_points`` list."""
        return {
            "model": self.model,
            "param_name": self.param_name,
            "k": self.k,
            "params": {a: float(b) for a, b in self.params.items()},
            "branch": {
                "param": self.param.tolist(),
                "state": self.state.tolist(),
                "period": self.period.tolist(),
                "multipliers": [_pairs(row) for row in self.multipliers],
                "stable": [bool(s) for s in self.stable],
            },
            "special_points": [sp.to_dict() for sp in self.special_points],
            "stop_reason": self.stop_reason,
            "origin": self.origin,
        }

    # Files are the outer ring's business (``gaitcycle.io.branch``): the engine returns this
    # table and never writes it. These three methods are deprecated aliases, kept one release;
    # they are the only engine-to-io imports, each listed in pyproject's import contract.
    def to_frame(self):
        """Deprecated: ``gaitcycle.io.branch_to_frame(branch)``."""
        _deprecated("Branch.to_frame()", "gaitcycle.io.branch_to_frame(branch)")
        from ..io.branch import branch_to_frame

        return branch_to_frame(self)

    def save(self, path) -> None:
        """Deprecated: ``gaitcycle.io.save_branch(branch, path)`` (CSV or Parquet)."""
        _deprecated("Branch.save(path)", "gaitcycle.io.save_branch(branch, path)")
        from ..io.branch import save_branch

        save_branch(self, path)

    @classmethod
    def load(cls, path) -> "Branch":
        """Deprecated: ``gaitcycle.io.load_branch(path)``."""
        _deprecated("Branch.load(path)", "gaitcycle.io.load_branch(path)")
        from ..io.branch import load_branch

        return load_branch(path)


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated and will be removed in the next release; use {new}", DeprecationWarning, stacklevel=3)
