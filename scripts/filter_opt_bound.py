"""Which margins requirement binds on the shipped vehicle, where, by how much, and why
filters and gains alone cannot meet it: bounds computed from the model's own flight points.

Not part of the analysis; behind docs/filter-opt.md "The shipped vehicle".  Three bounds,
each a function here (tested in tests/unit/test_filter_bounds.py against an independent
computation) and printed per slice by ``main``:

1. **Rigid-body delay margin** (:func:`delay_margin_bound`).  The rigid pitch loop with
   PD gains and unit filters (the bending filters at the rigid crossover are held to within
   1 dB and 10 deg of unity by C2, and a bending filter adds lag there, not lead) is in
   closed form (:func:`rigid_response`)::

       L(jw) = mu_c eff A(jw) exp(-jw tau) (K_a S_a(jw) + jw K_r S_r(jw)) / (-(w^2 + mu_alpha))

   A the actuator (second order and first-order lags), S_a, S_r the sensor channels
   (bandwidth lag and anti-alias Butterworth), tau the actuator delay + computation delay
   + half a sample (the zero-order hold at 50 Hz; the dispersion ``delay`` scales it).
   Its margins (:func:`rigid_margins`: aero GM = |L(0)| for mu_alpha > 0, the rigid GM at
   the high-frequency -180 deg crossing, PM and delay margin PM / w_c at the gain crossing)
   over the rigid-body cases of the slice (nominal, the 8 corners of mass, C_N_alpha and
   control effectiveness at their vertices, the delay +20 % and the actuator bandwidth
   -20 %), maximised over a grid of PD gains (multiples 1/8 .. 8 of the shipped ones): the
   best **worst-case** delay margin any PD gain pair reaches while meeting aero GM >= 6 dB,
   rigid GM >= 6 dB and PM >= 30 deg in every case.  Why: the aero GM at the
   (C_N_alpha +30 %, effectiveness -30 %) corner needs ``K_a mu_c >= 2 mu_alpha`` there,
   which puts the crossover of the (effectiveness +30 %) corner at a frequency where the
   delay (tau), the actuator and the sensor lags leave too little phase.  The phase
   budget at the best gains' worst case is printed (PD lead, actuator, sensors, delay).
2. **First-mode slope floor** (:func:`slope_floor`, :func:`blend_floor`).  The blended
   first-mode slope ``sum_u w_u s_u (1 + e_u)`` with every unit's error ``|e_u| <= e``
   (e = 0.2, the ``sensor_slope`` dispersion) is at worst ``|sum_u w_u s_u| + e sum_u
   |w_u s_u|``; over every blend weight of two units of opposite slopes the least worst
   case is ``2 e |s_1 s_2| / (|s_1| + |s_2|)`` (at the cancelling weight): no blend of these
   two stations cancels it.  The loop's first-mode peak at that slope, unfiltered
   (``pitch_loop.loop`` with the slope dispersed to the floor), less the -6 dB requirement,
   is the attenuation a gain-stabilising filter must give over the mode's band (+-15 %
   frequency, +-``mode_band``), and the phase lag at the rigid crossover of the ideal
   minimum-phase filter with exactly that attenuation (Bode's gain-phase integral,
   REFERENCES.md C-BODE, :func:`ideal_lag_deg`) comes off the phase margin and so off the
   delay margin (``lag / w_c``).
3. **Low dynamic pressure** (:func:`authority`): the attitude gain the aero GM needs at
   the worst aerodynamic corner, ``K_a >= 2 mu_alpha(C_N_alpha +30 %) / mu_c(eff -30 %)``
   [rad/rad], against the shipped schedule (until the gain design of issue 23 item 2 held
   at its 20 s value before 20 s; now with points from 4.5 s, docs/filter-opt.md) and the
   fin deflection it commands per degree of attitude error.

4. **Lead from the filters at low dynamic pressure** (:func:`section_lead_bound_deg`): at
   the first fin-phase slices (with the 20 s gains held there, as before the gain design)
   the rigid crossover is far below the filters' frequency
   bounds (0.22 rad/s at 4.48 s against w_n, w_d >= 5 rad/s), where a section within the
   bounds leads by at most 8.5 deg: the rate filter's N + 1 = 2 sections 17 deg, far from
   the 54.6 deg the phase margin misses there in the worst corner.
5. **The slosh gain-stabilised** (:func:`slosh_gain_bound`, bound 1c): the attenuation the
   slosh band needs and the ideal minimum-phase filter's lag at the rigid crossover.

    .venv/bin/python scripts/filter_opt_bound.py [configs/launcher.yaml] [TIMES e.g. 51,72]
    .venv/bin/python scripts/filter_opt_bound.py --yardstick [config] [TIMES]  (the old
        all-mode Bode yardstick over a gain grid)
    .venv/bin/python scripts/filter_opt_bound.py --gains [config] [TIMES e.g. 4.48,8.46]
        (:func:`gain_sweep`: do PD gains meeting the rigid-body requirements exist at a
        slice?  Issue 23 item 2: yes at every fin-phase slice, docs/filter-opt.md)
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses import stability as M
from launcher_cli.config import load_config
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, disperse, loop, unit_key

F = NDArray[np.float64]
C = NDArray[np.complex128]

CORNERS = [{}, {"normal_force_slope": 0.3, "control_effectiveness": -0.3},
           {"normal_force_slope": -0.3, "control_effectiveness": 0.3}]
SWEEP = (-0.15, 0.0, 0.15)


# ----------------------------------------------------------------------------- bound 1

def _lag(w: F, tau: float) -> C:
    return 1.0 / (1.0 + 1j * w * tau)


def _butter(w: F, wc: float | None) -> C:
    if not wc:
        return np.ones_like(w, dtype=complex)
    return wc * wc / (wc * wc - w * w + 1j * np.sqrt(2.0) * wc * w)


def actuator_response(fp: FlightPoint, w: F) -> C:
    """The actuator A(jw) without its delay [1]."""
    a = np.ones_like(w, dtype=complex)
    if fp.actuator_kind == "second" and fp.actuator_frequency is not None:
        wn, z = fp.actuator_frequency, fp.actuator_damping
        a = a * wn * wn / (wn * wn - w * w + 2j * z * wn * w)
    for tau in fp.actuator_time_constants:
        if tau > 0:
            a = a * _lag(w, tau)
    return a


def sensor_responses(fp: FlightPoint, w: F) -> tuple[C, C]:
    """The attitude and rate channels S_a(jw), S_r(jw) (lag, anti-alias) [1]."""
    out = []
    for bw, aa in ((fp.imu_bandwidth, fp.imu_anti_alias), (fp.gyro_bandwidth,
                                                           fp.gyro_anti_alias)):
        s = _butter(w, aa)
        if bw is not None:
            s = s * _lag(w, 1.0 / bw)
        out.append(s)
    return out[0], out[1]


def total_delay(fp: FlightPoint, ap: Autopilot, delay_fraction: float = 0.0) -> float:
    """Every pure delay of the loop [s] (actuator, computation, half a sample), scaled by
    ``1 + delay_fraction`` as ``margins`` scales it."""
    half = 0.5 / ap.sample_rate if ap.sample_rate else 0.0
    return (fp.actuator_delay + ap.computation_delay + half) * (1.0 + delay_fraction)


def rigid_response(fp: FlightPoint, ka: F | float, kr: F | float, w: F, tau: float) -> C:
    """Closed-form L(jw) of the rigid PD loop (no drift, slosh, bending; unit filters),
    negative feedback; ``ka``, ``kr`` broadcast against ``w`` [rad/s]."""
    sa, sr = sensor_responses(fp, w)
    gain = fp.mu_c * fp.effectiveness
    plant = gain * actuator_response(fp, w) * np.exp(-1j * w * tau) / (-(w * w) - fp.mu_alpha)
    return plant * (np.asarray(ka)[..., None] * sa + 1j * w * np.asarray(kr)[..., None] * sr)


@dataclass
class RigidMargins:
    aero_gm_db: F       # inf where the vehicle is aerodynamically stable (no such margin)
    rigid_gm_db: F      # nan: no high-frequency -180 deg crossing found
    pm_deg: F           # nan: no gain crossing
    wc: F               # [rad/s]
    dm_s: F             # [s]


def rigid_margins(fp: FlightPoint, ka: F, kr: F, tau: float,
                  w: F | None = None) -> RigidMargins:
    """The rigid PD loop's margins for every gain pair (``ka``, ``kr`` of one shape) from
    :func:`rigid_response` on a dense log grid, crossings interpolated in log w.  The gain
    crossing taken is the highest (the rigid crossover), its PM and delay margin; the rigid
    GM at the first -180 deg crossing above it."""
    w = np.geomspace(1e-3, 400.0, 6000) if w is None else w
    ka, kr = np.atleast_1d(ka).astype(float), np.atleast_1d(kr).astype(float)
    lv = rigid_response(fp, ka, kr, w, tau)                     # (n, n_w)
    g = np.log(np.abs(lv))
    ph = np.unwrap(np.angle(lv), axis=-1)
    ph = ph - 2 * np.pi * np.round((ph[..., :1] + np.pi) / (2 * np.pi))   # start at -pi
    lw = np.log(w)
    n = ka.shape[0]
    pm = np.full(n, np.nan)
    wc = np.full(n, np.nan)
    gm = np.full(n, np.nan)
    for i in range(n):
        idx = np.nonzero((g[i, :-1] > 0) & (g[i, 1:] <= 0))[0]
        if idx.size:
            k = idx[-1]
            t = g[i, k] / (g[i, k] - g[i, k + 1])
            wc[i] = math.exp(lw[k] + t * (lw[k + 1] - lw[k]))
            p = ph[i, k] + t * (ph[i, k + 1] - ph[i, k])
            pm[i] = math.degrees(p + np.pi)
            f = ph[i] + np.pi
            jdx = np.nonzero((f[:-1] > 0) & (f[1:] <= 0) & (np.arange(len(w) - 1) >= k))[0]
            if jdx.size:
                j = jdx[0]
                s = f[j] / (f[j] - f[j + 1])
                gm[i] = -20 / math.log(10) * (g[i, j] + s * (g[i, j + 1] - g[i, j]))
    aero = (20 * np.log10(ka * fp.mu_c * fp.effectiveness / fp.mu_alpha) if fp.mu_alpha > 0
            else np.full(n, np.inf))
    return RigidMargins(aero, gm, pm, wc, np.radians(pm) / wc)


RIGID_CASES: list[dict[str, float]] = (
    [{}] + [{"mass": sm * 0.06, "normal_force_slope": sn * 0.3,
             "control_effectiveness": se * 0.3}
            for sm in (-1, 1) for sn in (-1, 1) for se in (-1, 1)]
    + [{"delay": 0.2}, {"actuator_bandwidth": -0.2}])


@dataclass
class DelayBound:
    time: float
    best_dm_s: float          # the best worst-case delay margin of any feasible gain pair
    ka: float                 # its gains [rad/rad], [s]
    kr: float
    shipped_dm_s: float       # the shipped gains' worst case (same closed form)
    worst_case: dict[str, float]
    wc: float                 # its crossover [rad/s]
    budget_deg: dict[str, float]   # phase at wc: PD lead, actuator, sensors, delay
    n_feasible: int


def delay_margin_bound(fp: FlightPoint, ap: Autopilot, length: float,
                       cases: list[dict[str, float]] | None = None,
                       scales: F | None = None, q_aero: float = 6.0, q_rigid: float = 6.0,
                       q_pm: float = 30.0) -> DelayBound:
    """The best worst-case rigid delay margin over a grid of PD gains (x ``scales`` of the
    shipped ones) meeting aero GM, rigid GM and PM in every rigid case; ``fp`` rigid or not
    (its bending and slosh are ignored: the closed form is the rigid body)."""
    cases = RIGID_CASES if cases is None else cases
    scales = np.geomspace(1 / 8, 8, 41) if scales is None else scales
    sa, sr = np.meshgrid(scales, scales, indexing="ij")
    ka = (ap.attitude_gain * sa).ravel()
    kr = (ap.rate_gain * sr).ravel()
    ka = np.append(ka, ap.attitude_gain)
    kr = np.append(kr, ap.rate_gain)
    dm = np.full(ka.size, np.inf)
    ok = np.ones(ka.size, dtype=bool)
    arg = np.zeros(ka.size, dtype=int)
    for c, vals in enumerate(cases):
        fpd = disperse(fp, {k: v for k, v in vals.items() if k != "delay"}, length)
        r = rigid_margins(fpd, ka, kr, total_delay(fpd, ap, vals.get("delay", 0.0)))
        ok &= ((r.aero_gm_db >= q_aero) & (np.nan_to_num(r.rigid_gm_db, nan=np.inf) >= q_rigid)
               & (np.nan_to_num(r.pm_deg, nan=-1.0) >= q_pm))
        d = np.nan_to_num(r.dm_s, nan=-np.inf)
        worse = d < dm
        arg[worse] = c
        dm = np.minimum(dm, d)
    feas = np.nonzero(ok[:-1])[0]
    shipped = float(dm[-1])
    if not feas.size:
        return DelayBound(fp.time, -math.inf, math.nan, math.nan, shipped, {}, math.nan, {}, 0)
    b = feas[np.argmax(dm[feas])]
    vals = cases[arg[b]]
    fpd = disperse(fp, {k: v for k, v in vals.items() if k != "delay"}, length)
    tau = total_delay(fpd, ap, vals.get("delay", 0.0))
    r = rigid_margins(fpd, ka[b:b + 1], kr[b:b + 1], tau)
    w = np.array([r.wc[0]])
    s_a, s_r = sensor_responses(fpd, w)
    pd = ka[b] * s_a + 1j * w * kr[b] * s_r
    budget = {"pd_lead_and_sensors": float(np.degrees(np.angle(pd[0]))),
              "actuator": float(np.degrees(np.angle(actuator_response(fpd, w)[0]))),
              "delay": float(-np.degrees(w[0] * tau))}
    return DelayBound(fp.time, float(dm[b]), float(ka[b]), float(kr[b]), shipped, vals,
                      float(r.wc[0]), budget, int(feas.size))


# ----------------------------------------------------------------------------- bound 2

def slope_floor(slopes: F, weights: F, fraction: float) -> float:
    """Worst |blended slope| [1/m] when each unit's slope is off by up to ``fraction``:
    ``|sum w s| + fraction sum |w s|``."""
    ws = np.asarray(weights, dtype=float) * np.asarray(slopes, dtype=float)
    return float(abs(ws.sum()) + fraction * np.abs(ws).sum())


def blend_floor(s1: float, s2: float, fraction: float) -> tuple[float, float]:
    """The least worst-case blended slope over every blend weight w of two units
    (``(1 - w) s1 + w s2``, 0 <= w <= 1) and the weight reaching it: for slopes of
    opposite sign ``2 fraction |s1 s2| / (|s1| + |s2|)`` at the cancelling weight
    ``|s1| / (|s1| + |s2|)``, else ``(1 + fraction) min(|s1|, |s2|)`` at a single unit."""
    a1, a2 = abs(s1), abs(s2)
    if s1 * s2 < 0:
        return 2 * fraction * a1 * a2 / (a1 + a2), a1 / (a1 + a2)
    return (1 + fraction) * min(a1, a2), (0.0 if a1 <= a2 else 1.0)


def ideal_lag_deg(need_db: F, w: F, w0: float) -> float:
    """Lag [deg] at ``w0`` of the minimum-phase filter with gain ``-need_db`` on ``w``
    (unit elsewhere), by Bode's gain-phase integral (REFERENCES.md C-BODE)."""
    u = np.log(w)
    a = -need_db / 20 * np.log(10)
    kern = np.log(1 / np.tanh(np.abs(u - np.log(w0)) / 2 + 1e-300))
    return float(-np.degrees(np.trapezoid(np.gradient(a, u) * kern, u) / np.pi))


