"""Bending filters as a design vector, and the batched margin evaluation the optimiser runs.

The paper's Section VI-A (Eqs. 20-21): the attitude filter F_att and the rate filter F_rate
are products of Eq. 20 second-order sections (unit DC gain, :class:`Section`), and the
sections' coefficients ``(w_n, zeta_n, w_d, zeta_d)`` are the design vector.

- :class:`DesignSpace` maps a vector ``x`` of the free parameters onto the two filters (the
  fixed ones keep their initial values); names are ``attitude.<i>.<param>`` and
  ``rate.<i>.<param>``, ``param`` one of :data:`PARAMS`.  Optionally the autopilot's gain
  schedule is free too (the issue's "optionally the PD gains"): ``gains.<i>.<gain>``,
  ``gain`` one of :data:`GAIN_PARAMS`, the value at schedule point ``i``
  (:meth:`DesignSpace.decode_gains`; the loop takes them through ``pitch_loop.Autopilot``).
- C1 (every section stable and minimum phase) is enforced by the bounds (frequencies > 0,
  damping ratios > 0) and checked independently from the sections' poles and zeros
  (:func:`roots`); C2 (the filters leave the rigid body alone) by :func:`rigid_effect`, the
  phase lag [deg] and gain change [dB] of each filter at given crossover frequencies.
- :class:`CaseStack` holds the design cases' plants (actuator, vehicle, sensors: the part
  of the loop that does not depend on the filters, ``pitch_loop.open_plant``), stacked by
  state count; :meth:`CaseStack.evaluate` closes every case's loop with the candidate
  filters (``loop = series(open_plant, controller)``, the same matrices ``pitch_loop.loop``
  builds) and returns the classified margins of all of them from
  :func:`~launcher_cli.physics.margins.batch_margins` and their closed-loop stability from
  :func:`~launcher_cli.physics.margins.batch_unstable` (eigenvalues with a Pade
  approximant of the delay).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.margins import batch_margins, batch_unstable
from launcher_cli.physics.pitch_loop import (
    Autopilot,
    LinearSystem,
    Section,
    controller,
    sections_response,
)

__all__ = ["PARAMS", "GAIN_PARAMS", "DesignSpace", "roots", "rigid_effect", "CaseStack",
           "BatchResult"]

F = NDArray[np.float64]

#: The four coefficients of an Eq. 20 section, in config-key spelling.
PARAMS = ("wn_rad_s", "zeta_n", "wd_rad_s", "zeta_d")
#: The gains of one schedule point: K_a [rad/rad], K_r [s], K_i [1/s] (config spelling).
GAIN_PARAMS = ("attitude", "rate", "integral")


@dataclass(frozen=True)
class DesignSpace:
    """The free filter coefficients (and schedule gains), their bounds, and the fixed rest."""

    names: tuple[str, ...]                  # free parameters, "attitude.0.wn_rad_s", ...
    lower: F
    upper: F
    attitude: tuple[Section, ...]           # initial (and fixed-parameter) design
    rate: tuple[Section, ...]
    gains: F = field(default_factory=lambda: np.zeros((0, 3)))   # (n_points, GAIN_PARAMS)

    def decode(self, x: F) -> tuple[tuple[Section, ...], tuple[Section, ...]]:
        """The two filters with the free parameters set from ``x``."""
        vals = {"attitude": [list(_tup(s)) for s in self.attitude],
                "rate": [list(_tup(s)) for s in self.rate]}
        for name, xv in zip(self.names, np.asarray(x, dtype=float), strict=True):
            which, idx, param = name.split(".")
            if which != "gains":
                vals[which][int(idx)][PARAMS.index(param)] = float(xv)
        return (tuple(Section(*v) for v in vals["attitude"]),
                tuple(Section(*v) for v in vals["rate"]))

    def decode_gains(self, x: F) -> F:
        """The gain schedule (n_points, K_a K_r K_i) with the free gains set from ``x``."""
        g = np.array(self.gains, dtype=float, copy=True)
        for name, xv in zip(self.names, np.asarray(x, dtype=float), strict=True):
            which, idx, param = name.split(".")
            if which == "gains":
                g[int(idx), GAIN_PARAMS.index(param)] = float(xv)
        return g

    def encode(self, attitude: tuple[Section, ...], rate: tuple[Section, ...],
               gains: F | None = None) -> F:
        """The free parameters of the given filters (and gain schedule), as a vector."""
        secs = {"attitude": attitude, "rate": rate}
        g = self.gains if gains is None else gains
        out = []
        for name in self.names:
            which, idx, param = name.split(".")
            if which == "gains":
                out.append(float(g[int(idx), GAIN_PARAMS.index(param)]))
            else:
                out.append(_tup(secs[which][int(idx)])[PARAMS.index(param)])
        return np.array(out, dtype=float)


def _tup(s: Section) -> tuple[float, float, float, float]:
    return (s.wn, s.zeta_n, s.wd, s.zeta_d)


def roots(sections: tuple[Section, ...]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Zeros and poles [rad/s] of a filter, from each section's numerator and denominator
    polynomials ``s^2 + 2 zeta w s + w^2`` (``numpy.roots``)."""
    z = [np.roots([1.0, 2 * s.zeta_n * s.wn, s.wn**2]) for s in sections]
    p = [np.roots([1.0, 2 * s.zeta_d * s.wd, s.wd**2]) for s in sections]
    return _cat(z), _cat(p)


