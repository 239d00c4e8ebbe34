"""Campaign plots: per summarised quantity, its histogram and its scatter against the most
influential dispersed parameter (largest |Spearman rank correlation|)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_campaign"]


def plot_campaign(outcome, out_dir: Path, fmt: str = "png") -> list[Path]:
    """``<out>/<subcommand>_campaign_<quantity>.<fmt>`` for every summarised quantity with a
    finite value; returns the paths written."""
    import h5py

    plan = outcome.plan
    stats = outcome.stats
    with h5py.File(outcome.path, "r") as f:
        status = f["/campaign/status"][()]
        arrays = {q: f[f"/campaign/results/{q}"][()] for q in plan.summary}
    ok = status == 1
    rho = stats["rank_correlation"][0]
    written = []
    for a, q in enumerate(plan.summary):
        x = arrays[q][ok]
        fin = np.isfinite(x)
        if not fin.any():
            continue
        units = plan.quantities[q].units
        fig, (h, s) = new_figure(1, 2, width=11.0, height=4.5)
        h.hist(x[fin], bins=max(5, min(50, int(np.sqrt(fin.sum())) * 2)), color="tab:blue")
        h.set_xlabel(f"{q} [{units}]")
        h.set_ylabel("samples")
        h.set_title(f"{plan.subcommand}: {fin.sum()} of {plan.n} samples")
        if plan.parameter_names and np.isfinite(rho[a]).any():
            b = int(np.nanargmax(np.abs(rho[a])))
            s.plot(plan.parameters[ok, b][fin], x[fin], ".", ms=4)
            s.set_xlabel(f"{plan.parameter_names[b]} (dispersion fraction)")
            s.set_ylabel(f"{q} [{units}]")
            s.set_title(f"Spearman rho = {rho[a, b]:+.2f} (most influential)")
        else:
            s.set_axis_off()
        written.append(save_figure(fig, out_dir, f"{plan.subcommand}_campaign", q, fmt))
    return written
