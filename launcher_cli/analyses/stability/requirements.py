"""The margin requirements and the one pass rule that judges a loop against them, shared by
``margins`` and ``filter-opt``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config.schema import MarginsSettings
from launcher_cli.physics.margins import MarginReport
from launcher_cli.physics.pitch_loop import FlightPoint

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


#: The classified margins, as the results datasets name them, with units and long names.
MARGIN_NAMES: dict[str, tuple[str, str]] = {
    "aero_gain_margin": ("dB", "aerodynamic gain margin (gain reduction)"),
    "rigid_gain_margin": ("dB", "rigid-body gain margin (gain increase)"),
    "phase_margin": ("degree", "rigid-body phase margin"),
    "delay_margin": ("s", "delay margin over every gain crossing"),
    "rigid_delay_margin": ("s", "rigid-body delay margin (rigid-band and drift gain crossings)"),
    "disk_margin": ("1", "symmetric disk margin alpha"),
}


def requirement_table(st: MarginsSettings, mode_names: list[str]) -> list[tuple[str, float, str]]:
    r = st.requirements
    rows = [("stable", 1.0, "1"), ("aero_gain_margin", r.aero_gain_margin_db, "dB"),
            ("rigid_gain_margin", r.rigid_gain_margin_db, "dB"),
            ("phase_margin", r.phase_margin_deg, "degree"),
            (delay_requirement(st), r.delay_margin_s, "s")]
    rows += [(f"mode:{m}", r.mode_peak_gain_db, "dB") for m in mode_names]
    return rows


def delay_requirement(st: MarginsSettings) -> str:
    """The margin the delay requirement judges: ``rigid_delay_margin`` (the rigid-band and
    drift crossings, default) or ``delay_margin`` (every crossing), by
    ``requirements.delay_margin_crossings``."""
    return "delay_margin" if st.requirements.delay_margin_crossings == "all" \
        else "rigid_delay_margin"


def delay_requirement_of(requirements: list[tuple[str, float, str]]) -> str:
    """The delay requirement's name in a requirement table (the margin it judges)."""
    return next((q[0] for q in requirements if q[0].endswith("delay_margin")), "delay_margin")


def passes(rep: MarginReport, fp: FlightPoint, st: MarginsSettings, mode_names: list[str]
            ) -> list[bool]:
    return passes_values(bool(rep.stable), float(rep.aero_gain_margin),
                          float(rep.rigid_gain_margin), float(rep.phase_margin),
                          float(getattr(rep, delay_requirement(st))), rep.mode_peak_gain_db,
                          rep.mode_phase_margin_deg, fp.mu_alpha, st, mode_names)


def passes_values(stable: bool, aero: float, rigid: float, phase: float, delay: float,
                   peaks: dict[str, float], mode_pms: dict[str, float], mu_alpha: float,
                   st: MarginsSettings, mode_names: list[str]) -> list[bool]:
    """The requirement check of one loop (the one rule, for a MarginReport or the batched
    engine's arrays)."""
    r = st.requirements

    def at_least(x: float, lim: float, missing_ok: bool) -> bool:
        return missing_ok if not np.isfinite(x) else bool(x >= lim)

    out = [bool(stable),
           at_least(aero, r.aero_gain_margin_db, mu_alpha <= 0),
           at_least(rigid, r.rigid_gain_margin_db, True),
           at_least(phase, r.phase_margin_deg, False),
           at_least(delay, r.delay_margin_s, True)]
    for m in mode_names:
        peak = peaks.get(m, np.nan)
        pm = mode_pms.get(m, np.nan)
        if not np.isfinite(peak):
            out.append(True)           # the mode is absent at this slice
        elif peak <= r.mode_peak_gain_db:
            out.append(True)           # gain-stabilised
        else:                          # must be phase-stabilised with enough margin
            out.append(bool(peak > 0 and np.isfinite(pm) and pm >= r.mode_phase_margin_deg))
    return out