def worst_slope_case(fp: FlightPoint, mode: int, fraction: float) -> dict[str, float]:
    """The per-unit slope errors (IMU and gyro units alike, +-``fraction``) that push mode
    ``mode``'s blended slope furthest from zero in the direction it already has."""
    m = fp.modes[mode]
    out: dict[str, float] = {}
    for units, slopes, weights in ((fp.imu_units, m.imu_slopes, m.imu_weights),
                                   (fp.gyro_units, m.gyro_slopes, m.gyro_weights)):
        ws = np.asarray(weights) * np.asarray(slopes)
        sgn = 1.0 if ws.sum() >= 0 else -1.0
        for u, x in zip(units, ws, strict=True):
            out[unit_key(u, m.name)] = fraction * sgn * (1.0 if x >= 0 else -1.0)
    return out


@dataclass
class ModeBound:
    time: float
    omega: float                 # [rad/s]
    slope_nominal: float         # blended IMU slope [1/m]
    slope_floor: float           # worst |blended IMU slope| [1/m] under +-fraction per unit
    slope_single: float          # worst with one unit off (the vertex set) [1/m]
    best_blend_floor: float      # the least floor over blend weights of these two units
    peak_db: float               # the unfiltered loop's peak in the band at the floor slope
    need_db: float               # attenuation a gain-stabilising filter must give there
    lag_deg: float               # the ideal filter's lag at the rigid crossover
    wc: float                    # the rigid crossover (nominal, shipped gains) [rad/s]
    pm_deg: float                # the unfiltered rigid PM there (continuous, no drift)
    dm_after_lag_s: float        # (PM - lag) / wc - the delay margin left [s]


