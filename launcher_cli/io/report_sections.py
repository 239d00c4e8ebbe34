"""The report's section per analysis: tables, verdicts and figures from one results file.

Each reader takes the open HDF5 file and fills a ``Section``; it reads datasets only (the
layouts of ``docs/results.md``), never recomputes an analysis. Verdict criteria come from the
results file itself (requirements stored with margins, the settling band in the resolved
config) except the orbit injection tolerance, which the config does not carry: the report
uses ``ORBIT_TOLERANCE`` and says so in the criterion.
"""

from __future__ import annotations

import base64
import io
import warnings
from collections.abc import Callable
from typing import Any

import h5py
import numpy as np
import yaml

from launcher_cli.io.filter_opt_plots import history_figure, pareto_front_figure
from launcher_cli.io.margins_plots import (
    bode_figure,
    group_getter,
    judged_name,
    margins_figure,
    mode_peaks_figure,
    nichols_figure,
)
from launcher_cli.io.plots import new_figure
from launcher_cli.io.report import Figure, Section, Table, Verdict
from launcher_cli.io.trajectory_plots import frequency_response_figure, loads_figure

__all__ = ["READERS", "ORBIT_TOLERANCE", "MARGIN_NAMES"]

# injection tolerance for the orbit verdict (the order of a small launcher's user's manual
# figures); the config gives the target only
ORBIT_TOLERANCE = {"altitude_m": 15.0e3, "inclination_deg": 0.15}

MARGIN_NAMES = ["aero_gain_margin", "rigid_gain_margin", "phase_margin", "rigid_delay_margin",
                "delay_margin", "disk_margin"]
_DPI = 90


# ----------------------------------------------------------------------------- helpers
def _s(v: Any) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def _strings(ds: h5py.Dataset) -> list[str]:
    a = ds[()]
    return [_s(a)] if np.ndim(a) == 0 else [_s(x) for x in a]


def _arr(f: h5py.File | h5py.Group, name: str) -> np.ndarray:
    return np.asarray(f[name][()])


def _num(x: Any, fmt: str = ".4g") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if np.isnan(v):
        return "n/a"
    if np.isinf(v):
        return "inf" if v > 0 else "-inf"
    return format(v, fmt)


def _units(ds: h5py.Dataset) -> str:
    return _s(ds.attrs.get("units", ""))


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _config(f: h5py.File) -> dict[str, Any]:
    try:
        cfg = yaml.safe_load(_s(f["/provenance/config_yaml"][()]))
    except (KeyError, yaml.YAMLError):
        return {}
    return cfg if isinstance(cfg, dict) else {}


def _dig(d: Any, *keys: str, default: Any = None) -> Any:
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return default
        d = d[k]
    return d


def _event_lines(ax, names: list[str], times: np.ndarray, t_max: float) -> None:
    for n, t in zip(names, times, strict=True):
        if ("burn-out" in n or "separation" in n or "ignition" in n) and t <= t_max:
            ax.axvline(t, color="0.75", lw=0.7, zorder=0)


