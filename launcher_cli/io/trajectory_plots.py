"""Plots of ``lvdyn trajectory``: time histories, ground track, event timeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_trajectory"]


def _events(ax, events) -> None:
    for _, t in events:
        ax.axvline(t, color="0.7", lw=0.6, ls=":")


def plot_trajectory(payload, out: Path, fmt: str) -> list[Path]:
    res, ts, ys, a = payload
    paths = []
    panels = [(0, 1e-3, "altitude [km]"), (3, 1e-3, "inertial speed [km/s]"),
              (9, 1e-3, "dynamic pressure [kPa]"), (8, 1.0, "Mach number [1]"),
              (6, np.degrees(1.0), "angle of attack [deg]"), (11, 1e-3, "mass [t]"),
              (18, np.degrees(1.0), "attitude: pitch angle [deg]"),
              (10, 1.0, "axial load [g]")]
    fig, axes = new_figure(4, 2, 11.0, 10.0, sharex=True)
    for ax, (k, scale, label) in zip(axes.ravel(), panels, strict=True):
        ax.plot(ts, a[:, k] * scale, lw=1.0, label="body axis" if k == 18 else None)
        if k == 18:
            ax.plot(ts, np.degrees(a[:, 5]), lw=0.8, ls="--", label="flight path (air)")
            ax.legend(fontsize=7)
        _events(ax, res.events)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("flight time [s]")
    fig.suptitle("Ascent time histories (dotted: events)")
    paths.append(save_figure(fig, out, "trajectory", "histories", fmt))

    fig, ax = new_figure(1, 1, 7.0, 6.0)
    ax.plot(np.degrees(a[:, 2]), np.degrees(a[:, 1]), "-")
    ax.plot(np.degrees(a[0, 2]), np.degrees(a[0, 1]), "k^", label="launch site")
    for name, t in res.events:
        i = int(np.searchsorted(ts, t).clip(0, len(ts) - 1))
        ax.plot(np.degrees(a[i, 2]), np.degrees(a[i, 1]), "o", ms=4)
        ax.annotate(name, (np.degrees(a[i, 2]), np.degrees(a[i, 1])), fontsize=6,
                    xytext=(4, 2), textcoords="offset points")
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("geodetic latitude [deg]")
    ax.set_title("Ground track")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out, "trajectory", "ground_track", fmt))

    fig, ax = new_figure(1, 1, 10.0, 0.35 * len(res.events) + 1.5)
    for i, (name, t) in enumerate(res.events):
        ax.plot([t], [i], "o", color="tab:blue")
        ax.annotate(f"{name}  ({t:.1f} s)", (t, i), xytext=(6, -3), textcoords="offset points",
                    fontsize=8)
    ax.set_yticks([])
    ax.set_xlabel("flight time [s]")
    ax.set_title("Event timeline")
    ax.set_xlim(-10, max(t for _, t in res.events) * 1.35 + 10)
    paths.append(save_figure(fig, out, "trajectory", "events", fmt))

    fig, ax = new_figure(1, 1, 7.0, 4.5)
    ax.plot(ts, np.degrees(np.linalg.norm(ys[:, 10:13], axis=1)), lw=0.8, label="|omega|")
    ax2 = ax.twinx()
    ax2.plot(ts, np.degrees(a[:, 16]), "r-", lw=0.8, label="fin pitch")
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("body rate magnitude [deg/s]")
    ax2.set_ylabel("grid-fin pitch deflection [deg]", color="r")
    ax.set_title("Attitude: body rates and fin deflection")
    paths.append(save_figure(fig, out, "trajectory", "attitude", fmt))
    return paths