def mode_bound(fp: FlightPoint, ap: Autopilot, length: float, mode: int = 0,
               fraction: float = 0.2, band: float = 0.25, peak_db: float = -6.0,
               drift: bool = False) -> ModeBound:
    """Bound 2 at one slice for mode ``mode`` (see the module docstring)."""
    m = fp.modes[mode]
    ws = np.asarray(m.imu_weights) * np.asarray(m.imu_slopes)
    floor = slope_floor(m.imu_slopes, m.imu_weights, fraction)
    single = float(abs(ws.sum()) + fraction * np.abs(ws).max())
    best = (blend_floor(m.imu_slopes[0], m.imu_slopes[1], fraction)[0]
            if len(m.imu_slopes) == 2 else floor)
    ap0 = replace(ap, attitude_filter=(), rate_filter=())
    worst = worst_slope_case(fp, mode, fraction)
    w = np.geomspace(0.05, 2000.0, 20000)
    need = np.zeros_like(w)
    top = -np.inf
    for b in SWEEP:
        fpd = disperse(fp, {**worst, **({"bending_frequency": b} if b else {})}, length)
        g = 20 * np.log10(np.abs(loop(fpd, ap0, drift).response(w)))
        mm = fpd.modes[mode]
        inb = (w >= mm.omega / (1 + band)) & (w <= mm.omega * (1 + band))
        top = max(top, float(g[inb].max()))
        need = np.maximum(need, np.where(inb, np.maximum(g - peak_db, 0.0), 0.0))
    r = rigid_margins(fp, np.array([ap.attitude_gain]), np.array([ap.rate_gain]),
                      total_delay(fp, ap))
    wc, pm = float(r.wc[0]), float(r.pm_deg[0])
    lag = ideal_lag_deg(need, w, wc) if np.isfinite(wc) else math.nan
    return ModeBound(fp.time, m.omega, float(ws.sum()), floor, single, best, top,
                     float(need.max()), lag, wc, pm, math.radians(pm - lag) / wc)


