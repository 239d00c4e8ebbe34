"""The designed filters as a reader sees them: one row per Eq. 20 section.

Each section of F_att and F_rate is ``(w_d^2 / w_n^2) (s^2 + 2 zeta_n w_n s + w_n^2) /
(s^2 + 2 zeta_d w_d s + w_d^2)`` (unit DC gain, REFERENCES.md C-FILTER): ``w_n`` [rad/s] the
natural frequency of its zeros, ``w_d`` [rad/s] the "damping frequency" of its poles.  The
row gives the four coefficients, the section's numerator and denominator polynomials as the
loop runs them (from the state-space realisation of ``pitch_loop.filter_system``, not from
the four coefficients, so that a reader can check one against the other), the frequency at
which the section acts, and the mode it serves.

Which mode a section serves.  Its kind and the frequency at which it acts:

- ``notch``: zeros and poles within an octave (``|ln(w_n / w_d)| <= ln 2``) and the zeros
  lighter (``zeta_n < zeta_d``): a dip, acting at ``w_n``;
- ``peak``: the same with the poles lighter (``zeta_d < zeta_n``): a resonance, at ``w_d``;
- ``low-pass`` (``w_d < w_n``) or ``lead`` (``w_d > w_n``) otherwise: the gain moves from
  1 to ``(w_d / w_n)^2``, half-way in dB at ``sqrt(w_n w_d)``, where it acts;
- ``unit``: ``w_n = w_d`` and ``zeta_n = zeta_d`` (F = 1), serving none.

It serves the mode (bending or slosh) whose nominal
frequency at one of the design slices (the design's frame: the flight times the optimiser
designed at) is nearest to that frequency on a log scale; the row gives that mode's
frequency, the slice time, and the section's gain there [dB] (negative: it attenuates the
mode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import ss2tf

from launcher_cli.physics.pitch_loop import Section, filter_system, sections_response

__all__ = ["SectionRow", "section_rows", "section_kind", "mode_frames"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class SectionRow:
    """One Eq. 20 section of a designed filter (SI: rad/s, s)."""

    channel: str                  # "attitude" (F_att) or "rate" (F_rate)
    index: int
    natural_frequency: float      # w_n [rad/s] (zeros)
    zeta_n: float                 # [1]
    damping_frequency: float      # w_d [rad/s] (poles)
    zeta_d: float                 # [1]
    numerator: F                  # (3,) b2 s^2 + b1 s + b0: [1, rad/s, rad^2/s^2] x gain
    denominator: F                # (3,) 1, a1, a0: s^2 + a1 s + a0 (monic)
    kind: str                     # notch, peak, low-pass, lead, unit (module docstring)
    acting_frequency: float       # [rad/s] (module docstring)
    serves: str                   # mode name, or "none" (a unit section)
    mode_frequency: float         # [rad/s] nominal, at mode_time (NaN: none)
    mode_time: float              # [s] design slice of that frequency (NaN: none)
    gain_at_mode_db: float        # |section| at mode_frequency [dB] (NaN: none)


def mode_frames(times: list[float], modes: list[dict[str, float]]
                ) -> list[tuple[str, float, float]]:
    """``(mode, frequency [rad/s], time [s])`` of every mode at every design slice."""
    return [(name, float(w), float(t)) for t, m in zip(times, modes, strict=True)
            for name, w in m.items() if np.isfinite(w) and w > 0]


def section_kind(s: Section) -> tuple[str, float]:
    """The section's kind and the frequency [rad/s] where it acts (module docstring)."""
    if s.wn == s.wd and s.zeta_n == s.zeta_d:
        return "unit", float(s.wn)
    if abs(math.log(s.wn / s.wd)) <= math.log(2.0) and s.zeta_n != s.zeta_d:
        return ("notch", float(s.wn)) if s.zeta_n < s.zeta_d else ("peak", float(s.wd))
    return ("low-pass" if s.wd < s.wn else "lead"), float(math.sqrt(s.wn * s.wd))


def _polynomials(sec: Section) -> tuple[F, F]:
    """Numerator and denominator of one section from the loop's own realisation."""
    sys = filter_system((sec,), "f", "u")
    num, den = ss2tf(sys.A, sys.B, sys.C, sys.D)
    num, den = np.asarray(num, dtype=float).ravel(), np.asarray(den, dtype=float).ravel()
    return num / den[0], den / den[0]


def section_rows(attitude: tuple[Section, ...], rate: tuple[Section, ...],
                 frames: list[tuple[str, float, float]]) -> list[SectionRow]:
    """One :class:`SectionRow` per section of F_att, then F_rate.

    Parameters
    ----------
    attitude, rate : tuple of Section
        The designed filters (``w_n``, ``w_d`` in rad/s).
    frames : list of (str, float, float)
        Every mode's nominal frequency [rad/s] at every design slice [s]
        (:func:`mode_frames`).
    """
    out = []
    for channel, secs in (("attitude", attitude), ("rate", rate)):
        for i, s in enumerate(secs):
            num, den = _polynomials(s)
            kind, act = section_kind(s)
            unit = kind == "unit"
            serves, wm, tm, gm = "none", math.nan, math.nan, math.nan
            if frames and not unit:
                d = [abs(math.log(act / w)) for _, w, _ in frames]
                serves, wm, tm = frames[int(np.argmin(d))]
                gm = float(20 * np.log10(abs(sections_response((s,), np.array([wm]))[0])))
            out.append(SectionRow(channel, i, s.wn, s.zeta_n, s.wd, s.zeta_d, num, den,
                                  kind, act, serves, wm, tm, gm))
    return out
