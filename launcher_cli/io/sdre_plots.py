"""Plots of ``lvdyn sdre-fos-sim``: states with the command (the paper's Fig. 7), rates
(Fig. 8), control deflection (Fig. 9), nominal and uncertain cases overlaid, and the FOS
estimate against the truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.analyses.sdre_fos import SdreResult
from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_sdre"]

_LABEL = {"alpha": "angle of attack alpha [deg]", "q": "pitch rate q [deg/s]",
          "mach": "Mach number [1]", "gamma": "flight-path angle gamma [deg]"}
_DEG = {"alpha", "q", "gamma"}


def _conv(name: str, v: np.ndarray) -> np.ndarray:
    return np.degrees(v) if name in _DEG else v


def plot_sdre(res: SdreResult, out: Path, fmt: str) -> list[Path]:
    paths = []
    shown = [c for c in res.cases if not c.name.startswith("dispersion_")][:6]
    names = res.state_names
    angles = [i for i, s in enumerate(names) if s != "q"]
    fig, axes = new_figure(len(angles), 1, 8.5, 2.4 * len(angles) + 0.8, sharex=True,
                           squeeze=False)
    for row, i in enumerate(angles):
        ax = axes[row, 0]
        for c in shown:
            ax.plot(c.record.fine_time, _conv(names[i], c.record.fine_state[:, i]),
                    label=f"{c.name} (aero x{c.aero_scale:g})")
        if res.alpha_index == i:
            ax.step(res.command_time, np.degrees(res.command_alpha), "k--", where="post",
                    label="command")
        ax.set_ylabel(_LABEL.get(names[i], names[i]))
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("SDRE-FOS: states (truth), nominal and uncertain plants")
    paths.append(save_figure(fig, out, "sdre-fos-sim", "states", fmt))

    if "q" in names:
        i = names.index("q")
        fig, ax = new_figure(1, 1, 8.5, 4.0)
        for c in shown:
            ax.plot(c.record.fine_time, np.degrees(c.record.fine_state[:, i]), label=c.name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(_LABEL["q"])
        ax.set_title("Pitch rate")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(save_figure(fig, out, "sdre-fos-sim", "rates", fmt))

    fig, axes = new_figure(len(res.input_names), 1, 8.5, 3.2 * len(res.input_names) + 0.6,
                           sharex=True, squeeze=False)
    for j, u in enumerate(res.input_names):
        ax = axes[j, 0]
        for c in shown:
            ax.plot(c.record.fine_time, np.degrees(c.record.deflection[:, j])
                    if u != "u_jet" else c.record.deflection[:, j], label=c.name)
        ax.set_ylabel(f"{u} [deg]" if u != "u_jet" else "jet throttle [1]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Control: actual actuator position")
    paths.append(save_figure(fig, out, "sdre-fos-sim", "control", fmt))

    c = res.cases[0]
    fig, axes = new_figure(len(names), 1, 8.5, 2.2 * len(names) + 0.8, sharex=True,
                           squeeze=False)
    for i, s in enumerate(names):
        ax = axes[i, 0]
        ax.plot(c.record.time, _conv(s, c.record.state[:, i]), "-", label="truth")
        ax.plot(c.record.time, _conv(s, c.record.estimate[:, i]), ".", ms=3,
                label="FOS estimate")
        ax.set_ylabel(_LABEL.get(s, s), fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"Estimated versus true states ({c.name}; outputs: "
                 f"{', '.join(res.output_names)})")
    paths.append(save_figure(fig, out, "sdre-fos-sim", "estimate", fmt))
    return paths