# ----------------------------------------------------------------------------- bound 1b

def phase_available_dm(fp: FlightPoint, ap: Autopilot, w: float,
                       delay_fraction: float = 0.0) -> tuple[float, dict[str, float]]:
    """The largest delay margin [s] a gain crossing at ``w`` [rad/s] can have with PD gains
    and filters that add no phase lead there: ``(pi/2 + arg A + arg S_r - w tau) / w``
    (the PD's lead below 90 deg; the rate channel's sensor lag, the smaller of the two
    channels' lags, since the lead comes from the rate term), and its budget [deg]."""
    ww = np.array([w])
    act = float(np.angle(actuator_response(fp, ww))[0])
    sen = float(np.angle(sensor_responses(fp, ww)[1])[0])
    tau = total_delay(fp, ap, delay_fraction)
    pm = np.pi / 2 + act + sen - w * tau
    return pm / w, {"pd_lead_max": 90.0, "actuator": math.degrees(act),
                    "sensors": math.degrees(sen), "delay": -math.degrees(w * tau)}


@dataclass
class SloshGainBound:
    need_db: float         # attenuation a gain-stabilising filter must give over the band
    lag_deg: float         # the ideal minimum-phase filter's lag at the rigid crossover
    wc: float              # rigid crossover of the gains [rad/s]
    pm_deg: float          # rigid PM of the gains, unit filters (closed form)
    dm_left_s: float       # (PM - lag) / wc: the rigid delay margin left [s]


