"""The single-loop analyses (continuous and sampled): every crossing, classified margins and
a checked stability verdict; see :mod:`launcher_cli.physics.margins`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from launcher_cli.physics.margins.classify import classify
from launcher_cli.physics.margins.common import (
    DRIFT_CODE,
    RIGID_CODE,
    Crossing,
    MarginReport,
    MarginsError,
)
from launcher_cli.physics.margins.crossings import (
    band_peaks,
    continuous_features,
    default_range,
    delay_margins,
    disk_peak,
    find_crossings,
    phase_360,
    pm_deg,
    search_grid,
)
from launcher_cli.physics.margins.response import HessResponse, abcd, transmission_zeros
from launcher_cli.physics.margins.stability import (
    closed_loop_eigs,
    nyquist_count,
    pade_ss,
    pole_tol,
    series,
    subdivide,
)


@dataclass
class LoopSetup:
    ev: Callable[[np.ndarray], np.ndarray]         # L at real omega on the axis/circle
    ev_c: Callable[[np.ndarray], np.ndarray]       # 1 + L on the Nyquist contour
    f_end_c: complex                               # 1 + L at the contour's far end
    grid: np.ndarray                               # crossing search grid
    nyq_grid: np.ndarray                           # Nyquist grid (starts at 0)
    l0: complex | None
    l_end: tuple[float, complex] | None
    roots_c: np.ndarray                            # poles/zeros, continuous-equivalent
    p_contour: int                                 # open-loop poles outside the contour
    z_contour: int                                 # closed-loop poles outside the contour
    n_ol: int
    n_cl: int
    marginal: int
    pade_order: int
    cl_poles: np.ndarray
    peak_top: float | None = None                  # mode bands end here (None: 1.5 x grid top)


def report_from(s: LoopSetup, modes: dict[str, float] | None, rigid_crossover: float | None,
            band: float, delay_s: float) -> MarginReport:
    reasons: dict[str, str] = {}
    wg, lg, wp, lp = find_crossings(s.ev, s.grid, s.l0, s.l_end)
    nyq = nyquist_count(s.ev_c, s.nyq_grid, s.f_end_c)

    def agree(n: int) -> bool:
        # a marginal closed-loop pole (|Re| <= tol) lies on either side of the contour:
        # the Nyquist count may include it or not
        return s.z_contour <= s.p_contour - n <= s.z_contour + s.marginal

    if not agree(nyq):
        # a whole small loop of 1 + L between two grid points leaves both ends with the
        # same phase: count again with every interval cut in eight before calling it a
        # disagreement
        nyq = nyquist_count(s.ev_c, subdivide(s.nyq_grid, 8), s.f_end_c)
        reasons["nyquist"] = "counted on a grid eight times as fine (the first grid missed "\
            "an encirclement)"
    if not agree(nyq):
        raise MarginsError(
            f"closed-loop poles give {s.z_contour} unstable, the Nyquist count gives "
            f"Z = P - N = {s.p_contour} - {nyq} = {s.p_contour - nyq}")
    modes = dict(modes or {})
    mode_w = np.array(list(modes.values()), dtype=float)
    ph_g, ph_p = phase_360(lg), phase_360(lp)
    pm_g = pm_deg(ph_g)
    dm_g = delay_margins(pm_g, wg)
    with np.errstate(divide="ignore"):
        gdb_g, gdb_p = 20 * np.log10(np.abs(lg)), 20 * np.log10(np.abs(lp))
    cls = classify(wg[None], pm_g[None], dm_g[None], wp[None], gdb_p[None], mode_w,
                    rigid_crossover, band)
    names = list(modes)

    def name(code: int) -> str:
        return "rigid" if code == RIGID_CODE else "drift" if code == DRIFT_CODE else names[code]

    crossings = [Crossing("gain", float(w), float(g), float(p), float(m), float(d),
                          name(int(c)))
                 for w, g, p, m, d, c in zip(wg, gdb_g, ph_g, pm_g, dm_g,
                                             cls["gain_source"][0], strict=True)]
    crossings += [Crossing("phase", float(w), float(g), float(p), float(-g), math.nan,
                           name(int(c)))
                  for w, g, p, c in zip(wp, gdb_p, ph_p, cls["phase_source"][0], strict=True)]
    crossings.sort(key=lambda x: (x.omega, x.kind))
    wc = float(cls["crossover_omega"][0])
    if not np.isfinite(wc):
        reasons["phase_margin"] = "no rigid-band gain crossing (|L| = 1 outside every mode band)"
        reasons["crossover_omega"] = reasons["phase_margin"]
    aero, rgm = float(cls["aero_gain_margin"][0]), float(cls["rigid_gain_margin"][0])
    if not np.isfinite(aero):
        reasons["aero_gain_margin"] = ("no rigid-band phase crossing with |L| > 1 below the "
                                       "rigid crossover (aerodynamically stable or no crossing)")
    if not np.isfinite(rgm):
        reasons["rigid_gain_margin"] = ("no rigid-band phase crossing with |L| < 1 above the "
                                        "rigid crossover")
    dm = float(cls["delay_margin"][0])
    if not np.isfinite(dm):
        reasons["delay_margin"] = "no gain crossing: |L| never equals 1 in the frequency range"
    dmr = float(cls["rigid_delay_margin"][0])
    if not np.isfinite(dmr):
        reasons["rigid_delay_margin"] = "no rigid-band or drift gain crossing"
    peaks = band_peaks(s.ev, modes, band, s.roots_c,
                       float(s.grid[-1]) * 1.5 if s.peak_top is None else s.peak_top)
    mpm: dict[str, float] = {}
    for k, nm in enumerate(names):
        # every gain crossing in the mode's band (the band its peak is taken over), also one
        # that lies nearer to a neighbouring mode (two tanks' slosh share one resonance band)
        sel = [abs(c.margin) for c in crossings if c.kind == "gain"
               and abs(math.log(c.omega / modes[nm])) <= math.log1p(band)]
        mpm[nm] = min(sel) if sel else math.nan
        if not sel:
            reasons[f"mode_phase_margin_deg:{nm}"] = "no gain crossing in band: gain-stabilised"
        del k
    stable = s.n_cl == 0
    if s.marginal:
        reasons["stable"] = f"{s.marginal} closed-loop pole(s) on the stability boundary"
    if stable:
        dgrid = s.nyq_grid[1:] if s.nyq_grid[0] == 0 and s.l0 is None else s.nyq_grid
        l_inf = s.f_end_c - 1.0
        peak, _ = disk_peak(s.ev, dgrid, l_inf if delay_s == 0 else 0.0)
        alpha = 1.0 / peak if peak > 0 else math.inf
        dgm = 20 * math.log10((1 + alpha / 2) / (1 - alpha / 2)) if alpha < 2 else math.inf
        dpm = math.degrees(2 * math.atan(alpha / 2))
    else:
        alpha = dgm = dpm = 0.0
        reasons["disk_margin"] = "closed loop unstable"
    return MarginReport(
        crossings=crossings, aero_gain_margin=aero, rigid_gain_margin=rgm,
        phase_margin=float(cls["phase_margin"][0]), delay_margin=dm, disk_margin=alpha,
        disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm, crossover_omega=wc,
        stable=stable, n_unstable_closed_loop=s.n_cl, n_unstable_open_loop=s.n_ol,
        nyquist_encirclements=nyq, mode_peak_gain_db=peaks, mode_phase_margin_deg=mpm,
        reasons=reasons, pade_order=s.pade_order, closed_loop_poles=s.cl_poles,
        rigid_delay_margin=dmr)


def loop_margins(loop: Any, delay: float = 0.0, *, modes: dict[str, float] | None = None,
                 rigid_crossover: float | None = None, band: float = 0.25,
                 omega_range: tuple[float, float] | None = None) -> MarginReport:
    """Every crossing, the classified margins and the checked stability of a continuous loop.

    Parameters
    ----------
    loop : control.StateSpace, control.TransferFunction or tuple
        SISO loop ``C (sI - A)^-1 B + D`` (or ``(A, B, C, D)``), negative feedback.
    delay : float
        Pure delay in series [s].
    modes : dict[str, float], optional
        Flexible/slosh mode names and natural frequencies [rad/s] for the classification.
    rigid_crossover : float, optional
        Expected rigid-body crossover [rad/s]; default the highest rigid-band gain crossing.
    band : float
        Relative half-width of a mode band (factor ``1 + band``).
    omega_range : tuple[float, float], optional
        Search range [rad/s]; default ``[min |pole| / 10, 10 max |pole|]``.

    Returns
    -------
    MarginReport
        See the module docstring for every field.

    Raises
    ------
    MarginsError
        When the closed-loop pole count and the Nyquist count disagree.
    """
    a, b, c, d, dt = abcd(loop)
    if dt:
        raise ValueError("loop_margins takes a continuous loop; use discrete_loop_margins")
    if delay < 0 or not math.isfinite(delay):
        raise ValueError(f"delay must be finite and >= 0, got {delay}")
    hs = HessResponse(a, b, c, d)
    lam = np.linalg.eigvals(a) if a.size else np.zeros(0, complex)
    zer = transmission_zeros(a, b, c, d)
    roots = np.concatenate([lam, zer])
    tol = pole_tol(lam)
    lo, hi = omega_range if omega_range is not None else default_range(lam)
    on_axis = np.abs(lam.real) <= tol
    eps = 10 * tol if on_axis.any() else 0.0

    def ev(w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        return hs(1j * w) * np.exp(-1j * w * delay)

    def ev_c(w: np.ndarray) -> np.ndarray:
        s = eps + 1j * np.asarray(w, dtype=float)
        return 1.0 + hs(s) * np.exp(-s * delay)

    l0: complex | None = None
    if not on_axis.any() or not (np.abs(lam) <= tol).any():
        with np.errstate(all="ignore"):
            v = complex(hs(np.zeros(1))[0])
        l0 = complex(v.real, 0.0) if np.isfinite(v) else None
    n_int = int((np.abs(lam) <= tol).sum())
    if omega_range is None and n_int:
        # integrators: extend down to where |L| > 1 (|L| ~ w^-n_int below every pole)
        m = abs(ev(np.array([lo]))[0])
        if m < 1:
            lo = lo * m ** (1.0 / n_int) / 10.0
    grid = search_grid(lo, hi, roots)
    # closed-loop poles (Pade for the delay) and the Nyquist grid
    if delay > 0:
        # start where the Pade phase is good over the band with loop gain: the (n, n)
        # approximant's phase error is small while omega delay < n, so from the highest
        # frequency with |L| > 0.01 (-40 dB) up
        with np.errstate(all="ignore"):
            mag = np.abs(ev(grid))
        live = grid[np.isfinite(mag) & (mag > 0.01)]
        w_live = float(live.max()) if live.size else 0.0
        first = int(min(20, max(1, math.ceil(0.5 * w_live * delay) + 1)))
        counts: list[int] = []
        order, cl = 0, np.zeros(0, complex)
        for order in range(first, 31):
            g = series((a, b, c, d), pade_ss(delay, order))
            cl = closed_loop_eigs(*g)
            counts.append(int((cl.real > eps if eps else cl.real > tol).sum()))
            if len(counts) >= 3 and counts[-1] == counts[-2] == counts[-3]:
                break
        else:
            raise MarginsError(f"Pade closed-loop count did not settle by order 30: {counts}")
    else:
        order, cl = 0, closed_loop_eigs(a, b, c, d)
    n_cl = int((cl.real > tol).sum())
    marginal = int((np.abs(cl.real) <= tol).sum())
    z_c = int((cl.real > eps).sum()) if eps else n_cl
    p_c = int((lam.real > eps).sum()) if eps else int((lam.real > tol).sum())
    shifted = roots - eps
    top = max(hi, float(np.abs(roots).max()) if roots.size else hi) * 1e3
    if delay > 0:
        top = max(top, 1e3 / delay)
    bottom = min(lo, eps if eps else lo) / 1e3
    nyq_grid = np.concatenate([[0.0], search_grid(bottom, top, shifted, per_decade=20)])
    setup = LoopSetup(ev=ev, ev_c=ev_c, f_end_c=complex(1.0 + hs.d if delay == 0 else 1.0),
                   grid=grid, nyq_grid=nyq_grid, l0=l0, l_end=None, roots_c=roots,
                   p_contour=p_c, z_contour=z_c, n_ol=int((lam.real > tol).sum()), n_cl=n_cl,
                   marginal=marginal, pade_order=order, cl_poles=cl)
    return report_from(setup, modes, rigid_crossover, band, delay)


def discrete_loop_margins(loop_d: Any, dt: float, *, modes: dict[str, float] | None = None,
                          rigid_crossover: float | None = None,
                          band: float = 0.25) -> MarginReport:
    """Margins of a sampled loop ``L(z) = C (zI - A)^-1 B + D``, ``z = e^(j omega dt)``.

    Parameters
    ----------
    loop_d : control.StateSpace or tuple
        Discrete SISO loop (``dt > 0``) or ``(A, B, C, D)``, negative feedback.
    dt : float
        Sample period [s]; frequencies run over (0, pi / dt) [rad/s].
    modes, rigid_crossover, band
        As for :func:`loop_margins`.

    Returns
    -------
    MarginReport
        As :func:`loop_margins`; delay margins in seconds (``PM_rad / omega``, not in
        samples), phase crossings at 0 and at the Nyquist frequency ``pi / dt`` included when
        ``L`` is real negative there.  Stability from the closed-loop eigenvalues (outside the
        unit circle: unstable), cross-checked by the Nyquist count on the unit circle.
    """
    a, b, c, d, dt_sys = abcd(loop_d)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if dt_sys and dt_sys is not True and abs(dt_sys - dt) > 1e-12 * dt:
        raise ValueError(f"loop sample time {dt_sys} differs from dt = {dt}")
    hs = HessResponse(a, b, c, d)
    p = np.linalg.eigvals(a) if a.size else np.zeros(0, complex)
    zer = transmission_zeros(a, b, c, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.concatenate([np.log(p.astype(complex)), np.log(zer.astype(complex))]) / dt
    roots = roots[np.isfinite(roots)]
    tol = 1e-9 * max(1.0, float(np.abs(p).max()) if p.size else 1.0)
    on_circle = np.abs(np.abs(p) - 1.0) <= tol
    r = 1.0 + 10 * tol if on_circle.any() else 1.0
    w_ny = math.pi / dt
    feats = continuous_features(np.log(p[p != 0].astype(complex)) / dt) if p.size else p
    lo = float(feats.min()) / 10 if feats.size else w_ny / 1e4
    lo = min(lo, w_ny / 1e4)

    def ev(w: np.ndarray) -> np.ndarray:
        return hs(np.exp(1j * np.asarray(w, dtype=float) * dt))

    def ev_c(w: np.ndarray) -> np.ndarray:
        return 1.0 + hs(r * np.exp(1j * np.asarray(w, dtype=float) * dt))

    grid = search_grid(lo, w_ny, roots)
    grid = grid[grid < w_ny]
    with np.errstate(all="ignore"):
        v0 = complex(hs(np.ones(1))[0]) if not (np.abs(p - 1) <= tol).any() else None
        ve = complex(hs(-np.ones(1))[0]) if not (np.abs(p + 1) <= tol).any() else None
    l0 = complex(v0.real, 0) if v0 is not None and np.isfinite(v0) else None
    l_end = (w_ny, complex(ve.real, 0)) if ve is not None and np.isfinite(ve) else None
    cl = closed_loop_eigs(a, b, c, d)
    mag = np.abs(cl)
    n_cl = int((mag > 1 + tol).sum())
    nyq_grid = np.concatenate([[0.0], grid, [w_ny]])
    f_end = complex(ev_c(np.array([w_ny]))[0].real)
    setup = LoopSetup(ev=ev, ev_c=lambda w: ev_c(w), f_end_c=f_end, grid=grid,
                   nyq_grid=nyq_grid, l0=l0, l_end=l_end, roots_c=roots,
                   p_contour=int((np.abs(p) > r).sum()), z_contour=int((mag > r).sum()),
                   n_ol=int((np.abs(p) > 1 + tol).sum()), n_cl=n_cl,
                   marginal=int((np.abs(mag - 1) <= tol).sum()), pade_order=0, cl_poles=cl,
                   peak_top=1.5 * w_ny)
    return report_from(setup, modes, rigid_crossover, band, 0.0)
