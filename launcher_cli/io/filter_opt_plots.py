"""Plots of ``lvdyn filter-opt``: Bode of F_att and F_rate before and after, Nichols of the
worst design case before and after, the objective history and the Pareto front."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.analyses.filter_opt import FilterOptResult, pareto_metrics
from launcher_cli.io.plots import new_figure, save_figure
from launcher_cli.physics.pitch_loop import sections_response

__all__ = ["plot_filter_opt"]


def plot_filter_opt(res: FilterOptResult, out_dir: Path, fmt: str = "png") -> list[Path]:
    paths = []
    prob = res.problem
    omega = np.geomspace(0.1, 1000.0, 1500)
    fig, ax = new_figure(2, 2, width=11, height=7, sharex=True)
    wc = res.optimum.score.batch.crossover_omega
    for col, (name, before, after) in enumerate((
            ("F_att", prob.space.attitude, res.attitude),
            ("F_rate", prob.space.rate, res.rate))):
        for tag, secs, style in (("before", before, "--"), ("after", after, "-")):
            r = sections_response(secs, omega)
            ax[0, col].semilogx(omega, 20 * np.log10(np.abs(r)), style, label=tag)
            ax[1, col].semilogx(omega, np.degrees(np.unwrap(np.angle(r))), style, label=tag)
        for a in ax[:, col]:
            if np.isfinite(wc).any():
                a.axvspan(np.nanmin(wc), np.nanmax(wc), color="tab:green", alpha=0.15,
                          label="rigid crossovers")
            a.grid(True, which="both", alpha=0.3)
        ax[0, col].set_title(name)
        ax[0, col].set_ylabel("gain [dB]")
        ax[1, col].set_ylabel("phase [deg]")
        ax[1, col].set_xlabel("omega [rad/s]")
        ax[0, col].legend(fontsize=8)
    paths.append(save_figure(fig, out_dir, "filter-opt", "bode", fmt))

    fig, ax = new_figure(width=8, height=6)
    for tag, style in (("before", "--"), ("after", "-")):
        label, w, resp = res.nichols[tag]
        ax.plot(np.degrees(np.unwrap(np.angle(resp))), 20 * np.log10(np.abs(resp)), style,
                label=f"{tag}: {label}")
    ax.plot([-180], [0], "r+", ms=14)
    ax.set_xlabel("phase [deg]")
    ax.set_ylabel("gain [dB]")
    ax.set_ylim(-60, 40)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Nichols: worst design case before and after")
    paths.append(save_figure(fig, out_dir, "filter-opt", "nichols", fmt))

    fig, ax = new_figure(width=8, height=4.5)
    h = res.optimum.history
    ax.plot([x[1] for x in h], [x[2] for x in h], "o-", ms=3)
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel("best objective")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(True, alpha=0.3)
    ax.set_title("objective history (differential evolution, then SLSQP)")
    paths.append(save_figure(fig, out_dir, "filter-opt", "history", fmt))

    if res.pareto:
        fig, ax = new_figure(width=7, height=5)
        xs = [p["rigid_excess"] for p in res.pareto]
        ys = [p["mode_excess"] for p in res.pareto]
        ax.plot(xs, ys, "o-", label="weighted-sum sweep")
        for p in res.pareto:
            ax.annotate(f"w={p['weight']:.2f}", (p["rigid_excess"], p["mode_excess"]),
                        fontsize=7)
        c = pareto_metrics(res.optimum.score)
        ax.plot([c["rigid_excess"]], [c["mode_excess"]], "r*", ms=14, label="chosen design")
        ax.axvline(0, color="k", lw=0.6)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel("worst rigid-body requirement excess [1] (< 0 met)")
        ax.set_ylabel("worst mode requirement excess [1] (< 0 met)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(save_figure(fig, out_dir, "filter-opt", "pareto", fmt))
    return paths