def slosh_gain_bound(fp: FlightPoint, ap: Autopilot, band: float = 0.25,
                     peak_db: float = -6.0, delay_fraction: float = 0.0,
                     drift: bool = False) -> SloshGainBound:
    """Bound 1c, the other way past the slosh: gain-stabilise it.  The loop with ``ap``'s
    gains, unit filters and no bending mode (slosh kept, ``pitch_loop.loop``) peaks over
    each pendulum's band (``w_s / (1 + band) .. w_s (1 + band)``) by ``need_db`` above
    ``peak_db``; the ideal minimum-phase filter with exactly that attenuation there (unit
    elsewhere, :func:`ideal_lag_deg`, Bode) lags ``lag_deg`` at the rigid crossover ``wc``
    of the closed form (:func:`rigid_margins`), which leaves at most ``(PM - lag) / wc`` of
    rigid delay margin: below the requirement, gain stabilisation fails it too."""
    ap0 = replace(ap, attitude_filter=(), rate_filter=())
    fpd = replace(fp, modes=())
    w = np.geomspace(0.05, 2000.0, 20000)
    g = 20 * np.log10(np.abs(loop(fpd, ap0, drift).response(w)))
    need = np.zeros_like(w)
    for ws in slosh_frequencies(fp):
        inb = (w >= ws / (1 + band)) & (w <= ws * (1 + band))
        need = np.maximum(need, np.where(inb, np.maximum(g - peak_db, 0.0), 0.0))
    r = rigid_margins(fp, np.array([ap.attitude_gain]), np.array([ap.rate_gain]),
                      total_delay(fp, ap, delay_fraction))
    wc, pm = float(r.wc[0]), float(r.pm_deg[0])
    lag = ideal_lag_deg(need, w, wc) if np.isfinite(wc) else math.nan
    return SloshGainBound(float(need.max()), lag, wc, pm, math.radians(pm - lag) / wc)


