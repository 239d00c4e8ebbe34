"""Plots of ``lvdyn hopf-locus``: locus over the stability map (the paper's Fig. 5), slosh
amplitude in the drain-out simulation (Fig. 6), crossing frequency along the locus."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from launcher_cli.analyses.hopf import HopfResult
from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_hopf"]


def _label_regions(ax, eps: np.ndarray, mr: np.ndarray) -> None:
    """Write 'stable' / 'unstable' at the deepest point of each kind on the map."""
    for mask, text, col in ((mr < 0, "stable", "navy"), (mr > 0, "unstable", "darkred")):
        if not mask.any():
            continue
        score = np.where(mask, np.abs(mr), -np.inf)
        j, i = np.unravel_index(np.argmax(score), mr.shape)
        ax.text(eps[i], eps[j], text, color=col, ha="center", va="center", fontsize=11,
                weight="bold", bbox=dict(fc="white", ec=col, alpha=0.8, boxstyle="round"))


def plot_hopf(res: HopfResult, out: Path, fmt: str) -> list[Path]:
    paths = []
    t1, t2 = res.tank_names
    fig, ax = new_figure(1, 1, 7.5, 6.5)
    mr = res.map_max_real
    lim = max(float(np.nanmax(np.abs(mr))), 1e-12)
    pc = ax.pcolormesh(res.map_eps, res.map_eps, mr, cmap="RdBu_r", shading="nearest",
                       norm=TwoSlopeNorm(0.0, -lim, lim))
    fig.colorbar(pc, ax=ax, label="max Re(lambda) [1/s]")
    for k, br in enumerate(res.locus.branches):
        p = np.array(br.points)
        ax.plot(p[:, 0], p[:, 1], "k-", lw=2.0, label="Hopf locus" if k == 0 else None)
    if len(res.vertex_eps):
        ve = res.vertex_eps
        ax.plot(ve[:, 0], ve[:, 1], "-", color="darkorange", lw=2.2, label="drain-out path")
        for i, e in enumerate(ve):
            ax.annotate(str(i + 1), e, textcoords="offset points", xytext=(6, 6),
                        color="darkorange", weight="bold", fontsize=12)
        if len(res.crossing_eps):
            ax.plot(res.crossing_eps[:, 0], res.crossing_eps[:, 1], "o", mfc="yellow",
                    mec="k", ms=8, label="path crossings")
    _label_regions(ax, res.map_eps, mr)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel(f"epsilon_1: fill fraction of tank 1 ({t1}) [1]")
    ax.set_ylabel(f"epsilon_2: fill fraction of tank 2 ({t2}) [1]")
    ax.set_title("Locus of Hopf points over the tanks' fill fractions")
    fig.legend(loc="outside lower center", ncols=3, fontsize=9)
    paths.append(save_figure(fig, out, "hopf-locus", "locus", fmt))

    if len(res.sim_time):
        fig, (a1, a3, a2) = new_figure(3, 1, 8.5, 8.0, sharex=True)
        for i, name in enumerate(res.tank_names):
            phi = np.degrees(res.sim_state[:, 2 + i])
            a1.plot(res.sim_time, phi, lw=0.8, label=f"tank {i + 1} ({name})")
            a3.semilogy(res.sim_time, np.maximum(np.abs(phi), 1e-12), lw=0.6,
                        label=f"tank {i + 1} ({name})")
        a3.set_ylabel("|phi| [deg], log scale")
        lo = max(1e-6, float(np.abs(np.degrees(res.sim_state[:, 2:4])).max()) * 1e-4)
        a3.set_ylim(bottom=lo)
        unstable = res.path_max_real > 0
        for ax_ in (a1, a3, a2):
            ax_.fill_between(res.path_time, 0, 1, where=unstable, color="red", alpha=0.12,
                             transform=ax_.get_xaxis_transform(), label=None)
        a1.set_ylabel("slosh angle phi [deg]")
        a1.legend(fontsize=8, loc="upper right")
        a1.set_title("Drain-out simulation (red: linearly unstable fill states)")
        a2.plot(res.path_time, res.path_max_real, "k-")
        a2.axhline(0, color="0.5", lw=0.8)
        a2.set_ylabel("max Re(lambda) [1/s]")
        a2.set_xlabel("time along the drain-out path [s]")
        paths.append(save_figure(fig, out, "hopf-locus", "slosh", fmt))

    fig, ax = new_figure(1, 1, 7.0, 4.5)
    for k, br in enumerate(res.locus.branches):
        p = np.array(br.points)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        f = [abs(t[0].imag) / (2 * np.pi) for t in br.tokens]
        ax.plot(s, f, ".-", label=f"branch {k}")
    ax.set_xlabel("arclength along the branch in the epsilon plane [1]")
    ax.set_ylabel("crossing frequency [Hz]")
    ax.set_title("Crossing frequency along the Hopf locus")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out, "hopf-locus", "frequency", fmt))
    return paths
