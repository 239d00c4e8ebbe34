"""One helper saves every plot: ``<out>/<subcommand>_<what>.<format>``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

__all__ = ["save_figure", "new_figure", "FORMATS"]

FORMATS = ("png", "pdf", "svg")


def new_figure(nrows: int = 1, ncols: int = 1, width: float = 8.0, height: float = 5.0,
               **kw):
    return plt.subplots(nrows, ncols, figsize=(width, height), layout="constrained", **kw)


def save_figure(fig: Figure, out_dir: Path, subcommand: str, what: str,
                fmt: str = "png") -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{subcommand}_{what}.{fmt}"
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=150, format=fmt)
    plt.close(fig)
    tmp.replace(path)
    return path
