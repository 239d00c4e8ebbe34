"""The margin requirements as a typed object, and the one pass rule that judges a loop against
them, shared by ``margins`` (every case, ``--verify``) and ``filter-opt`` (feasibility).

The rule (:meth:`Requirements.judge`) takes a :class:`LoopMargins`: what a loop's evaluation
found, with the rigid-body margins of the loop with its bending modes removed (slosh kept,
:func:`launcher_cli.analyses.stability.evaluate`).  A margin that exists is held to its limit.
A margin that does not exist fails, with the reason its evaluation gave, except where it does
not exist by physics: the aerodynamic gain margin of an aerodynamically stable vehicle
(``mu_alpha <= 0``), a mode absent at a slice, a gain-stabilised mode's phase margin.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import NamedTuple, overload

import numpy as np

from launcher_cli.config.schema import MarginsSettings
from launcher_cli.physics.margins import MarginReport
from launcher_cli.physics.pitch_loop import FlightPoint

#: The classified margins, as the results datasets name them, with units and long names.
MARGIN_NAMES: dict[str, tuple[str, str]] = {
    "aero_gain_margin": ("dB", "aerodynamic gain margin (gain reduction)"),
    "rigid_gain_margin": ("dB", "rigid-body gain margin (gain increase)"),
    "phase_margin": ("degree", "rigid-body phase margin"),
    "delay_margin": ("s", "delay margin over every gain crossing"),
    "rigid_delay_margin": ("s", "rigid-body delay margin (rigid-band and drift gain crossings)"),
    "disk_margin": ("1", "symmetric disk margin alpha"),
}

#: The rigid-body margins, judged on the loop with its bending modes removed.
RIGID_BODY_NAMES = ("aero_gain_margin", "rigid_gain_margin", "phase_margin",
                    "rigid_delay_margin")


class Requirement(NamedTuple):
    """One requirement: its name (``stable``, a margin of :data:`MARGIN_NAMES` or
    ``mode:<name>``), its limit (margins: at least; a mode's peak gain: at most) and the
    limit's units."""

    name: str
    limit: float
    units: str


@dataclass(frozen=True)
class LoopMargins:
    """What the pass rule judges of one loop.

    Gain margins [dB], phase margins [degree], delay margin [s] (the one the delay
    requirement judges), ``mu_alpha`` [s^-2]; ``mode_peak_gain_db`` and
    ``mode_phase_margin_deg`` per mode name; ``reasons`` why a margin is NaN (by name).
    """

    stable: bool
    aero_gain_margin: float
    rigid_gain_margin: float
    phase_margin: float
    delay_margin: float
    mode_peak_gain_db: dict[str, float]
    mode_phase_margin_deg: dict[str, float]
    mu_alpha: float
    reasons: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Requirements:
    """The requirement table of one analysis: a sequence of :class:`Requirement` (iterates,
    indexes and measures like the list of rows) with the one pass rule."""

    rows: tuple[Requirement, ...]
    mode_names: tuple[str, ...]
    mode_phase_margin_deg: float
    delay_name: str

    @classmethod
    def from_settings(cls, st: MarginsSettings, mode_names: list[str]) -> Requirements:
        """The requirements of ``analyses.margins.requirements`` for these modes."""
        r = st.requirements
        delay = "delay_margin" if r.delay_margin_crossings == "all" else "rigid_delay_margin"
        rows = [Requirement("stable", 1.0, "1"),
                Requirement("aero_gain_margin", r.aero_gain_margin_db, "dB"),
                Requirement("rigid_gain_margin", r.rigid_gain_margin_db, "dB"),
                Requirement("phase_margin", r.phase_margin_deg, "degree"),
                Requirement(delay, r.delay_margin_s, "s")]
        rows += [Requirement(f"mode:{m}", r.mode_peak_gain_db, "dB") for m in mode_names]
        return cls(tuple(rows), tuple(mode_names), float(r.mode_phase_margin_deg), delay)

    def __iter__(self) -> Iterator[Requirement]:
        return iter(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    @overload
    def __getitem__(self, i: int) -> Requirement: ...

    @overload
    def __getitem__(self, i: slice) -> tuple[Requirement, ...]: ...

    def __getitem__(self, i: int | slice) -> Requirement | tuple[Requirement, ...]:
        return self.rows[i]

    @property
    def names(self) -> list[str]:
        """The requirement names, in order."""
        return [q.name for q in self.rows]

    def judge(self, m: LoopMargins) -> list[bool]:
        """Each requirement met (True) or not by the loop ``m`` (the one rule)."""
        return [reason is None for reason in self.verdicts(m)]

    def verdicts(self, m: LoopMargins) -> list[str | None]:
        """Per requirement: None when met, else why not (the value against its limit, or why
        the margin does not exist)."""
        out: list[str | None] = []
        for q in self.rows:
            if q.name == "stable":
                out.append(None if m.stable else "closed loop unstable")
            elif q.name.startswith("mode:"):
                out.append(self._mode(q, m))
            else:
                x = float(getattr(m, "delay_margin" if q.name == self.delay_name else q.name))
                if np.isfinite(x):
                    out.append(None if x >= q.limit else
                               f"{x:.4g} {q.units}, {shortfall(q, x):.3g} {q.units} below "
                               f"the limit {q.limit:g} {q.units}")
                elif q.name == "aero_gain_margin" and m.mu_alpha <= 0:
                    out.append(None)          # aerodynamically stable: no such margin
                else:
                    why = m.reasons.get(q.name) or m.reasons.get(
                        "delay_margin" if q.name == self.delay_name else q.name, "")
                    out.append(f"not found ({why or 'the margin does not exist'})")
        return out

    def criterion(self, q: Requirement) -> str:
        """What requirement ``q`` demands, in words (the summary's, the report's and the
        results file's ``requirements/criterion``)."""
        body = ", of the loop with its bending modes removed (slosh kept)"
        if q.name == "stable":
            return ("closed loop stable (closed-loop poles, cross-checked by the Nyquist "
                    "count), the whole loop")
        if q.name.startswith("mode:"):
            return (f"mode {q.name[5:]}: gain-stabilised with peak |L| at most {q.limit:g} "
                    f"dB, or phase-stabilised (peak above 0 dB) with its phase margin at "
                    f"least {self.mode_phase_margin_deg:g} degree (judged by that phase "
                    "margin, not the gain limit)")
        what = MARGIN_NAMES.get(q.name, (q.units, q.name))[1]
        text = f"{what} at least {q.limit:g} {q.units}"
        if q.name == "aero_gain_margin":
            text += " (none needed where the airframe is aerodynamically stable)"
        if q.name in RIGID_BODY_NAMES:
            text += body
        return text + "; a margin not found fails"

    def _mode(self, q: Requirement, m: LoopMargins) -> str | None:
        name = q.name[5:]
        peak = m.mode_peak_gain_db.get(name, np.nan)
        pm = m.mode_phase_margin_deg.get(name, np.nan)
        if not np.isfinite(peak) or peak <= q.limit:
            return None                # absent at this slice, or gain-stabilised
        if peak > 0 and np.isfinite(pm) and pm >= self.mode_phase_margin_deg:
            return None                # phase-stabilised with enough margin
        return (f"peak {peak:.2f} dB above {q.limit:g} dB" + (
            f", phase margin {pm:.1f} deg below {self.mode_phase_margin_deg:g} deg"
            if peak > 0 and np.isfinite(pm) else ""))


def shortfall(q: Requirement, value: float) -> float:
    """How far ``value`` misses requirement ``q``, in its units (> 0: missed; a margin's
    limit less the margin, a mode peak gain less its limit)."""
    return float(value - q.limit) if q.name.startswith("mode:") else float(q.limit - value)


def requirement_table(st: MarginsSettings, mode_names: list[str]) -> Requirements:
    """The requirements of ``st`` for these modes (:meth:`Requirements.from_settings`)."""
    return Requirements.from_settings(st, mode_names)


def delay_requirement(st: MarginsSettings) -> str:
    """The margin the delay requirement judges: ``rigid_delay_margin`` (the rigid-band and
    drift crossings, default) or ``delay_margin`` (every crossing), by
    ``requirements.delay_margin_crossings``."""
    return "delay_margin" if st.requirements.delay_margin_crossings == "all" \
        else "rigid_delay_margin"


def delay_requirement_of(requirements: Requirements | list[Requirement]) -> str:
    """The delay requirement's name in a requirement table (the margin it judges)."""
    return next((q[0] for q in requirements if q[0].endswith("delay_margin")), "delay_margin")


def loop_margins_of(full: MarginReport, rigid: MarginReport | None, mu_alpha: float,
                    dname: str) -> LoopMargins:
    """The judged margins of one loop: stability, mode peaks and mode phase margins of the
    whole loop ``full``; the rigid-body margins of ``rigid``, the same loop with its bending
    modes removed (``None``: taken from ``full``, as its classification files them);
    ``mu_alpha`` [s^-2] of the flight point, ``dname`` the margin the delay requirement
    judges (:func:`delay_requirement`)."""
    body = rigid if rigid is not None else full
    reasons = {k: v for k, v in body.reasons.items() if k in MARGIN_NAMES}
    if dname == "delay_margin":
        delay = float(full.delay_margin)
        if "delay_margin" in full.reasons:
            reasons["delay_margin"] = full.reasons["delay_margin"]
    else:
        delay = float(body.rigid_delay_margin)
    return LoopMargins(bool(full.stable), float(body.aero_gain_margin),
                       float(body.rigid_gain_margin), float(body.phase_margin), delay,
                       dict(full.mode_peak_gain_db), dict(full.mode_phase_margin_deg),
                       float(mu_alpha), reasons)


def passes(rep: MarginReport, fp: FlightPoint, st: MarginsSettings, mode_names: list[str],
           rigid: MarginReport | None = None) -> list[bool]:
    """The requirement check of one loop's report (``rigid``: its bending-truncated loop's
    report, whose rigid-body margins are judged; see :func:`loop_margins_of`)."""
    return requirement_table(st, mode_names).judge(
        loop_margins_of(rep, rigid, fp.mu_alpha, delay_requirement(st)))


def passes_values(stable: bool, aero: float, rigid: float, phase: float, delay: float,
                  peaks: dict[str, float], mode_pms: dict[str, float], mu_alpha: float,
                  st: MarginsSettings, mode_names: list[str],
                  reasons: dict[str, str] | None = None) -> list[bool]:
    """The requirement check of one loop from its values (the batched engine's arrays)."""
    return requirement_table(st, mode_names).judge(LoopMargins(
        bool(stable), aero, rigid, phase, delay, peaks, mode_pms, mu_alpha, reasons or {}))