def section_lead_bound_deg(w: float, freq_bounds: tuple[float, float],
                           zeta_n_bounds: tuple[float, float],
                           zeta_d_bounds: tuple[float, float]) -> float:
    """Bound 5: the most phase lead [deg] one Eq. 20 section with its coefficients inside the
    design space's bounds can give at ``w`` [rad/s] below the lower frequency bound: the
    zeros' lead ``atan2(2 zeta_n w_n w, w_n^2 - w^2)`` grows with zeta_n and falls with w_n,
    the poles' lag ``atan2(2 zeta_d w_d w, w_d^2 - w^2)`` falls with w_d and grows with
    zeta_d, so the maximum is at the corner (w_n low, zeta_n high, w_d high, zeta_d low).
    A filter of n sections leads by at most n times this; the loop's phase moves by at most
    its channels' largest (their gains stay within O(w^2 / w_n^2) of 1 there)."""
    wl, wh = freq_bounds
    if w >= wl:
        raise ValueError("the bound holds below the lower frequency bound")
    wn, zn, wd, zd = wl, zeta_n_bounds[1], wh, zeta_d_bounds[0]
    return math.degrees(math.atan2(2 * zn * wn * w, wn * wn - w * w)
                        - math.atan2(2 * zd * wd * w, wd * wd - w * w))


def slosh_frequencies(fp: FlightPoint) -> list[float]:
    """Each pendulum's frequency ``sqrt(a / l)`` [rad/s]."""
    return [math.sqrt(fp.accel / p.length) for p in fp.pendulums if p.length > 0]


# ----------------------------------------------------------------------------- bound 3

def authority(fp: FlightPoint, ap: Autopilot, length: float, q_aero: float = 6.0,
              fraction: float = 0.3) -> tuple[float, float]:
    """The attitude gain [rad/rad] the aero GM needs at the worst aerodynamic corner
    (C_N_alpha +fraction, effectiveness -fraction), and the shipped gain's ratio to it."""
    fpd = disperse(fp, {"normal_force_slope": fraction, "control_effectiveness": -fraction},
                   length)
    need = 10 ** (q_aero / 20) * max(fpd.mu_alpha, 0.0) / (fpd.mu_c * fpd.effectiveness)
    return float(need), float(ap.attitude_gain / need) if need > 0 else math.inf


# ----------------------------------------------------------------------------- gains

#: the rigid-body cases of the gain sweep: nominal, the corners of mass, C_N_alpha and
#: effectiveness, and the one-at-a-time vertices that move the rigid loop
RIGID_KEYS = ("normal_force_slope", "control_effectiveness", "delay", "actuator_bandwidth",
              "cg", "pitch_inertia")


def rigid_shortfall(ms: list, q) -> float:
    """The worst normalised shortfall [1] of the rigid-body requirements (aero GM, rigid GM,
    PM, delay margin; filter-opt's ``closest`` measure) over judged margins ``ms``
    (:class:`LoopMargins`): inf if a case is unstable or misses a margin it needs."""
    worst = -math.inf
    for m in ms:
        if not m.stable or not np.isfinite(m.phase_margin):
            return math.inf
        if np.isfinite(m.aero_gain_margin):
            worst = max(worst, (q.aero_gain_margin_db - m.aero_gain_margin)
                        / q.aero_gain_margin_db)
        elif m.mu_alpha > 0:
            return math.inf
        if np.isfinite(m.rigid_gain_margin):
            worst = max(worst, (q.rigid_gain_margin_db - m.rigid_gain_margin)
                        / q.rigid_gain_margin_db)
        worst = max(worst, (q.phase_margin_deg - m.phase_margin) / q.phase_margin_deg)
        if np.isfinite(m.delay_margin):
            worst = max(worst, (q.delay_margin_s - m.delay_margin) / q.delay_margin_s)
    return float(worst)


def gain_sweep(fp: FlightPoint, ap: Autopilot, cases: list[dict[str, float]], length: float,
               st, ka: F, kr: F) -> F:
    """The worst rigid-body shortfall (:func:`rigid_shortfall`) of every PD pair ``ka x kr``
    [rad/rad, s] over ``cases`` at one slice, each case judged as ``margins`` judges it
    (``evaluate_batch``: the sampled loop if the computer samples, ``margins_at``): whether
    any gains meet the rigid-body requirements there (issue 23 item 2).  Returns
    (len(ka), len(kr))."""
    from launcher_cli.analyses.stability.evaluation import evaluate_batch

    mus = [disperse(fp, v, length).mu_alpha for v in cases]
    dname = M.delay_requirement(st)
    out = np.full((len(ka), len(kr)), np.inf)
    for i, a in enumerate(ka):
        for j, r in enumerate(kr):
            bs = evaluate_batch(fp, replace(ap, attitude_gain=float(a), rate_gain=float(r)),
                                cases, length, st, [f"bending_{k + 1}" for k in
                                                    range(len(fp.modes))],
                                st.drift, st.discrete, continuous=False, crossings=False)
            out[i, j] = rigid_shortfall([ev.margins_at(mu, dname, st.discrete) for ev, mu
                                         in zip(bs.evaluations, mus, strict=True)],
                                        st.requirements)
    return out


