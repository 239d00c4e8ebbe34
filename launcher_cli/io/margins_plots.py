"""Plots of ``lvdyn margins``: margins versus flight time with requirement lines and the
dispersion envelope, mode peak gains versus time, Bode and Nichols (with the requirement
exclusion zone) of the nominal and dispersed loops at chosen slices."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.analyses.stability import MarginsResult, delay_requirement_of, plot_grid
from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_margins"]

_NICHOLS_FLOOR_DB = -40.0   # the Nichols chart shows |L| above this

_PANELS = [("aero_gain_margin", "aero GM [dB]", "aero_gain_margin_db"),
           ("rigid_gain_margin", "rigid GM [dB]", "rigid_gain_margin_db"),
           ("phase_margin", "phase margin [deg]", "phase_margin_deg"),
           ("delay_margin", "delay margin [s]", "delay_margin_s")]


def _grid(res: MarginsResult, name: str, discrete: bool = False) -> np.ndarray:
    out = np.full((len(res.times), len(res.case_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            rep = ev.discrete if discrete else ev.report
            if rep is not None:
                out[k, c] = float(getattr(rep, name))
    return out


def _envelope(ax, t: np.ndarray, vals: np.ndarray, label: str) -> None:
    if vals.shape[1] > 1:
        with np.errstate(all="ignore"):
            finite = np.where(np.isfinite(vals), vals, np.nan)
            if np.isfinite(finite).any(axis=1).all():
                ax.fill_between(t, np.nanmin(finite, axis=1), np.nanmax(finite, axis=1),
                                color="tab:blue", alpha=0.2, label=label)


def plot_margins(res: MarginsResult, out: Path, fmt: str) -> list[Path]:
    from launcher_cli.config.schema import MarginRequirements

    req = MarginRequirements()
    limits = {"aero_gain_margin": req.aero_gain_margin_db}
    for name, lim, _ in res.requirements:
        limits[name] = lim
    paths = []
    t = res.times
    fig, axes = new_figure(2, 2, 11.0, 7.0, sharex=True)
    delay = delay_requirement_of(res.requirements)
    for ax, (name, lab, _) in zip(axes.ravel(), _PANELS, strict=True):
        if name == "delay_margin":
            name = delay
            lab = "rigid-body delay margin [s]" if delay.startswith("rigid") else lab
        vals = _grid(res, name)
        _envelope(ax, t, vals, "dispersion envelope")
        ax.plot(t, vals[:, 0], "o-", color="tab:blue", ms=3, label="nominal")
        dvals = _grid(res, name, discrete=True)
        if np.isfinite(dvals).any():
            ax.plot(t, dvals[:, 0], "s--", color="tab:orange", ms=3, label="nominal, sampled")
        ax.axhline(limits.get(name, np.nan), color="tab:red", lw=1.2, ls=":",
                   label="requirement")
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("flight time [s]")
    fig.suptitle("Pitch-loop stability margins versus flight time")
    paths.append(save_figure(fig, out, "margins", "versus_time", fmt))
    # mode peak gains
    fig, ax = new_figure(1, 1, 9.0, 4.5)
    for j, m in enumerate(res.mode_names):
        vals = np.array([[ev.report.mode_peak_gain_db.get(m, np.nan) for ev in row]
                         for row in res.evaluations])
        line = ax.plot(t, vals[:, 0], "o-", ms=3, label=m)[0]
        if vals.shape[1] > 1 and np.isfinite(vals).any():
            with np.errstate(all="ignore"):
                ax.fill_between(t, np.nanmin(vals, axis=1), np.nanmax(vals, axis=1),
                                color=line.get_color(), alpha=0.15)
        del j
    ax.axhline(limits.get(f"mode:{res.mode_names[0]}", -6.0) if res.mode_names else -6.0,
               color="tab:red", ls=":", label="gain-stabilised limit")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("peak |L| near the mode [dB]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    paths.append(save_figure(fig, out, "margins", "mode_peak_gain", fmt))
    # Bode and Nichols at the plot slices
    for k in res.plot_slices:
        row = res.evaluations[k]
        fig, (ag, ap) = new_figure(2, 1, 9.0, 7.0, sharex=True)
        fig2, an = new_figure(1, 1, 8.0, 6.5)
        span = [np.inf, -np.inf]
        for c in range(len(row))[::-1]:
            omega = plot_grid(row[c].modes)
            resp = row[c].loop.response(omega)
            g = 20 * np.log10(np.abs(resp))
            ph = np.degrees(np.unwrap(np.angle(resp)))
            # the same branch for every curve: arg L at the lowest frequency in (-360, 0]
            ph = ph - 360.0 * np.round((ph[0] + 180.0) / 360.0)
            nominal = c == 0
            kw = dict(color="tab:blue", lw=1.6, zorder=3, label="nominal") if nominal else \
                dict(color="0.6", lw=0.6, alpha=0.6, label="dispersed" if c == 1 else None)
            ag.semilogx(omega, g, **kw)
            ap.semilogx(omega, ph, **kw)
            keep = g > _NICHOLS_FLOOR_DB
            an.plot(np.where(keep, ph, np.nan), np.where(keep, g, np.nan), **kw)
            if keep.any():
                span[0], span[1] = min(span[0], ph[keep].min()), max(span[1], ph[keep].max())
        ag.axhline(0, color="k", lw=0.8)
        for p0 in (-180.0, -540.0, 180.0):
            ap.axhline(p0, color="k", lw=0.6, ls=":")
        ag.set_ylabel("|L| [dB]")
        ap.set_ylabel("arg L [deg]")
        ap.set_xlabel("frequency [rad/s]")
        ag.legend(fontsize=8)
        ag.grid(True, which="both", alpha=0.3)
        ap.grid(True, which="both", alpha=0.3)
        fig.suptitle(f"Open loop at t = {t[k]:g} s (broken at the actuator command)")
        paths.append(save_figure(fig, out, "margins", f"bode_t{t[k]:g}", fmt))
        gm = limits.get("rigid_gain_margin", 6.0)
        pm = limits.get("phase_margin", 30.0)
        lo, hi = (span[0] - 20.0, span[1] + 20.0) if np.isfinite(span[0]) else (-540.0, 180.0)
        an.set_xlim(lo, hi)
        for centre in np.arange(-180.0 - 360.0 * np.ceil((-180 - lo) / 360.0), hi + 1, 360.0):
            an.fill([centre - pm, centre + pm, centre + pm, centre - pm],
                    [-gm, -gm, gm, gm], color="tab:red", alpha=0.15,
                    label="exclusion zone" if centre == -180.0 else None)
            an.plot(centre, 0.0, "r+", ms=10)
        an.set_xlabel("arg L [deg]")
        an.set_ylabel("|L| [dB]")
        an.set_ylim(_NICHOLS_FLOOR_DB, max(an.get_ylim()[1], 10.0))
        an.grid(True, alpha=0.3)
        an.legend(fontsize=8)
        an.set_title(f"Nichols chart at t = {t[k]:g} s")
        paths.append(save_figure(fig2, out, "margins", f"nichols_t{t[k]:g}", fmt))
    return paths
