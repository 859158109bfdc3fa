"""matplotlib, imported on first use by every figure module (the one place the backend is chosen)."""

from __future__ import annotations

import os

_FILE_BACKENDS = ("agg", "pdf", "svg", "cairo")


def pyplot():
    """``matplotlib.pyplot``, with the file backend Agg unless a display or ``MPLBACKEND`` asks for another."""
    import matplotlib

    if matplotlib.get_backend().lower() not in _FILE_BACKENDS and not (os.environ.get("DISPLAY") or os.environ.get("MPLBACKEND")):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