def gains(argv: list[str]) -> None:
    """``--gains [config] [TIMES]``: the best rigid-body shortfall any PD pair of a log grid
    (K_a 1-200 rad/rad, K_r 0.3-100 s, 14 points each) reaches at each slice, the bending
    modes removed (the rigid body alone), over nominal, the corners and RIGID_KEYS'
    vertices."""
    from launcher_cli.analyses.filter_opt import base_cases

    loaded, cfg, st, pts, length = _points(argv)
    cases = [v for n, v in base_cases(loaded) if n == "nominal" or "corner" in n
             or any(k in n for k in RIGID_KEYS)]
    ka, kr = np.geomspace(1.0, 200.0, 14), np.geomspace(0.3, 100.0, 14)
    for fp in pts:
        ap = autopilot_at(cfg, fp)
        sh = gain_sweep(replace(fp, modes=()), ap, cases, length, st, ka, kr)
        i, j = np.unravel_index(int(np.argmin(sh)), sh.shape)
        print(f"t = {fp.time:6.2f} s: mu_c {fp.mu_c:.4g} s^-2; scheduled K_a {ap.attitude_gain:.3g}"
              f", K_r {ap.rate_gain:.3g}: {rigid_shortfall_of(sh, ka, kr, ap)}; best of the "
              f"grid {sh[i, j]:+.3f} at K_a {ka[i]:.3g}, K_r {kr[j]:.3g} ({len(cases)} cases)",
              flush=True)


def rigid_shortfall_of(sh: F, ka: F, kr: F, ap: Autopilot) -> str:
    """The grid's feasible share, as a phrase."""
    n = int(np.sum(sh <= 0))
    return f"{n} of {sh.size} grid pairs meet every rigid requirement"


# ----------------------------------------------------------------------------- report

def _points(argv: list[str], slosh: bool = False):
    path = argv[0] if argv else "configs/launcher.yaml"
    loaded = load_config(path)
    cfg, st = loaded.config, loaded.config.analyses.margins
    conds, _ = M.conditions_for(loaded)
    only = ({float(x) for x in argv[1].split(",")} if len(argv) > 1 else None)
    if only is not None:
        conds = [min(conds, key=lambda c, t=t: abs(c.time - t)) for t in sorted(only)]
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, slosh)
    assert cfg.vehicle is not None
    return loaded, cfg, st, pts, M.vehicle_length(cfg.vehicle)


def main(argv: list[str]) -> None:
    if argv and argv[0] == "--yardstick":
        yardstick(argv[1:])
        return
    if argv and argv[0] == "--gains":
        gains(argv[1:])
        return
    loaded, cfg, st, pts, length = _points(argv, slosh=True)
    q = st.requirements
    print("slosh-crossing delay margin bound (PD, no filter lead): t [s] | slosh w [rad/s] "
          "| DM bound nominal delay / delay +20 % [s] | budget at +20 % [deg] | or "
          "gain-stabilised with the scheduled gains, delay +20 %")
    for fp in pts:
        ap = autopilot_at(cfg, fp)
        if fp.phase != "fins" or not fp.pendulums:
            continue
        ws = min(slosh_frequencies(fp))
        d0, _ = phase_available_dm(fp, ap, ws)
        d1, bud = phase_available_dm(fp, ap, ws, 0.2)
        gb = slosh_gain_bound(fp, ap, st.mode_band, q.mode_peak_gain_db, 0.2)
        print(f"{fp.time:6.1f} | {ws:.2f} | {d0:.4f} / {d1:.4f} | "
              + ", ".join(f"{k} {v:+.1f}" for k, v in bud.items())
              + f" | gain-stabilised (1c): need {gb.need_db:.1f} dB, ideal lag "
              f"{gb.lag_deg:.1f} deg at wc {gb.wc:.2f} rad/s, DM left {gb.dm_left_s:.4f} s",
              flush=True)
    fo = cfg.analyses.filter_opt
    lead = section_lead_bound_deg(0.25, tuple(fo.frequency_bounds_rad_s),
                                  tuple(fo.zeta_n_bounds), tuple(fo.zeta_d_bounds))
    print(f"bound 4: one section's largest lead at 0.25 rad/s {lead:.2f} deg; "
          f"F_rate ({fo.n_sections + 1} sections) {lead * (fo.n_sections + 1):.1f} deg")
    pts = [replace(fp, pendulums=(), body_mass=fp.mass, body_cg=fp.cg,
                   body_inertia=fp.pitch_inertia) for fp in pts]
    print("t [s] | best worst-case rigid DM [s] (gains ka, kr) | shipped (closed form) | "
          "worst case, wc, phase budget [deg] | mode 1: slope nominal / floor (1 unit) / "
          "best blend [1/m], unfiltered peak, need, ideal lag, DM left | K_a aero-GM need")
    for fp in pts:
        ap = autopilot_at(cfg, fp)
        if fp.phase != "fins":
            continue
        db = delay_margin_bound(fp, ap, length, q_aero=q.aero_gain_margin_db,
                                q_rigid=q.rigid_gain_margin_db, q_pm=q.phase_margin_deg)
        mb = mode_bound(fp, ap, length, 0, 0.2, st.mode_band, q.mode_peak_gain_db)
        need, ratio = authority(fp, ap, length, q.aero_gain_margin_db)
        bud = ", ".join(f"{k} {v:+.1f}" for k, v in db.budget_deg.items())
        print(f"{fp.time:6.1f} | {db.best_dm_s:.4f} ({db.ka:.3g}, {db.kr:.3g}; "
              f"{db.n_feasible} feasible) | {db.shipped_dm_s:.4f} | {db.worst_case}, "
              f"wc {db.wc:.2f} rad/s, {bud} | {mb.slope_nominal:+.2e} / {mb.slope_floor:.2e} "
              f"({mb.slope_single:.2e}) / {mb.best_blend_floor:.2e}, {mb.peak_db:+.1f} dB, "
              f"{mb.need_db:.1f} dB, {mb.lag_deg:.1f} deg, {mb.dm_after_lag_s:.4f} s | "
              f"{need:.3g} (x{ratio:.2f})", flush=True)


