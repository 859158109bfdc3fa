"""Walking animation as a GIF (matplotlib + Pillow)."""

from __future__ import annotations

from .frames import Frames

__all__ = ["animate_gif"]


def animate_gif(frames: Frames, path: str, title: str = "", fps: int = 25) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    x0, x1, y0, y1 = frames.bounds
    width = 8.0
    height = max(2.5, min(6.0, width * (y1 - y0) / max(x1 - x0, 1e-9)))
    fig, ax = plt.subplots(figsize=(width, height))
    ax.plot(frames.ground[:, 0], frames.ground[:, 1], color="0.4", lw=2)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.axis("off")
    artists = {}
    for k, v in frames.lines.items():
        if v.shape[1] == 1:
            (artists[k],) = ax.plot([], [], "o", ms=8 if k == "hip" else 3, color="k" if k == "hip" else "C1")
        else:
            (artists[k],) = ax.plot([], [], lw=3, color="C0" if "stance" in k or "spoke" in k else "C3")
    label = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", fontsize=9)

    def draw(i):
        for k, a in artists.items():
            a.set_data(frames.lines[k][i, :, 0], frames.lines[k][i, :, 1])
        fell = frames.fell_at is not None and frames.stride[i] == frames.fell_at
        label.set_text(f"{title}  t = {frames.times[i]:.2f}  step {frames.stride[i] + 1}" + ("  (falling)" if fell else ""))
        return [*artists.values(), label]

    anim = FuncAnimation(fig, draw, frames=len(frames.times), blit=True)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
