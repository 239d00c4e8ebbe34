"""One helper saves every plot: ``<out>/<subcommand>_<what>.<format>``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from launcher_cli.io.staging import unique_temp_name  # noqa: E402

__all__ = ["save_figure", "new_figure", "FORMATS"]

FORMATS = ("png", "pdf", "svg")


def new_figure(nrows: int = 1, ncols: int = 1, width: float = 8.0, height: float = 5.0,
               **kw):
    return plt.subplots(nrows, ncols, figsize=(width, height), layout="constrained", **kw)


def save_figure(fig: Figure, out_dir: Path, subcommand: str, what: str,
                fmt: str = "png") -> Path:
    """Save ``fig`` as ``<out_dir>/<subcommand>_<what>.<fmt>`` through a unique temporary
    name (several runs may write into one directory) and a rename."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{subcommand}_{what}.{fmt}"
    tmp = unique_temp_name(path)
    try:
        with open(tmp, "xb") as fh:        # mode from the umask, like any new file
            fig.savefig(fh, dpi=150, format=fmt)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path