def yardstick(argv: list[str]) -> None:
    """The all-mode Bode yardstick over a gain grid (nominal and two aero corners)."""
    loaded, cfg, st, pts, length = _points(argv)
    q = st.requirements
    rig = [replace(fp, modes=()) for fp in pts]
    w = np.geomspace(0.05, 2000.0, 20000)
    grid = np.geomspace(0.25, 2.0, 10)
    for fp, fr in zip(pts, rig, strict=True):
        ap0 = replace(autopilot_at(cfg, fp), attitude_filter=(), rate_filter=())
        best = None
        for sa in grid:
            for sr in grid:
                ap = replace(ap0, attitude_gain=ap0.attitude_gain * sa,
                             rate_gain=ap0.rate_gain * sr)
                reps = [M.evaluate(fr, ap, c, length, st, st.drift, False).report
                        for c in CORNERS]
                if not all(r.stable and np.isfinite(r.phase_margin)
                           and r.phase_margin >= q.phase_margin_deg
                           and not (np.isfinite(r.aero_gain_margin)
                                    and r.aero_gain_margin < q.aero_gain_margin_db)
                           and not (np.isfinite(r.rigid_gain_margin)
                                    and r.rigid_gain_margin < q.rigid_gain_margin_db)
                           for r in reps):
                    continue
                pm = min(r.phase_margin for r in reps)
                wc = max(r.crossover_omega for r in reps)
                need = np.zeros_like(w)
                for c in CORNERS:
                    for b in SWEEP:
                        fpd = disperse(fp, {**c, **({"bending_frequency": b} if b else {})},
                                       length)
                        g = 20 * np.log10(np.abs(loop(fpd, ap, st.drift).response(w)))
                        for m in fpd.modes:
                            band = ((w >= m.omega / (1 + st.mode_band))
                                    & (w <= m.omega * (1 + st.mode_band)))
                            need = np.maximum(need, np.where(
                                band, np.maximum(g - q.mode_peak_gain_db, 0.0), 0.0))
                lag = ideal_lag_deg(need, w, wc)
                slack = min(10.0 - lag, pm - lag - q.phase_margin_deg)
                if best is None or slack > best[0]:
                    best = (slack, lag, pm, wc, sa, sr, float(need.max()))
        if best is None:
            print(f"t = {fp.time:5.1f} s: no gains x{grid[0]:.2f}-{grid[-1]:.2f} meet the "
                  "rigid requirements at every corner", flush=True)
            continue
        slack, lag, pm, wc, sa, sr, need = best
        print(f"t = {fp.time:5.1f} s: best slack {slack:+6.1f} deg at ka x{sa:.2f} kr x{sr:.2f}"
              f": crossover up to {wc:.2f} rad/s, rigid PM {pm:.1f} deg, bending needs up to "
              f"{need:.1f} dB, ideal filter lag {lag:.1f} deg", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
