"""Plots of ``lvdyn filter-opt``: Bode of F_att and F_rate before and after, Nichols of the
worst design case before and after, the design history (every candidate's objective against
its evaluation, feasible and infeasible apart), the weighted-sum sweep and the NSGA-II Pareto
front.  :func:`history_figure` and :func:`pareto_front_figure` take plain arrays (as
``filter-opt.h5`` stores them), so the report draws the same figures from the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.analyses.filter_opt import FilterOptResult, pareto_metrics
from launcher_cli.analyses.filter_opt.pareto import OBJECTIVES
from launcher_cli.io.plots import new_figure, save_figure
from launcher_cli.physics.pitch_loop import sections_response

__all__ = ["plot_filter_opt", "history_figure", "pareto_front_figure"]


def history_figure(evaluation: np.ndarray, objective: np.ndarray, feasible: np.ndarray,
                   stage: list[str] | None = None):
    """Every candidate's objective [1] against its evaluation number, feasible (every
    requirement and C2 met on every design case) and infeasible apart, with the best
    objective so far (Deb's rule: the best feasible once one exists) and the first feasible
    candidate marked.  Returns the matplotlib figure."""
    ev = np.asarray(evaluation, dtype=float)
    obj = np.asarray(objective, dtype=float)
    ok = np.asarray(feasible, dtype=bool)
    fig, ax = new_figure(width=8, height=4.5)
    fin = np.isfinite(obj)
    ax.plot(ev[fin & ~ok], obj[fin & ~ok], ".", color="tab:red", ms=4, alpha=0.6,
            label=f"infeasible ({int((fin & ~ok).sum())})")
    ax.plot(ev[fin & ok], obj[fin & ok], ".", color="tab:green", ms=5,
            label=f"feasible ({int((fin & ok).sum())})")
    # best so far, feasible before infeasible
    best, key = [], (True, np.inf)
    for o, f_ in zip(obj, ok, strict=True):
        rank = (not f_, o if np.isfinite(o) else np.inf)
        key = min(key, rank)
        best.append(key[1])
    ax.step(ev, best, where="post", color="k", lw=1.0, label="best so far (feasible first)")
    if ok.any():
        i = int(np.argmax(ok))
        ax.axvline(ev[i], color="tab:green", ls="--", lw=0.8,
                   label=f"first feasible: evaluation {int(ev[i])}")
    if stage is not None and len(stage):
        for k in range(1, len(stage)):
            if stage[k] != stage[k - 1]:
                ax.axvline(ev[k] - 0.5, color="0.5", lw=0.6)
                ax.annotate(stage[k], (ev[k], 1.0), xycoords=("data", "axes fraction"),
                            fontsize=7, va="top", rotation=90, color="0.4")
    ax.set_xlabel("objective evaluation")
    ax.set_ylabel("objective [1]")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("design history: every candidate" + ("" if ok.any()
                                                       else " (none feasible)"))
    return fig


def pareto_front_figure(f: np.ndarray, names: list[str], units: list[str]):
    """The NSGA-II front: each pair of the minimised objectives (one panel per pair; with
    three objectives, the third as colour).  Returns the matplotlib figure."""
    f = np.atleast_2d(np.asarray(f, dtype=float))
    m = f.shape[1]
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] or [(0, 0)]
    fig, axes = new_figure(1, len(pairs), width=4.2 * len(pairs), height=4.0, squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        rest = [k for k in range(m) if k not in (i, j)]
        if rest:
            sc = ax.scatter(f[:, i], f[:, j], c=f[:, rest[0]], s=18, cmap="viridis")
            fig.colorbar(sc, ax=ax, label=f"{names[rest[0]]} [{units[rest[0]]}]")
        else:
            ax.plot(f[:, i], f[:, j], "o", ms=4)
        ax.set_xlabel(f"{names[i]} [{units[i]}]")
        ax.set_ylabel(f"{names[j]} [{units[j]}]")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Pareto front (NSGA-II, {len(f)} non-dominated points; all minimised)",
                 fontsize=10)
    return fig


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

    c = res.optimum.candidates
    fig = history_figure(np.array([x.evaluation for x in c]), np.array([x.objective for x in c]),
                         np.array([x.feasible for x in c], dtype=bool), [x.stage for x in c])
    paths.append(save_figure(fig, out_dir, "filter-opt", "history", fmt))
    if res.front is not None:
        fig = pareto_front_figure(res.front.f, list(res.front.names),
                                  [OBJECTIVES[n][0] for n in res.front.names])
        paths.append(save_figure(fig, out_dir, "filter-opt", "pareto_front", fmt))

    if res.pareto:
        fig, ax = new_figure(width=7, height=5)
        xs = [p["rigid_excess"] for p in res.pareto]
        ys = [p["mode_excess"] for p in res.pareto]
        ax.plot(xs, ys, "o-", label="weighted-sum sweep")
        for p in res.pareto:
            ax.annotate(f"w={p['weight']:.2f}", (p["rigid_excess"], p["mode_excess"]),
                        fontsize=7)
        chosen = pareto_metrics(res.optimum.score)
        ax.plot([chosen["rigid_excess"]], [chosen["mode_excess"]], "r*", ms=14,
                label="chosen design")
        ax.axvline(0, color="k", lw=0.6)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel("worst rigid-body requirement excess [1] (< 0 met)")
        ax.set_ylabel("worst mode requirement excess [1] (< 0 met)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(save_figure(fig, out_dir, "filter-opt", "pareto", fmt))
    return paths
