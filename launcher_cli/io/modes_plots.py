"""Plots of ``lvdyn modes``: mode shapes (the paper's Fig. 4) and frequency versus time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.analyses.modes import ModesResult
from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_modes"]

_MARK = {"imu": ("IMU", "tab:green"), "rate_gyro": ("rate gyro", "tab:olive"),
         "imu_blend": ("blended IMU", "tab:cyan"),
         "rate_gyro_blend": ("blended rate gyro", "tab:brown"),
         "grid_fins": ("grid fins", "tab:red"), "lateral_jets": ("lateral jets", "tab:purple")}


def plot_modes(res: ModesResult, out: Path, fmt: str) -> list[Path]:
    paths = []
    n = min(3, len(res.slices[0].frequency_hz))
    fig, axes = new_figure(n, 1, 9.0, 2.6 * n + 0.8, sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        for sl in res.slices:
            ax.plot(sl.nodes, sl.shape[i], label=f"t = {sl.time:g} s, {sl.frequency_hz[i]:.2f} Hz")
        for name, x in res.station_x.items():
            lab, col = _MARK.get(name, (name, "k"))
            ax.axvline(x, color=col, ls=":", lw=1.2, label=lab if i == 0 else None)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_ylabel(f"mode {i + 1}  Z [1]")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1, 0].set_xlabel("station x from the nose tip [m] (aft positive)")
    fig.suptitle("Free-free bending mode shapes (max |Z| = 1)")
    paths.append(save_figure(fig, out, "modes", "shapes", fmt))

    fig, ax = new_figure(1, 1, 7.0, 4.5)
    t = np.array([s.time for s in res.slices])
    f = np.array([s.frequency_hz for s in res.slices])
    for i in range(f.shape[1]):
        ax.plot(t, f[:, i], "o-", label=f"mode {i + 1}")
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("bending frequency [Hz]")
    ax.set_title("Bending frequencies versus flight time")
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(save_figure(fig, out, "modes", "frequency", fmt))
    return paths
