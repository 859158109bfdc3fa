"""Walking animation as a GIF (matplotlib + Pillow)."""

from __future__ import annotations

import concurrent.futures

from .frames import Frames

__all__ = ["animate_gif"]


def animate_gif(frames: Frames, path: str, title: str = "", fps: int = 25, comment: str = "", *,
                blit: bool = True) -> str:
    """Draw ``frames`` with matplotlib and write them as a looping GIF at ``fps`` frames per second;
    ``comment`` (e.g. the provenance as JSON) goes into the GIF's comment extension.

    With ``blit`` (the default) the still part of the picture (the ground, the limits) is drawn
    once and each frame draws only the walker and its label over a copy of it: the same pixels
    as drawing every frame in full (``blit=False``; tested), in a fraction of the time, since a
    full draw spent most of its time laying out text.

    Every frame is mapped onto one palette, taken once from the first frame (the stick
    figure's few colours and their anti-aliased blends with the background), without
    dithering. Pillow's default, a median-cut palette searched afresh for every frame, took
    half the time of a 6-step animation; one palette also keeps the colours from flickering
    between frames. That palette is also the GIF's global colour table: the writer then
    compares each frame with the one before it index for index, where per-frame optimized
    palettes made it convert both frames to RGBA first (0.66 s → 0.34 s of writing a 6-step
    walk; the same pixels, in a file about 16 % larger). Pillow maps a frame onto the palette
    on a second thread while matplotlib draws the next one (1.59 s → 1.44 s for the 583
    frames of ``animate simplest --steps 6``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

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
    # the title is still (drawn once with the background), the clock below it changes every frame:
    # laying out and rasterising a frame's text was most of a frame's time
    ax.text(0.01, 0.97, title, transform=ax.transAxes, va="top", fontsize=9)
    label = ax.annotate("", xy=(0.01, 0.97), xycoords="axes fraction", xytext=(0, -12), textcoords="offset points",
                        va="top", fontsize=9)
    moving = [*artists.values(), label]
    background = None
    if blit:
        for a in moving:
            a.set_animated(True)  # left out of a full draw: that draw is the still background
        fig.canvas.draw()
        background = fig.canvas.copy_from_bbox(fig.bbox)

    size = fig.canvas.get_width_height()

    def draw(i) -> bytes:
        for k, a in artists.items():
            a.set_data(frames.lines[k][i, :, 0], frames.lines[k][i, :, 1])
        fell = frames.fell_at is not None and frames.stride[i] == frames.fell_at
        label.set_text(f"t = {frames.times[i]:.2f}  step {frames.stride[i] + 1}" + ("  (falling)" if fell else ""))
        if background is None:
            fig.canvas.draw()
        else:
            fig.canvas.restore_region(background)
            for a in moving:  # in the order a full draw takes them (z-order, then order added)
                ax.draw_artist(a)
        return bytes(fig.canvas.buffer_rgba())  # a copy: the canvas is drawn over for the next frame

    def indexed(rgba: bytes) -> Image.Image:
        return Image.frombuffer("RGBA", size, rgba).convert("RGB").quantize(palette=palette, dither=Image.Dither.NONE)

    try:
        palette = Image.frombuffer("RGBA", size, (first := draw(0))).convert("RGB").quantize(
            colors=64, method=Image.Quantize.MEDIANCUT)
        # Pillow converts without Python's lock: frame i is mapped onto the palette on a
        # second thread while matplotlib draws frame i + 1
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            jobs = [pool.submit(indexed, first)]
            for i in range(1, len(frames.times)):
                if i > 2:
                    jobs[i - 3].result()  # at most a few frames' pixels held at once
                jobs.append(pool.submit(indexed, draw(i)))
            images = [j.result() for j in jobs]
    finally:
        plt.close(fig)
    extra = {"comment": comment.encode()} if comment else {}
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0,
                   palette=palette.getpalette(), **extra)
    return path
