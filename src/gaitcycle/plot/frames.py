"""Stick-figure frames of a simulated walk (numpy only; used by the animation and the report)."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np

__all__ = ["Frames", "walk_frames", "ground_line"]


@dataclass(frozen=True)
class Frames:
    """``lines[name]`` has shape (F, k, 2): polyline ``name`` in each of F frames."""

    times: np.ndarray
    lines: dict
    stride: np.ndarray
    ground: np.ndarray  # (2, 2) end points of the ground line
    bounds: tuple  # xmin, xmax, ymin, ymax
    fell_at: int | None


def ground_line(params, x0: float, x1: float) -> np.ndarray:
    slope = float(params.get("slope", 0.0))
    return np.array([[x0, -np.tan(slope) * x0], [x1, -np.tan(slope) * x1]])


def walk_frames(model, walk, params, fps: float = 25.0, speed: float = 1.0) -> Frames:
    """Resample ``walk`` (a gaitcycle.Walk) at ``fps`` frames per model time unit / speed.

    The stance foot of stride i+1 is where the swing foot was at strike i (or the geometry's
    ``"next_origin"``, which is not drawn). With several domains the model's geometry is
    ``geometry(x, params, domain)``, each sample drawn by its own domain's.
    """
    if model.geometry is None:
        raise ValueError(
            f"model {model.name!r} has no geometry: give Model(geometry=...) returning its links' polylines"
        )
    if walk.t.size == 0:
        raise ValueError("the walk has no samples to draw")
    doms = model.system.domains
    multi = len(doms) > 1

    def geom(j):
        n = doms[j].dim or walk.x.shape[1]
        if multi:
            return jax.jit(jax.vmap(lambda x: model.geometry(x[:n], params, j)))
        return jax.jit(jax.vmap(lambda x: model.geometry(x, params)))

    offsets = [np.zeros(2)]
    if walk.pre_impact.shape[0]:
        ends = geom(len(doms) - 1)(np.asarray(walk.pre_impact))
        feet = np.asarray(ends.get("next_origin", ends["swing_foot"]))[:, 0, :]
        for f in feet:
            offsets.append(offsets[-1] + f)
    offsets = np.asarray(offsets)
    t_end = float(walk.t[-1])
    times = np.arange(0.0, t_end, speed / fps)
    idx = np.clip(np.searchsorted(walk.t, times), 0, walk.t.size - 1)
    xs = np.asarray(walk.x)[idx]
    stride = np.asarray(walk.stride_index)[idx]
    dom = np.zeros(len(idx), int) if walk.domain is None else np.asarray(walk.domain)[idx]
    raw = None
    for j in range(len(doms)):  # each sample drawn by its own domain's geometry
        sel = np.flatnonzero(dom == j)
        if sel.size == 0:
            continue
        part = {k: np.asarray(v) for k, v in geom(j)(xs[sel]).items()}
        if raw is None:
            raw = {k: np.full((len(idx),) + v.shape[1:], np.nan) for k, v in part.items()}
        if set(part) != set(raw):
            raise ValueError(f"model {model.name!r}: its geometry gives other lines in domain {j} "
                             f"({sorted(part)}) than in another ({sorted(raw)})")
        for k, v in part.items():
            raw[k][sel] = v
    raw = {k: v for k, v in raw.items() if k != "next_origin"}
    lines = {k: np.asarray(v) + offsets[stride][:, None, :] for k, v in raw.items()}
    pts = np.concatenate([v.reshape(-1, 2) for v in lines.values()])
    x0, x1 = pts[:, 0].min() - 0.3, pts[:, 0].max() + 0.3
    ground = ground_line({k: float(v) for k, v in params.items()}, x0, x1)
    y0 = min(pts[:, 1].min(), ground[:, 1].min()) - 0.1
    y1 = max(pts[:, 1].max(), ground[:, 1].max()) + 0.25
    return Frames(times, lines, stride, ground, (x0, x1, y0, y1), walk.fell_at)
