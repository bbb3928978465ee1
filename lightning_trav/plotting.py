"""Matplotlib without a display, and figures saved atomically (temp file + rename)."""

from __future__ import annotations

from pathlib import Path

from lightning_trav.geo.raster_io import atomic_path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed; a backend already chosen is kept)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` as PNG atomically and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    pyplot().close(fig)
    return path
