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

    The stance foot of stride i+1 is where the swing foot was at strike i.
    """
    if model.geometry is None:
        raise ValueError(
            f"model {model.name!r} has no geometry: give Model(geometry=...) returning its links' polylines"
        )
    if walk.t.size == 0:
        raise ValueError("the walk has no samples to draw")
    geom = jax.jit(jax.vmap(lambda x: model.geometry(x, params)))
    offsets = [np.zeros(2)]
    if walk.pre_impact.shape[0]:
        feet = np.asarray(geom(np.asarray(walk.pre_impact))["swing_foot"])[:, 0, :]
        for f in feet:
            offsets.append(offsets[-1] + f)
    offsets = np.asarray(offsets)
    t_end = float(walk.t[-1])
    times = np.arange(0.0, t_end, speed / fps)
    idx = np.clip(np.searchsorted(walk.t, times), 0, walk.t.size - 1)
    xs = np.asarray(walk.x)[idx]
    stride = np.asarray(walk.stride_index)[idx]
    raw = geom(xs)
    lines = {k: np.asarray(v) + offsets[stride][:, None, :] for k, v in raw.items()}
    pts = np.concatenate([v.reshape(-1, 2) for v in lines.values()])
    x0, x1 = pts[:, 0].min() - 0.3, pts[:, 0].max() + 0.3
    ground = ground_line({k: float(v) for k, v in params.items()}, x0, x1)
    y0 = min(pts[:, 1].min(), ground[:, 1].min()) - 0.1
    y1 = max(pts[:, 1].max(), ground[:, 1].max()) + 0.25
    return Frames(times, lines, stride, ground, (x0, x1, y0, y1), walk.fell_at)