def _cat(xs: list[NDArray[Any]]) -> NDArray[np.complex128]:
    return np.concatenate(xs).astype(complex) if xs else np.zeros(0, complex)


def rigid_effect(sections: tuple[Section, ...], omega: F) -> tuple[F, F]:
    """Phase lag [deg] (positive: lag) and gain change [dB] of a filter at ``omega``."""
    r = sections_response(sections, np.asarray(omega, dtype=float))
    return -np.degrees(np.angle(r)), 20 * np.log10(np.abs(r))


@dataclass
class BatchResult:
    """Classified margins of every design case (arrays of shape (n_cases,))."""

    n_unstable: NDArray[np.int64]
    aero_gain_margin: F
    rigid_gain_margin: F
    phase_margin: F
    delay_margin: F                         # every gain crossing
    rigid_delay_margin: F                   # the rigid-band and drift gain crossings
    crossover_omega: F
    mode_peak_gain_db: F                    # (n_cases, n_modes)
    mode_phase_margin_deg: F                # (n_cases, n_modes), NaN: gain-stabilised


@dataclass
class CaseStack:
    """Design cases' open plants, grouped by state count, ready for batched evaluation.

    ``slice_of[c]`` is the flight slice of case ``c`` (its autopilot gains and delay);
    ``mode_omega`` (n_cases, n_modes) the case's mode frequencies [rad/s] (NaN: the mode is
    absent), ``omega_range`` (n_cases, 2) the crossing search range, ``band`` the mode band.
    """

    plants: list[LinearSystem]
    slice_of: NDArray[np.int64]
    delay_scale: F                           # 1 + the case's delay dispersion
    mode_omega: F
    omega_range: F
    band: float
    pade_order: int
    groups: list[tuple[NDArray[np.int64], F, F, F, F, F]] = field(default_factory=list)

    def __post_init__(self) -> None:
        sizes = np.array([p.A.shape[0] for p in self.plants])
        for n in np.unique(sizes):
            idx = np.nonzero(sizes == n)[0]
            ps = [self.plants[i] for i in idx]
            self.groups.append((idx, np.stack([p.A for p in ps]), np.stack([p.B for p in ps]),
                                np.stack([p.C for p in ps]), np.stack([p.D for p in ps]),
                                np.array([p.delay for p in ps])))

    def loops(self, autopilots: list[Autopilot]
              ) -> list[tuple[NDArray[np.int64], F, F, F, F, F]]:
        """Per group: case indices and the stacked loops (A, B, C, D) with their delays."""
        ctl = [controller(ap) for ap in autopilots]
        out = []
        for idx, ap_, bp, cp, dp, tau_p in self.groups:
            sl = self.slice_of[idx]
            nk = ctl[0].A.shape[0]
            if any(c.A.shape[0] != nk for c in ctl):
                raise ValueError("every slice's controller must have the same state count")
            ak = np.stack([ctl[k].A for k in sl])
            bk = np.stack([ctl[k].B for k in sl])
            ck = np.stack([ctl[k].C for k in sl])
            dk = np.stack([ctl[k].D for k in sl])
            tau_k = np.array([ctl[k].delay for k in sl])
            m, n = len(idx), ap_.shape[1]
            a = np.zeros((m, n + nk, n + nk))
            a[:, :n, :n] = ap_
            a[:, n:, :n] = bk @ cp
            a[:, n:, n:] = ak
            b = np.concatenate([bp, bk @ dp], axis=1)
            c = np.concatenate([dk @ cp, ck], axis=2)
            d = dk @ dp
            out.append((idx, a, b, c, d, (tau_p + tau_k) * self.delay_scale[idx]))
        return out

    def evaluate(self, autopilots: list[Autopilot]) -> BatchResult:
        """Margins and closed-loop stability of every case with the given autopilots."""
        nc, nm = len(self.plants), self.mode_omega.shape[1]
        nan = np.full(nc, np.nan)
        res = BatchResult(np.zeros(nc, np.int64), nan.copy(), nan.copy(), nan.copy(),
                          nan.copy(), nan.copy(), nan.copy(), np.full((nc, nm), np.nan),
                          np.full((nc, nm), np.nan))
        for idx, a, b, c, d, tau in self.loops(autopilots):
            r = batch_margins(a, b, c, d, tau, self.omega_range[idx], band=self.band,
                              mode_omega=self.mode_omega[idx], mode_peaks=True,
                              modes={f"m{j}": 1.0 for j in range(nm)})
            res.n_unstable[idx] = batch_unstable(a, b, c, d, tau, self.pade_order)
            for k in ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
                      "rigid_delay_margin", "crossover_omega"):
                getattr(res, k)[idx] = r[k]
            res.mode_peak_gain_db[idx] = r["mode_peak_gain_db"]
            wgc, pm = r["wc"], r["pm"]
            mw = self.mode_omega[idx]
            for j in range(nm):
                # every gain crossing in the mode's band (as loop_margins counts them)
                with np.errstate(invalid="ignore", divide="ignore"):
                    inb = np.abs(np.log(wgc / mw[:, j:j + 1])) <= np.log1p(self.band)
                sel = np.where(np.isfinite(pm) & inb, np.abs(pm), np.inf).min(axis=1)
                res.mode_phase_margin_deg[idx, j] = np.where(np.isfinite(sel), sel, np.nan)
        return res
