"""matplotlib for the report figures (Figures 7, 8 and 10): pyplot without a display, and saving a figure."""

from __future__ import annotations

import pathlib


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(plt, fig, path) -> pathlib.Path:
    """Lay ``fig`` out, write it to ``path`` (120 dpi) and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return pathlib.Path(path)