# ----------------------------------------------------------------------------- modes
def read_modes(f: h5py.File, sec: Section) -> None:
    t = _arr(f, "/modes/time")
    fr = np.atleast_2d(_arr(f, "/modes/frequency"))
    n_m = fr.shape[1]
    mass = _arr(f, "/modes/mass") if "/modes/mass" in f else np.full(len(t), np.nan)
    rows = [[_num(ti, "g"), _num(mi, ".6g")] + [_num(v, ".3f") for v in row]
            for ti, mi, row in zip(t, mass, fr, strict=True)]
    sec.tables.append(Table("Bending frequencies per flight-time slice",
                            ["t [s]", "mass [kg]"] + [f"f{i + 1} [Hz]" for i in range(n_m)],
                            rows))
    sec.key_numbers = {"time_s": t, "frequency_Hz": fr,
                       "lowest_frequency_Hz": float(np.nanmin(fr)) if fr.size else None}
    x = _arr(f, "/modes/x")
    shape = _arr(f, "/modes/shape")
    stations = {}
    if "/modes/stations" in f:
        for name, g in f["/modes/stations"].items():
            if "station_m" in g.attrs:
                stations[name] = float(g.attrs["station_m"])
    nt = len(t)
    show = min(nt, 6)
    fig, axes = new_figure(show, 1, 8.0, 1.9 * show + 0.8, sharex=True, squeeze=False)
    for k in range(show):
        ax = axes[k, 0]
        for i in range(min(3, n_m)):
            ax.plot(x, shape[k, i], label=f"mode {i + 1}: {fr[k, i]:.2f} Hz")
        for name, xs in stations.items():
            ax.axvline(xs, color="0.6", ls=":", lw=0.9)
            ax.text(xs, 1.02, name, fontsize=7, rotation=90, va="bottom", ha="center",
                    color="0.4", transform=ax.get_xaxis_transform())
        ax.set_ylabel(f"t = {t[k]:g} s")
        ax.set_ylim(-1.1, 1.1)
        ax.legend(fontsize=7, loc="lower left")
    axes[-1, 0].set_xlabel("station x from the nose tip [m]")
    axes[0, 0].set_title("Mode shapes Z(x) (max |Z| = 1), sensor and effector stations",
                         pad=40)
    sec.figures.append(Figure("Mode shapes per slice (first three modes)", _png(fig)))
    if nt > 1:
        fig, ax = new_figure(1, 1, 8.0, 3.6)
        for i in range(n_m):
            ax.plot(t, fr[:, i], "o-", label=f"mode {i + 1}")
        ax.set_xlabel("flight time [s]")
        ax.set_ylabel("frequency [Hz]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        sec.figures.append(Figure("Bending frequencies against flight time", _png(fig)))


# ----------------------------------------------------------------------------- trajectory
def read_trajectory(f: h5py.File, sec: Section) -> None:
    g = f["/trajectory"]
    t = _arr(g, "time")
    names = _strings(g["events/name"]) if "events/name" in g else []
    times = _arr(g, "events/time") if "events/time" in g else np.zeros(0)
    sec.tables.append(Table("Events", ["event", "t [s]"],
                            [[n, _num(ti, ".2f")] for n, ti in zip(names, times, strict=True)]))
    qbar = _arr(g, "dynamic_pressure")
    mach = _arr(g, "mach")
    alt = _arr(g, "altitude")
    iq = int(np.nanargmax(qbar))
    nx = _arr(g, "axial_load_factor") if "axial_load_factor" in g else None
    kn: dict[str, Any] = {"max_dynamic_pressure_Pa": float(qbar[iq]),
                          "max_dynamic_pressure_time_s": float(t[iq]),
                          "mach_at_max_dynamic_pressure": float(mach[iq]),
                          "final_time_s": float(t[-1])}
    notes = [f"max dynamic pressure {qbar[iq] / 1e3:.1f} kPa at t = {t[iq]:.1f} s "
             f"(Mach {mach[iq]:.2f}, altitude {alt[iq] / 1e3:.1f} km)"]
    if nx is not None:
        ix = int(np.nanargmax(nx))
        kn["max_axial_load_factor"] = float(nx[ix])
        notes.append(f"max axial load factor {nx[ix]:.2f} g at t = {t[ix]:.1f} s")
    if "pitch_rate_deg_s" in g.attrs:
        notes.append(f"pitch programme rate {float(g.attrs['pitch_rate_deg_s']):.4f} deg/s")
    if "notes" in g.attrs and _s(g.attrs["notes"]):
        notes.append(_s(g.attrs["notes"]))
    sec.notes += notes
    if "orbit" in g:
        o = g["orbit"]
        tol_h, tol_i = ORBIT_TOLERANCE["altitude_m"], ORBIT_TOLERANCE["inclination_deg"]
        rows, cls, worst = [], [], (-np.inf, "", "")
        for key, label, scale, unit, tol in (
                ("perigee_altitude_m", "perigee altitude", 1e-3, "km", tol_h * 1e-3),
                ("apogee_altitude_m", "apogee altitude", 1e-3, "km", tol_h * 1e-3),
                ("inclination_rad", "inclination", 180.0 / np.pi, "deg", tol_i)):
            if key not in o or f"target_{key}" not in o:
                continue
            got = float(o[key][()]) * scale
            tgt = float(o[f"target_{key}"][()]) * scale
            d = got - tgt
            ok = abs(d) <= tol
            rows.append([label, f"{got:.2f} {unit}", f"{tgt:.2f} {unit}", f"{d:+.2f} {unit}",
                         f"+/- {tol:g} {unit}", "pass" if ok else "fail"])
            cls.append("pass" if ok else "fail")
            kn[f"orbit_{key}"] = got / scale
            kn[f"target_{key}"] = tgt / scale
            if abs(d) / tol > worst[0]:
                worst = (abs(d) / tol, f"{label} {got:.2f} {unit} against {tgt:.2f} {unit} "
                         f"({d:+.2f} {unit})", label)
        if rows:
            sec.tables.append(Table("Orbit reached against the target",
                                    ["element", "reached", "target", "difference",
                                     "tolerance (report)", "verdict"], rows, cls))
            sec.verdicts.append(Verdict(
                "trajectory", sec.config, "orbit reached against target",
                f"perigee and apogee within {tol_h / 1e3:g} km, inclination within "
                f"{tol_i:g} deg of the target (report tolerance)",
                bool(worst[0] <= 1.0), worst[1], worst[2], float(worst[0])))
    # histories
    fig, axes = new_figure(2, 2, 10.0, 6.0)
    # qbar and Mach over the atmospheric part of the flight only
    t_atm = 1.2 * float(t[np.nonzero(qbar >= 1e-3 * qbar[iq])[0][-1]])
    atm = t <= t_atm
    series = [("altitude", 1e-3, "altitude [km]", None),
              ("inertial_speed", 1e-3, "inertial speed [km/s]", None),
              ("dynamic_pressure", 1e-3, "dynamic pressure [kPa]", atm),
              ("mach", 1.0, "Mach [1]", atm)]
    for ax, (key, sc, lab, m) in zip(axes.flat, series, strict=True):
        m = np.ones(len(t), bool) if m is None else m
        if key in g:
            ax.plot(t[m], _arr(g, key)[m] * sc, lw=1.2)
        _event_lines(ax, names, times, float(t[m][-1]))
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.set_xlabel("flight time [s]")
    axes[1, 0].plot(t[iq], qbar[iq] / 1e3, "rv")
    sec.figures.append(Figure("Ascent histories (grey lines: ignitions, burn-outs, "
                              "separations; red: max dynamic pressure)", _png(fig)))
    fig, axes = new_figure(3, 1, 10.0, 6.5, sharex=True, squeeze=False)
    asc = t <= min(float(t[-1]), float(times[names.index("stage3 separation")]) + 50.0) \
        if "stage3 separation" in names else np.ones(len(t), bool)
    for ax, (key, lab) in zip(axes[:, 0], (("pitch_angle", "pitch angle [deg]"),
                                           ("alpha", "angle of attack [deg]"),
                                           ("fin_pitch", "grid-fin pitch [deg]")), strict=True):
        if key in g:
            ax.plot(t[asc], np.degrees(_arr(g, key)[asc]), lw=1.2)
        _event_lines(ax, names, times, float(t[asc][-1]))
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("flight time [s]")
    sec.figures.append(Figure("Attitude and control during the powered ascent", _png(fig)))
    if "flex" in g:
        _flexible_loads(f, g, sec, kn)
    if "frequency_response" in g:
        _frequency_response(g["frequency_response"], sec, kn)
    sec.key_numbers = kn


def _peak(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """max |x| over every axis but time, and its time."""
    a = np.abs(x).reshape(len(t), -1).max(axis=1)
    i = int(np.argmax(a))
    return float(a[i]), float(t[i])


def _flexible_loads(f: h5py.File, g: h5py.Group, sec: Section, kn: dict[str, Any]) -> None:
    """The flexible stage 1's loads (``/trajectory/flex``): peak q-alpha, fin deflection and
    rate against their limits, bending deflection at the sensor stations, bending moment at
    the load stations, slosh angles; one figure through the gust."""
    x = g["flex"]
    t = _arr(x, "time")
    fin_max = float(x.attrs.get("fin_max_deflection_rad", np.nan))
    fin_rate = float(x.attrs.get("fin_max_rate_rad_s", np.nan))
    gust = _dig(_config(f), "analyses", "trajectory", "flexible", "gust")
    rows, cls = [], []

    def row(label: str, value: str, when: float, limit: str = "", ok: bool | None = None):
        rows.append([label, value, f"{when:.2f}", limit,
                     "" if ok is None else ("within" if ok else "AT LIMIT")])
        cls.append("" if ok is None else ("pass" if ok else "fail"))

    qa, tq = _peak(t, _arr(x, "q_alpha"))
    row("peak q-alpha", f"{qa / 1e3:.2f} kPa rad", tq)
    kn["flex_peak_q_alpha_Pa_rad"] = qa
    d, td = _peak(t, _arr(x, "fin_deflection"))
    row("peak fin deflection", f"{np.degrees(d):.2f} deg", td, f"{np.degrees(fin_max):.1f} deg",
        bool(d < fin_max * (1 - 1e-6)))
    r, tr = _peak(t, _arr(x, "fin_rate"))
    row("peak fin rate", f"{np.degrees(r):.1f} deg/s", tr, f"{np.degrees(fin_rate):.1f} deg/s",
        bool(r < fin_rate * (1 - 1e-6)))
    kn["flex_peak_fin_deflection_rad"], kn["flex_peak_fin_rate_rad_s"] = d, r
    names = [f"{v:g} m" for v in _arr(x, "sensor_station")]
    defl = _arr(x, "bending_deflection")
    for i, name in enumerate(names):
        v, tv = _peak(t, defl[:, i])
        row(f"peak bending deflection at the sensor station {name}", f"{1e3 * v:.2f} mm", tv)
    bm = _arr(x, "bending_moment")
    for i, st in enumerate(_arr(x, "load_station")):
        v, tv = _peak(t, bm[:, i])
        row(f"peak bending moment at {st:g} m", f"{v / 1e3:.1f} kN m", tv)
        kn[f"flex_peak_bending_moment_{st:g}m_N_m"] = v
    slosh = _arr(x, "slosh_angle") if "slosh_angle" in x else None
    if slosh is not None:
        for k in range(slosh.shape[2]):
            v, tv = _peak(t, slosh[:, :, k])
            row(f"peak slosh angle, tank {k + 1}", f"{np.degrees(v):.3f} deg", tv)
    sec.tables.append(Table("Flexible stage 1: loads (peaks over both planes)",
                            ["load", "peak", "at t [s]", "limit", ""], rows, cls))
    g_t = (float(gust["time_s"]), float(gust["duration_s"])) if isinstance(gust, dict) \
        else None
    fig = loads_figure(t, _arr(x, "fin_deflection"), _arr(x, "fin_rate"), fin_max, fin_rate,
                       _arr(x, "q_alpha"), defl, names,
                       slosh if slosh is not None and slosh.shape[2] else None, g_t)
    sec.figures.append(Figure("Flexible stage 1: fins against their limits, q-alpha, bending "
                              "at the sensors and slosh" + (" (orange: the gust)" if g_t
                                                            else ""), _png(fig)))


def _frequency_response(fr: h5py.Group, sec: Section, kn: dict[str, Any]) -> None:
    """The excitation probe's identified broken-loop response against margins' loop at the
    window's centre (both written by the analysis: ``predicted_*``)."""
    w, gm, pm = _arr(fr, "omega"), _arr(fr, "gain_db"), _arr(fr, "phase_deg")
    t = float(_arr(fr, "time"))
    if "predicted_gain_db" not in fr:
        sec.notes.append(f"frequency response at t = {t:g} s identified; no predicted loop in "
                         "the file")
        return
    gp, pp = _arr(fr, "predicted_gain_db"), _arr(fr, "predicted_phase_deg")
    dg = gm - gp
    dp = (pm - pp + 180.0) % 360.0 - 180.0
    sec.tables.append(Table(
        f"Frequency-response probe at t = {t:g} s: identified against margins' loop",
        ["omega [rad/s]", "identified [dB]", "predicted [dB]", "difference [dB]",
         "identified [deg]", "predicted [deg]", "difference [deg]"],
        [[_num(a, ".3g"), f"{b:.2f}", f"{c:.2f}", f"{e:+.2f}", f"{h:.1f}", f"{i:.1f}",
          f"{j:+.1f}"] for a, b, c, e, h, i, j in zip(w, gm, gp, dg, pm, pp, dp, strict=True)]))
    kn["frequency_response_max_gain_difference_dB"] = float(np.abs(dg).max())
    kn["frequency_response_max_phase_difference_deg"] = float(np.abs(dp).max())
    sec.notes.append(f"frequency-response probe at t = {t:g} s: the identified loop agrees "
                     f"with margins' within {np.abs(dg).max():.2f} dB and "
                     f"{np.abs(dp).max():.1f} deg at {len(w)} frequencies")
    c = fr["predicted_curve"] if "predicted_curve" in fr else None
    if c is not None:
        fig = frequency_response_figure(w, gm, pm, _arr(c, "omega"), _arr(c, "gain_db"),
                                        _arr(c, "phase_deg"), t)
        sec.figures.append(Figure(f"Broken-loop response at t = {t:g} s: identified in flight "
                                  "(points) over margins' predicted loop (line)", _png(fig)))


# ----------------------------------------------------------------------------- hopf
def _intervals(t: np.ndarray, unstable: np.ndarray) -> list[tuple[float, float]]:
    out, start = [], None
    for ti, u in zip(t, unstable, strict=True):
        if u and start is None:
            start = ti
        elif not u and start is not None:
            out.append((float(start), float(ti)))
            start = None
    if start is not None:
        out.append((float(start), float(t[-1])))
    return out


def read_hopf(f: h5py.File, sec: Section) -> None:
    g = f["/hopf-locus"]
    tanks = _s(g.attrs.get("tanks", "tank 1,tank 2")).split(",")
    while len(tanks) < 2:
        tanks.append(f"tank {len(tanks) + 1}")
    loc = g["locus"]
    le1, le2, br = _arr(loc, "eps1"), _arr(loc, "eps2"), _arr(loc, "branch")
    lf = _arr(loc, "frequency")
    ends = _s(loc.attrs.get("branch_ends", "")).split("; ")
    rows = []
    for k in np.unique(br):
        m = br == k
        e = next((x.split(": ", 1)[1] for x in ends if x.startswith(f"branch {k}:")), "")
        rows.append([str(int(k)), str(int(m.sum())), f"{lf[m].min():.4f} - {lf[m].max():.4f}",
                     e])
    sec.tables.append(Table("Hopf locus branches", ["branch", "points", "frequency [Hz]",
                                                    "ends"], rows))
    kn: dict[str, Any] = {"locus_points": int(len(le1)), "branches": int(len(rows))}
    p = g["path"]
    pt = _arr(p, "time") if "time" in p else np.zeros(0)
    if len(pt):
        pmr = _arr(p, "max_real")
        pe1, pe2 = _arr(p, "eps1"), _arr(p, "eps2")
        c = p["crossings"]
        ct, cd = _arr(c, "time"), _arr(c, "direction")
        ce1, ce2 = _arr(c, "eps1"), _arr(c, "eps2")
        sec.tables.append(Table(
            "Drain-out path crossings of the locus",
            ["t [s]", f"epsilon_1 ({tanks[0]})", f"epsilon_2 ({tanks[1]})", "direction"],
            [[f"{a:.2f}", f"{b:.4f}", f"{d:.4f}", "becomes unstable" if s > 0
              else "becomes stable"] for a, b, d, s in zip(ct, ce1, ce2, cd, strict=True)],
            ["fail" if s > 0 else "pass" for s in cd]))
        iv = _intervals(pt, pmr > 0)
        i = int(np.nanargmax(pmr))
        ok = not iv
        if iv:
            sec.notes.append("unstable along the path: " + "; ".join(
                f"t = {a:.1f} to {b:.1f} s ({b - a:.1f} s)" for a, b in iv))
        sec.verdicts.append(Verdict(
            "hopf-locus", sec.config, "drain-out path stable",
            "max Re(lambda) <= 0 all along the path", ok,
            f"max Re(lambda) {pmr[i]:+.3g} s-1" + (
                f"; unstable for {sum(b - a for a, b in iv):.1f} s" if iv else ""),
            f"t = {pt[i]:.1f} s, eps = ({pe1[i]:.3f}, {pe2[i]:.3f})", float(pmr[i])))
        kn.update({"path_max_real_s-1": float(pmr[i]), "path_max_real_time_s": float(pt[i]),
                   "crossing_time_s": ct, "crossing_direction": cd,
                   "unstable_intervals_s": [list(x) for x in iv]})
    else:
        sec.notes.append("no drain-out path configured: no path verdict")
    sec.key_numbers = kn
    # locus over the map
    from matplotlib.colors import TwoSlopeNorm

    fig, ax = new_figure(1, 1, 7.0, 6.0)
    me, mr = _arr(g, "map/eps1"), _arr(g, "map/max_real")
    lim = max(float(np.nanmax(np.abs(mr))), 1e-12)
    pc = ax.pcolormesh(me, _arr(g, "map/eps2"), mr, cmap="RdBu_r", shading="nearest",
                       norm=TwoSlopeNorm(0.0, -lim, lim))
    fig.colorbar(pc, ax=ax, label="max Re(lambda) [1/s] (red: unstable)")
    for k in np.unique(br):
        m = br == k
        ax.plot(le1[m], le2[m], "k-", lw=2, label="Hopf locus" if k == br.min() else None)
    if len(pt):
        ax.plot(pe1, pe2, "-", color="darkorange", lw=2, label="drain-out path")
        ax.plot(ce1, ce2, "o", mfc="yellow", mec="k", ms=8, label="crossings")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel(f"epsilon_1: fill of tank 1 ({tanks[0]}) [1]")
    ax.set_ylabel(f"epsilon_2: fill of tank 2 ({tanks[1]}) [1]")
    ax.legend(fontsize=8, loc="upper left")
    sec.figures.append(Figure("Hopf locus over the stability map, drain-out path and "
                              "crossings", _png(fig)))
    if "simulation/time" in g and len(g["simulation/time"]) and "simulation/slosh_angle" in g:
        st = _arr(g, "simulation/time")
        sa = np.atleast_2d(_arr(g, "simulation/slosh_angle"))
        fig, axes = new_figure(2 + bool(len(pt)), 1, 9.0, 7.0, sharex=True, squeeze=False)
        for j in range(sa.shape[1]):
            name = tanks[j] if j < len(tanks) else f"tank {j + 1}"
            axes[0, 0].plot(st, np.degrees(sa[:, j]), lw=0.8, label=name)
            axes[1, 0].semilogy(st, np.maximum(np.abs(np.degrees(sa[:, j])), 1e-12), lw=0.8)
        axes[0, 0].set_ylabel("slosh angle [deg]")
        axes[0, 0].legend(fontsize=8)
        axes[1, 0].set_ylabel("|slosh angle| [deg]")
        if len(pt):
            axes[2, 0].plot(pt, pmr, "k-")
            axes[2, 0].axhline(0.0, color="r", lw=0.8)
            axes[2, 0].set_ylabel("max Re(lambda) [1/s]")
        for ax in axes[:, 0]:
            for tc in (ct if len(pt) else []):
                ax.axvline(tc, color="darkorange", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time along the drain-out path [s] (dashed: crossings)")
        sec.figures.append(Figure("Slosh history of the drain-out simulation", _png(fig)))


# ----------------------------------------------------------------------------- sdre
_SDRE_COLS = [("settling_time_s", "settling [s]"), ("overshoot_percent", "overshoot [%]"),
              ("steady_state_error_rad", "steady-state error [rad]"),
              ("peak_control", "peak control"), ("rms_control", "RMS control"),
              ("peak_estimation_error", "peak estimation error"),
              ("limit_fraction", "time at a limit [1]")]


class _SdreCase:
    """One simulated case of either results layout (``/sdre-fos-sim`` as format 3 writes it
    and open_results reads format 2; format 1 ``/sim``), as arrays (n, n_states) / (n, n_inputs)."""

    def __init__(self, f: h5py.File, c: str, i: int, states: list[str], inputs: list[str]):
        if "/sdre-fos-sim/case" in f:
            g = f[f"/sdre-fos-sim/cases/{c}"]
            m = f["/sdre-fos-sim/metrics"]
            self.metrics = {k: float(m[k][i]) for k in m}
            self.aero = float(f["/sdre-fos-sim/aero_scale"][i]) if "/sdre-fos-sim/aero_scale" in f \
                else np.nan
            self.noise = int(g.attrs.get("noise", 0))

            def stack(name: str, names: list[str]) -> np.ndarray:
                return np.column_stack([g[f"{name}/{s}"][()] for s in names])

            self.fine_time, self.time = g["fine_time"][()], g["time"][()]
            self.fine_state = stack("fine_state", states)
            self.reference = stack("reference", states)
            self.estimate = stack("state_estimate", states)
            self.state = stack("state", states)
            self.deflection = stack("deflection", inputs)
        else:
            g = f[f"/sim/{c}"]
            m = g["metrics"]
            self.metrics = {k: float(m[k][()]) for k in m}
            self.aero = g.attrs.get("aero_scale", np.nan)
            self.noise = int(g.attrs.get("noise", 0))
            self.fine_time, self.time = _arr(g, "fine_time"), _arr(g, "time")
            self.fine_state = np.atleast_2d(_arr(g, "fine_state"))
            self.reference = np.atleast_2d(_arr(g, "reference"))
            self.estimate = np.atleast_2d(_arr(g, "state_estimate"))
            self.state = np.atleast_2d(_arr(g, "state"))
            self.deflection = np.atleast_2d(_arr(g, "deflection"))


def read_sdre(f: h5py.File, sec: Section) -> None:
    new = "/sdre-fos-sim/case" in f
    g = f["/sdre-fos-sim" if new else "/sim"]
    cases = _strings(g["case"] if new else g["case_names"])
    states = _strings(g["state_names"])
    inputs = _strings(g["input_names"]) if "input_names" in g else ["u"]
    data = {c: _SdreCase(f, c, i, states, inputs) for i, c in enumerate(cases)}
    band = float(_dig(_config(f), "analyses", "sdre_fos", "settle_band_rad", default=0.005))
    rows, cls, kn = [], [], {}
    worst: tuple[float, str] = (-np.inf, "")
    verdict_ok: bool | None = True
    for c in cases:
        met = data[c].metrics
        kn[c] = met
        aero = data[c].aero
        ok: bool | None = None
        if "steady_state_error_rad" in met:
            sse = met["steady_state_error_rad"]
            ok = bool(np.isfinite(sse) and sse <= band
                      and np.isfinite(met.get("max_abs_state", 0.0)))
            if sse > worst[0]:
                worst = (sse, c)
        else:
            verdict_ok = None
        if ok is False and verdict_ok is not None:
            verdict_ok = False
        rows.append([c, _num(aero, "g"), "yes" if data[c].noise else "no"]
                    + [_num(met.get(k, np.nan)) for k, _ in _SDRE_COLS]
                    + ["n/a" if ok is None else ("tracks" if ok else "fails")])
        cls.append("" if ok is None else ("pass" if ok else "fail"))
    sec.tables.append(Table(
        f"Per-case metrics (tracking: steady-state error <= settle band {band:g} rad)",
        ["case", "aero scale", "noise"] + [h for _, h in _SDRE_COLS] + ["verdict"],
        rows, cls))
    if verdict_ok is not None and cases:
        sec.verdicts.append(Verdict(
            "sdre-fos-sim", sec.config, "SDRE-FOS tracking, every case",
            f"steady-state alpha error <= {band:g} rad (settle_band_rad) in every case",
            verdict_ok, f"steady-state error {worst[0]:.3g} rad", f"case '{worst[1]}'",
            float(worst[0])))
    else:
        sec.notes.append("no tracked angle of attack (alpha_state): no tracking verdict")
    sec.key_numbers = {"settle_band_rad": band, "cases": kn}
    shown = [c for c in cases if not c.startswith("dispersion_")][:6]
    ia = states.index("alpha") if "alpha" in states else 0
    fig, axes = new_figure(3, 1, 9.0, 7.5, sharex=True, squeeze=False)
    for c in shown:
        dc = data[c]
        ft, fs = dc.fine_time, dc.fine_state
        (line,) = axes[0, 0].plot(ft, fs[:, ia], lw=1.0, label=c)
        tt, ref = dc.time, dc.reference
        axes[0, 0].step(tt, ref[:, ia], where="post", color=line.get_color(), ls="--", lw=0.8)
        d = dc.deflection
        axes[1, 0].plot(ft if len(d) == len(ft) else tt[:len(d)], d[:, 0], lw=1.0)
        est, xs = dc.estimate, dc.state
        axes[2, 0].semilogy(tt[1:], np.maximum(np.abs(est[1:, ia] - xs[1:, ia]), 1e-16),
                            lw=0.8)
    axes[0, 0].set_ylabel(f"{states[ia]} (dashed: trim reference)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].set_ylabel("actuator position [rad]")
    axes[2, 0].set_ylabel(f"|FOS error in {states[ia]}|")
    axes[-1, 0].set_xlabel("time [s]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3)
    sec.figures.append(Figure("Responses: tracked state, actuator, FOS estimation error",
                              _png(fig)))


# ----------------------------------------------------------------------------- margins
def _requirement_data(g: h5py.Group, name: str) -> tuple[str, np.ndarray] | None:
    """The dataset a requirement constrains: the one the verdict judges (the sampled loop's,
    rigid-body margins of the loop with its bending modes removed:
    :func:`~launcher_cli.io.margins_plots.judged_name`), else by name, less a min/max
    prefix or suffix."""
    judged, _ = judged_name(group_getter(g), name)
    if judged is not None and g[judged].ndim >= 2:
        return judged, np.asarray(g[judged][()], dtype=float)
    cands = [name]
    for fix in ("_min", "_max", "_minimum", "_maximum", "_limit"):
        if name.endswith(fix):
            cands.append(name[: -len(fix)])
    for fix in ("min_", "max_", "minimum_", "maximum_"):
        if name.startswith(fix):
            cands.append(name[len(fix):])
    for c in cands:
        if c in g and isinstance(g[c], h5py.Dataset) and g[c].ndim >= 2:
            return c, np.asarray(g[c][()], dtype=float)
    return None


def _direction(value: np.ndarray, limit: float, passed: np.ndarray, name: str) -> int:
    """+1 when the requirement is a lower bound (value >= limit), -1 an upper bound; read
    from which of the two agrees with the stored pass flags."""
    ok = np.isfinite(value)
    if ok.any():
        lower = np.sum((value[ok] >= limit) == passed[ok])
        upper = np.sum((value[ok] <= limit) == passed[ok])
        if lower != upper:
            return 1 if lower > upper else -1
    return -1 if ("peak" in name or name.endswith("_max")) else 1


def margins_verdicts(g: h5py.Group, analysis: str, config: str,
                     label: str = "") -> tuple[list[Verdict], Table | None, int | None]:
    """Verdicts per requirement of a group in the margins layout, their table, and the time
    index of the worst requirement (violated first, loop margins before mode peaks, then the
    largest violation relative to the limit) for the Nichols plot."""
    t = np.asarray(g["time"][()])
    cases = _strings(g["case_names"])
    if "requirements/name" not in g or "pass" not in g:
        return [], None, None
    rn = _strings(g["requirements/name"])
    rl = np.atleast_1d(np.asarray(g["requirements/limit"][()], dtype=float))
    ru = _strings(g["requirements/units"]) if "requirements/units" in g else [""] * len(rn)
    ps = np.asarray(g["pass"][()], dtype=bool).reshape(len(t), len(cases), len(rn))
    crits = _strings(g["requirements/criterion"]) if "requirements/criterion" in g else None
    loop = _s(g.attrs.get("verdict_loop", "sampled" if "discrete" in g else "continuous"))
    out, rows, cls = [], [], []
    worst_k, worst_score = None, -np.inf
    for r, (name, lim, unit) in enumerate(zip(rn, rl, ru, strict=True)):
        passed = ps[:, :, r]
        ok = bool(passed.all())
        data = (None if name.startswith("mode:") or name == "stable"
                else _requirement_data(g, name))
        worst, where, value = "", "", None
        if name.startswith("mode:"):
            worst, where, k, score, value = _mode_worst(g, name, lim, passed, t, cases)
        elif data is not None:
            dname, v = data
            extra = None
            if v.ndim == 3:             # (n_t, n_c, n_modes): the worst mode per point
                with warnings.catch_warnings():    # a point without any mode: NaN
                    warnings.simplefilter("ignore", RuntimeWarning)
                    sgn = _direction(np.nanmin(v, axis=2), lim, passed, name)
                    extra = (np.nanargmin if sgn > 0 else np.nanargmax)(
                        np.where(np.isnan(v), np.inf * sgn, v), axis=2)
                    v = np.nanmin(v, axis=2) if sgn > 0 else np.nanmax(v, axis=2)
            else:
                sgn = _direction(v, lim, passed, name)
            slack = sgn * (v - lim)     # < 0: violated
            if np.isfinite(slack).any():
                k, c = (int(i) for i in np.unravel_index(np.nanargmin(slack), slack.shape))
                value = float(v[k, c])
                gap = float(slack[k, c])
                worst = (f"{'min' if sgn > 0 else 'max'} {value:.4g} {unit} ({abs(gap):.3g} "
                         f"{unit} {'beyond' if gap >= 0 else 'short of'} the limit)")
                lost = int((~passed & ~np.isfinite(v)).sum())
                if lost:
                    worst += f"; not found in {lost} of {passed.size}"
                where = f"t = {t[k]:g} s, case '{cases[c]}'"
                if extra is not None and "mode_names" in g:
                    where += f", mode '{_strings(g['mode_names'])[extra[k, c]]}'"
                score = -float(slack[k, c]) / max(abs(lim), 1e-12)
            else:
                worst, score = f"no finite {dname}", -np.inf
                k = None
        else:
            bad = np.argwhere(~passed)
            k = int(bad[0][0]) if len(bad) else None
            what = "unstable" if name == "stable" else "missed"
            worst = (f"{what} in {len(bad)} of {passed.size} slice-cases" if len(bad) else
                     f"met in all {passed.size} slice-cases")
            if len(bad):
                where = f"first at t = {t[bad[0][0]]:g} s, case '{cases[bad[0][1]]}'"
            score = float(len(bad))
        if not ok:
            score += 1e6                # a violated requirement outranks every met one,
        if data is not None and data[0].rsplit("/", 1)[-1] in MARGIN_NAMES:
            score += 1e3                # and a loop margin (the Nichols plot) a mode peak
        if k is not None and score > worst_score:
            worst_k, worst_score = int(k), score
        if crits is not None:
            crit = f"{crits[r]} ({loop} loop)"
        elif data is not None:
            crit = f"{name} {'>=' if sgn > 0 else '<='} {lim:g} {unit}"
        else:
            crit = f"{name}, limit {lim:g} {unit} (stored pass flags)"
        out.append(Verdict(analysis, config, f"{label}{name}", crit, ok, worst, where, value))
        rows.append([name, crit, worst, where, "pass" if ok else "fail"])
        cls.append("pass" if ok else "fail")
    table = Table(f"{label}requirements, worst case over flight time and cases",
                  ["requirement", "criterion", "worst", "where", "verdict"], rows, cls)
    return out, table, worst_k


def _mode_worst(g: h5py.Group, name: str, lim: float, passed: np.ndarray, t: np.ndarray,
                cases: list[str]) -> tuple[str, str, int | None, float, float | None]:
    """A mode requirement's worst case: the largest peak where it is gain-stabilised, the
    smallest phase margin where it is phase-stabilised (the verdict's loop); the worst
    missed case first.  (worst text, where, slice, score, value)"""
    modes = _strings(g["mode_names"]) if "mode_names" in g else []
    m = name[5:]
    if m not in modes:
        return "", "", None, -np.inf, None
    j = modes.index(m)
    base = "discrete/" if "discrete/mode_peak_gain" in g else ""
    peak = np.asarray(g[f"{base}mode_peak_gain"][()], dtype=float)[:, :, j]
    pmd = f"{base}mode_phase_margin" if f"{base}mode_phase_margin" in g else "mode_phase_margin"
    pm = (np.asarray(g[pmd][()], dtype=float)[:, :, j] if pmd in g
          else np.full_like(peak, np.nan))
    with np.errstate(invalid="ignore"):
        gain_st = np.isfinite(peak) & (peak <= lim)
        phase_st = np.isfinite(peak) & (peak > lim) & (peak > 0) & np.isfinite(pm)
    parts, k, value = [], None, None
    if gain_st.any():
        kk, c = np.unravel_index(np.argmax(np.where(gain_st, peak, -np.inf)), peak.shape)
        parts.append(f"gain-stabilised in {int(gain_st.sum())}: peak up to {peak[kk, c]:.4g} dB")
        k, value = int(kk), float(peak[kk, c])
    if phase_st.any():
        kk, c = np.unravel_index(np.argmin(np.where(phase_st, pm, np.inf)), pm.shape)
        parts.append(f"phase-stabilised in {int(phase_st.sum())} (peak up to "
                     f"{np.max(peak[phase_st]):+.3g} dB, judged by its phase margin): "
                     f"smallest {pm[kk, c]:.3g} deg")
    where = ""
    bad = np.argwhere(~passed)
    if len(bad):
        kk, c = max(bad, key=lambda b: np.nan_to_num(peak[b[0], b[1]], nan=-np.inf))
        k, value = int(kk), float(peak[kk, c])
        parts.append(f"missed in {len(bad)} of {passed.size}: worst peak {peak[kk, c]:.4g} dB"
                     + (f", phase margin {pm[kk, c]:.3g} deg" if np.isfinite(pm[kk, c]) else ""))
        where = f"t = {t[kk]:g} s, case '{cases[c]}'"
    elif k is not None:
        best = int(np.argmax(np.where(gain_st[k], peak[k], -np.inf)))
        where = f"t = {t[k]:g} s, case '{cases[best]}'"
    return "; ".join(parts) or "absent at every slice", where, k, float(len(bad)), value


def _margin_arrays(g: h5py.Group) -> dict[str, tuple[np.ndarray, str]]:
    return {n: (np.asarray(g[n][()], dtype=float), _units(g[n])) for n in MARGIN_NAMES
            if n in g}


def _margins_plot(g: h5py.Group, title: str) -> str:
    return _png(margins_figure(group_getter(g), title))


def _judged_arrays(g: h5py.Group, sampled: bool) -> dict[str, tuple[np.ndarray, str]]:
    """The margins each requirement judges, of the sampled loop (``sampled``) or of the
    continuous one: the rigid-body margins of the loop with its bending modes removed where
    that loop exists."""
    get = group_getter(g)
    out = {}
    for n in MARGIN_NAMES:
        samp, cont = judged_name(get, n)
        ds = samp if sampled else cont
        if ds is not None and (sampled or not ds.startswith("discrete/")):
            out[n] = (np.asarray(g[ds][()], dtype=float), _units(g[ds]))
    return out


def _per_slice_table(g: h5py.Group, t: np.ndarray, caption: str, sampled: bool,
                     passed: str | None) -> Table:
    """Per slice the smallest judged margin over the cases and whether every requirement is
    met there (``passed``: the pass matrix of the loop, ``pass`` or ``pass_continuous``)."""
    ms = _judged_arrays(g, sampled)
    ps = np.asarray(g[passed][()], dtype=bool) if passed is not None and passed in g else None
    rows, cls = [], []
    for k in range(len(t)):
        row = [_num(t[k], "g")]
        for v, _ in ms.values():
            row.append(_num(np.nanmin(v[k]) if np.isfinite(v[k]).any() else np.nan))
        ok = None if ps is None else bool(ps[k].all())
        row.append("n/a" if ok is None else ("pass" if ok else "fail"))
        rows.append(row)
        cls.append("" if ok is None else ("pass" if ok else "fail"))
    return Table(caption, ["t [s]"] + [f"{n.replace('_', ' ')} [{u}]"
                                       for n, (_, u) in ms.items()] + ["all met"], rows, cls)


def _loop_figures(g: h5py.Group, k: int, t: np.ndarray) -> list[Figure]:
    """Nichols and Bode of the nominal and dispersed loops at slice ``k`` (the figures of
    ``lvdyn margins``)."""
    if "frequency_response" not in g or not len(g["frequency_response"]):
        return []
    keys = [s for s in g["frequency_response"] if s.isdigit()]
    kk = str(k) if str(k) in keys else min(keys, key=lambda s: abs(int(s) - k))
    get = group_getter(g)
    tk = _num(t[int(kk)], "g") if int(kk) < len(t) else "n/a"
    return [Figure(f"Nichols chart at the worst slice (t = {tk} s), phase modulo 360, with "
                   "the requirements' exclusion bands", _png(nichols_figure(get, int(kk)))),
            Figure(f"Bode at the worst slice (t = {tk} s)", _png(bode_figure(get, int(kk))))]


def read_margins(f: h5py.File, sec: Section) -> None:
    g = f["/margins"]
    t = np.asarray(g["time"][()])
    cases = _strings(g["case_names"])
    vs, table, k = margins_verdicts(g, "margins", sec.config)
    sec.verdicts += vs
    if table is not None:
        sec.tables.append(table)
    if "discrete" in g:
        sec.tables.append(_per_slice_table(
            g, t, "Sampled loop (the verdict): smallest judged margin over the cases per "
            "slice, rigid-body margins of the loop with its bending modes removed", True,
            "pass"))
        sec.tables.append(_per_slice_table(
            g, t, "Continuous loop (reported beside the verdict): smallest margin per slice",
            False, "pass_continuous"))
    else:
        sec.tables.append(_per_slice_table(g, t, "Smallest judged margin over the cases, "
                                           "per slice", False, "pass"))
    if "mode_peak_gain" in g:
        mp = np.asarray(g["mode_peak_gain"][()], dtype=float)
        names = _strings(g["mode_names"]) if "mode_names" in g else \
            [f"mode {i + 1}" for i in range(mp.shape[2])]
        rows = []
        for i, n in enumerate(names):
            v = mp[:, :, i]
            if np.isfinite(v).any():
                kk, c = np.unravel_index(np.nanargmax(v), v.shape)
                rows.append([n, _num(v[kk, c]), f"t = {t[kk]:g} s, case '{cases[c]}'"])
            else:
                rows.append([n, "n/a", ""])
        sec.tables.append(Table("Bending-mode peak open-loop gain (largest)",
                                ["mode", f"peak gain [{_units(g['mode_peak_gain'])}]",
                                 "where"], rows))
    if "stable" in g:
        st = np.asarray(g["stable"][()], dtype=bool)
        if not st.all():
            bad = np.argwhere(~st)
            sec.notes.append(f"closed loop unstable at {len(bad)} of {st.size} points, first "
                             f"at t = {t[bad[0][0]]:g} s, case '{cases[bad[0][1]]}'")
    sec.key_numbers = {n: {"min": float(np.nanmin(v)) if np.isfinite(v).any() else None,
                           "units": u} for n, (v, u) in _margin_arrays(g).items()}
    sec.key_numbers["cases"] = cases
    sec.key_numbers["time_s"] = t
    sec.figures.append(Figure("Margins against flight time, per case",
                              _margins_plot(g, "Stability margins")))
    if "mode_names" in g and "mode_peak_gain" in g and len(_strings(g["mode_names"])):
        sec.figures.append(Figure("Mode peak gains against flight time",
                                  _png(mode_peaks_figure(group_getter(g)))))
    sec.figures += _loop_figures(g, k if k is not None else 0, t)


# ----------------------------------------------------------------------------- filter-opt
def _zpk_response(z: np.ndarray, p: np.ndarray, gain: float | None, w: np.ndarray):
    s = 1j * w
    h = np.ones_like(s)
    for zi in z:
        h = h * (s - zi)
    for pi in p:
        h = h / (s - pi)
    if gain is None:                        # unit gain at DC (or at the lowest frequency)
        h0 = np.prod(-z) / np.prod(-p) if len(p) and np.all(p != 0) and np.all(z != 0) \
            else h[0]
        h = h / h0
    else:
        h = h * gain
    return 20 * np.log10(np.maximum(np.abs(h), 1e-300)), np.degrees(np.unwrap(np.angle(h)))


def read_filter_opt(f: h5py.File, sec: Section) -> None:
    g = f["/filter-opt"]
    if "margins_after" in g:
        vs, table, _ = margins_verdicts(g["margins_after"], "filter-opt", sec.config,
                                        "after optimisation: ")
        sec.verdicts += vs
        if table is not None:
            sec.tables.append(table)
    if "margins_before" in g and "margins_after" in g:
        b, a = _margin_arrays(g["margins_before"]), _margin_arrays(g["margins_after"])
        rows = []
        for n in MARGIN_NAMES:
            if n in b and n in a:
                mb = np.nanmin(b[n][0]) if np.isfinite(b[n][0]).any() else np.nan
                ma = np.nanmin(a[n][0]) if np.isfinite(a[n][0]).any() else np.nan
                rows.append([n.replace("_", " "), b[n][1], _num(mb), _num(ma),
                             _num(ma - mb, "+.4g")])
        sec.tables.append(Table("Smallest margin over flight time and cases, before and "
                                "after optimisation",
                                ["margin", "units", "before", "after", "change"], rows))
        sec.key_numbers = {n: {"before": r[2], "after": r[3]} for n, *r in
                           ((row[0], *row[1:]) for row in rows)}
    if "sections/natural_frequency" in g:
        sec.tables.append(filter_sections_table(g["sections"]))
    if "gains/time_s" in g:
        gg = g["gains"]
        cols = [k for k in ("attitude", "rate", "integral") if k in gg]
        rows = [[_num(t, "g")] + [f"{_num(gg[f'{k}_before'][i])} -> {_num(gg[k][i])}"
                                  for k in cols]
                for i, t in enumerate(np.atleast_1d(gg["time_s"][()]))]
        sec.tables.append(Table("Designed gain schedule (before -> after)",
                                ["t [s]"] + [f"{k} [{_units(gg[k])}]" for k in cols], rows))
    filt = [n for n in ("attitude", "rate") if f"{n}/zeros" in g and f"{n}/poles" in g]
    if filt:
        roots = np.concatenate([np.atleast_1d(g[f"{n}/{r}"][()]) for n in filt
                                for r in ("zeros", "poles")])
        mag = np.abs(roots[np.abs(roots) > 0])
        lo, hi = (mag.min() / 10, mag.max() * 10) if len(mag) else (0.1, 1e3)
        w = np.logspace(np.log10(lo), np.log10(hi), 600)
        fig, (a1, a2) = new_figure(2, 1, 9.0, 6.0, sharex=True)
        for n in filt:
            z = np.atleast_1d(np.asarray(g[f"{n}/zeros"][()], dtype=complex))
            p = np.atleast_1d(np.asarray(g[f"{n}/poles"][()], dtype=complex))
            k = float(g[f"{n}/gain"][()]) if f"{n}/gain" in g else None
            gd, ph = _zpk_response(z, p, k, w)
            a1.semilogx(w, gd, label=f"{n} filter")
            a2.semilogx(w, ph)
        a1.set_ylabel("gain [dB]")
        a1.legend(fontsize=8)
        a2.set_ylabel("phase [deg]")
        a2.set_xlabel("frequency [rad/s]")
        for ax in (a1, a2):
            ax.grid(alpha=0.3, which="both")
        sec.figures.append(Figure("Optimised filters (from their zeros and poles; unit DC "
                                  "gain unless a gain is stored)", _png(fig)))
    if "margins_after" in g:
        sec.figures.append(Figure("Margins after optimisation against flight time",
                                  _margins_plot(g["margins_after"], "After optimisation")))
    if "pareto/rigid_excess" in g and "pareto/mode_excess" in g:
        pg = g["pareto"]
        xs, ys = (np.atleast_1d(np.asarray(pg[k][()], dtype=float))
                  for k in ("rigid_excess", "mode_excess"))
        fig, ax = new_figure(1, 1, 7.0, 5.0)
        o = np.argsort(xs)
        ax.plot(xs[o], ys[o], "o-", ms=4, label="weighted-sum sweep")
        if "weight" in pg:
            for w, x, y in zip(np.atleast_1d(pg["weight"][()]), xs, ys, strict=True):
                ax.annotate(f"w={w:.2f}", (x, y), fontsize=7)
        ax.axvline(0, color="k", lw=0.6)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel("worst rigid-body requirement excess [1] (< 0 met)")
        ax.set_ylabel("worst mode requirement excess [1] (< 0 met)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        sec.figures.append(Figure("Pareto front of the weighted-sum sweep: rigid-body against "
                                  "mode requirements",
                                  _png(fig)))
    elif "pareto" in g:                   # another layout: its first two 1-D series
        pg = g["pareto"]
        one = [(n, np.asarray(pg[n][()], dtype=float)) for n in pg
               if isinstance(pg[n], h5py.Dataset) and pg[n].dtype.kind in "fiu"
               and pg[n].ndim == 1]
        if len(one) >= 2 and len(one[0][1]) == len(one[1][1]):
            fig, ax = new_figure(1, 1, 7.0, 5.0)
            o = np.argsort(one[0][1])
            ax.plot(one[0][1][o], one[1][1][o], "o-", ms=4)
            ax.set_xlabel(f"{one[0][0]} [{_units(pg[one[0][0]])}]")
            ax.set_ylabel(f"{one[1][0]} [{_units(pg[one[1][0]])}]")
            ax.grid(alpha=0.3)
            sec.figures.append(Figure("Pareto front", _png(fig)))
    if "pareto_front/f" in g:
        fg = g["pareto_front"]
        fr = np.asarray(fg["f"][()], dtype=float)
        names = _strings(fg["objective_names"])
        sec.figures.append(Figure(
            f"Pareto front (pymoo NSGA-II): {len(fr)} non-dominated designs of "
            + " vs ".join(names), _png(pareto_front_figure(
                fr, names, _strings(fg["objective_units"])))))
    if "history/candidates/objective" in g:
        hc = g["history/candidates"]
        ok = np.atleast_1d(np.asarray(hc["feasible"][()], dtype=bool))
        obj = np.atleast_1d(np.asarray(hc["objective"][()], dtype=float))
        sec.figures.append(Figure(
            "Design history: every candidate's objective, feasible (every requirement and "
            "C2 on every design case) or not", _png(history_figure(
                np.atleast_1d(hc["evaluation"][()]), obj, ok, _strings(hc["stage"])))))
        first = int(np.argmax(ok)) + 1 if ok.any() else 0
        sec.notes.append(f"{len(obj)} candidates, {int(ok.sum())} feasible; first feasible: "
                         + (f"evaluation {first}" if first else "none"))
    elif "history/objective" in g:
        h = np.atleast_1d(np.asarray(g["history/objective"][()], dtype=float))
        fig, ax = new_figure(1, 1, 7.0, 3.5)
        ax.plot(np.arange(len(h)), h, "k.-")
        ax.set_xlabel("iteration")
        ax.set_ylabel("objective")
        ax.grid(alpha=0.3)
        sec.figures.append(Figure("Optimisation history", _png(fig)))
        sec.notes.append(f"objective {h[0]:.4g} -> {h[-1]:.4g} in {len(h)} iterations")


def filter_sections_table(sg: h5py.Group) -> Table:
    """The designed filters per Eq. 20 section, with the mode each serves."""
    ch, kind, serves = (_strings(sg[k]) for k in ("channel", "kind", "serves"))
    a = {k: np.atleast_1d(np.asarray(sg[k][()], dtype=float)) for k in (
        "natural_frequency", "zeta_n", "damping_frequency", "zeta_d", "acting_frequency",
        "mode_frequency", "mode_time", "gain_at_mode")}
    idx = np.atleast_1d(sg["index"][()])
    rows = []
    for i in range(len(ch)):
        srv = "none (unit section)" if serves[i] == "none" else (
            f"{serves[i]} ({_num(a['mode_frequency'][i], '.3g')} rad/s at "
            f"{_num(a['mode_time'][i], 'g')} s; {_num(a['gain_at_mode'][i], '+.1f')} dB)")
        rows.append([f"F_{ch[i]}", str(int(idx[i])), _num(a["natural_frequency"][i]),
                     _num(a["zeta_n"][i], ".3g"), _num(a["damping_frequency"][i]),
                     _num(a["zeta_d"][i], ".3g"), kind[i], _num(a["acting_frequency"][i]),
                     srv])
    return Table("Designed filters per Eq. 20 section: (w_d/w_n)^2 (s^2 + 2 zeta_n w_n s + "
                 "w_n^2) / (s^2 + 2 zeta_d w_d s + w_d^2); the mode each serves is the nominal "
                 "mode nearest to where it acts, at a design slice",
                 ["filter", "section", "w_n [rad/s]", "zeta_n", "w_d [rad/s]", "zeta_d",
                  "kind", "acts at [rad/s]", "serves (gain there)"], rows)


READERS: dict[str, Callable[[h5py.File, Section], None]] = {
    "modes": read_modes,
    "trajectory": read_trajectory,
    "hopf-locus": read_hopf,
    "sdre-fos-sim": read_sdre,
    "margins": read_margins,
    "filter-opt": read_filter_opt,
}
