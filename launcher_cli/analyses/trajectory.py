"""``lvdyn trajectory``: 6-DOF ascent of the launcher and the flight conditions of the others.

The ascent itself (the mission, the phases, the integrators) is :mod:`launcher_cli.model.
ascent`, with its flight model in :mod:`launcher_cli.model.flight_model` and its history and
flight conditions in :mod:`launcher_cli.model.ascent_history`; :func:`run` flies it and builds
the results-file content.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields, replace

import numpy as np

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.config import LoadedConfig
from launcher_cli.model.ascent import fly
from launcher_cli.model.ascent_history import (
    HISTORY_UNITS,
    TrajectoryHistory,
    flight_conditions,
    history,
)
from launcher_cli.model.flexible import (
    AT_LIMIT,
    FlexRun,
    Loads,
    SampledSolution,
    conditions_along,
    fin_verdicts,
    loads,
)
from launcher_cli.model.flight_model import Segment, TrajectoryResult, build_mission
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.mass import check_times
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.flight.compiled import I_JET_ROLL
from launcher_cli.physics.flight.flexible import N_RIGID
from launcher_cli.physics.flight.guidance import target_plane_normal
from launcher_cli.physics.pitch_loop import discrete_loop

__all__ = ["TrajectoryResult", "TrajectoryHistory", "Segment", "fly", "flight_conditions",
           "history", "run", "build_mission", "target_plane_normal", "predicted_response"]

Progress = Callable[[int, int, str], None]


_FC_UNITS = {"time": ("s", "flight time"), "velocity": ("m s-1", "air-relative speed"),
             "dynamic_pressure": ("Pa", "dynamic pressure"), "mach": ("1", "Mach number"),
             "mass": ("kg", "mass"), "cg": ("m", "CG station from the nose"),
             "pitch_inertia": ("kg m2", "pitch inertia about the CG"),
             "thrust": ("N", "thrust"),
             "mu_alpha": ("s-2", "aerodynamic moment coefficient qbar S C_Na l_alpha / I"),
             "mu_c_fins": ("s-2", "grid-fin moment per rad of deflection / I"),
             "mu_c_jets": ("s-2", "lateral-jet moment at full thrust / I"),
             "altitude": ("m", "geodetic altitude")}


def check(loaded: LoadedConfig) -> None:
    """Before flying: the flight-condition times inside the solid ascent
    (:func:`launcher_cli.model.conditions.check_times`)."""
    check_times(loaded, loaded.config.analyses.trajectory.flight_condition_times_s,
                "analyses", "trajectory", "flight_condition_times_s")


def run(loaded: LoadedConfig, progress: Progress | None = None) -> AnalysisResult:
    check(loaded)
    res = fly(loaded, progress)
    st = loaded.config.analyses.trajectory
    h = history(res, st.output_interval_s)
    out = AnalysisResult("trajectory", payload=(res, h))
    for f in fields(h):
        u, ln = HISTORY_UNITS[f.name]
        out.add(f"/trajectory/{f.name}", getattr(h, f.name), u, ln)
    out.add("/trajectory/events/name", [e[0] for e in res.events], "1", "event")
    out.add("/trajectory/events/time", [e[1] for e in res.events], "s", "event time")
    for k, vv in res.orbit.items():
        unit = "m" if k.endswith("_m") else ("rad" if k.endswith("_rad") else "1")
        out.add(f"/trajectory/orbit/{k}", vv, unit, k.replace("_", " "))
    for k, vv in res.target.items():
        unit = "m" if k.endswith("_m") else "rad"
        out.add(f"/trajectory/orbit/target_{k}", vv, unit, "target " + k.replace("_", " "))
    fc = flight_conditions(loaded, res)
    for k, column in fc.items():
        u, ln = _FC_UNITS.get(k, ("kg", f"propellant left in {k.split('/')[-1]}"))
        out.add(f"/trajectory/flight_conditions/{k}", column, u, ln)
    out.attributes["/trajectory"] = {"pitch_rate_deg_s": res.pitch_rate_deg_s,
                                     "rhs_evaluations": res.rhs_evaluations,
                                     "notes": "; ".join(res.notes)}
    if res.flex is not None:
        out.summary += _flexible(loaded, res, out)
    o, tg = res.orbit, res.target
    given = loaded.config.mission.guidance.upper_pitch_rate_deg_s is not None
    i_q = int(np.argmax(h.dynamic_pressure))
    out.summary += [
        f"pitch programme rate {res.pitch_rate_deg_s:.4f} deg/s "
        f"({'given' if given else 'solved for the apogee'})",
        f"orbit: perigee {o['perigee_altitude_m'] / 1e3:.1f} km (target "
        f"{tg['perigee_altitude_m'] / 1e3:.1f}), apogee {o['apogee_altitude_m'] / 1e3:.1f} km "
        f"(target {tg['apogee_altitude_m'] / 1e3:.1f}), inclination "
        f"{np.degrees(o['inclination_rad']):.2f} deg (target "
        f"{np.degrees(tg['inclination_rad']):.2f})",
        f"max qbar {h.dynamic_pressure[i_q] / 1e3:.1f} kPa at t = {h.time[i_q]:.1f} s; "
        f"{res.rhs_evaluations} right-hand-side evaluations"] + res.notes
    return out


FX = "/trajectory/flex"


def _worst(x: np.ndarray) -> float:
    return float(x[int(np.argmax(np.abs(x)))])


def _curve_grid(omega: np.ndarray, rate_hz: float) -> np.ndarray:
    """200 log-spaced frequencies [rad/s] from a third of the lowest excitation frequency to
    ten times the highest, below the computer's Nyquist frequency."""
    top = min(10 * float(np.max(omega)), 0.999 * np.pi * rate_hz)
    return np.geomspace(float(np.min(omega)) / 3, top, 200)


def predicted_response(loaded: LoadedConfig, run: FlexRun, t: float,
                       omega: np.ndarray) -> np.ndarray:
    """margins' sampled loop at a flight time of the flown flexible stage 1.

    The flight point is :func:`launcher_cli.model.flight_point.flight_points` of the
    conditions flown at ``t`` (speed, dynamic pressure, Mach, thrust of the flexible run's
    rigid state) with the flexible model's modes, element length and slosh setting, the
    autopilot :func:`launcher_cli.model.vehicle.autopilot_at` and the loop
    :func:`launcher_cli.physics.pitch_loop.discrete_loop` with margins' ``drift``: the
    vehicle model and the loop of ``lvdyn margins`` at that time, nothing re-derived.

    Parameters
    ----------
    loaded : LoadedConfig
        The config the run was flown with.
    run : FlexRun
        The flown flexible stage 1.
    t : float
        Flight time [s].
    omega : numpy.ndarray
        Frequencies [rad/s].

    Returns
    -------
    numpy.ndarray
        L(j omega) [1], complex, negative feedback, broken at the pitch actuator command.
    """
    cfg = loaded.config
    st = cfg.analyses.trajectory.flexible
    sol = SampledSolution(run.time, run.y[:, :N_RIGID])
    c = conditions_along(run.model.rigid, sol, np.array([float(t)]))
    fp = flight_points(cfg, c, st.n_modes, st.element_length_m, st.slosh, loaded.where)[0]
    ap = autopilot_at(cfg, fp, loaded.where)
    loop = discrete_loop(fp, ap, cfg.analyses.margins.drift, st.prewarp)
    return np.asarray(loop.response(np.asarray(omega, float)), dtype=complex)


def _flexible(loaded: LoadedConfig, res: TrajectoryResult, out: AnalysisResult) -> list[str]:
    """The flexible stage 1's states, signals and loads under ``/trajectory/flex``; the
    summary lines of its loads."""
    run: FlexRun = res.flex
    ld: Loads = loads(loaded.config, run)
    run.loads = ld
    lay = run.layout
    nm, npd = lay.n_modes, lay.n_pend
    t = f"{FX}/time"
    pl, md, tk = f"{FX}/plane", f"{FX}/mode", f"{FX}/tank"
    ss, ls = f"{FX}/sensor_station", f"{FX}/load_station"
    out.add(t, run.time, "s", "flight-computer sample time", dims=(t,))
    out.add(pl, np.array([0, 1]), "1", "lateral plane (0: pitch, body z; 1: yaw, body y)",
            dims=(pl,))
    out.add(md, np.arange(1, nm + 1), "1", "bending mode number", dims=(md,))
    out.add(tk, np.arange(1, npd + 1), "1", "tank (slosh pendulum) number", dims=(tk,))
    out.add(ss, ld.sensor_stations, "m", "sensor unit station from the nose", dims=(ss,))
    out.add(ls, ld.load_stations, "m", "bending-moment station from the nose", dims=(ls,))
    y = run.y

    def planes(o: int, n: int) -> np.ndarray:
        return np.stack([y[:, o:o + n], y[:, o + n:o + 2 * n]], axis=1)   # (time, plane, n)

    out.add(f"{FX}/modal_coordinate", planes(lay.eta, nm), "1",
            "bending coordinate of the normalised shape (max |Z| = 1 m per unit)", (t, pl, md))
    out.add(f"{FX}/modal_rate", planes(lay.eta_rate, nm), "s-1", "bending coordinate rate",
            (t, pl, md))
    out.add(f"{FX}/slosh_angle", planes(lay.phi, npd), "rad",
            "slosh pendulum angle from the body axis", (t, pl, tk))
    out.add(f"{FX}/slosh_rate", planes(lay.phi_rate, npd), "rad s-1", "slosh pendulum rate",
            (t, pl, tk))
    out.add(f"{FX}/fin_deflection", y[:, 13:15], "rad", "grid-fin deflection (actuator "
            "position)", (t, pl))
    out.add(f"{FX}/fin_rate", y[:, lay.act_rate:lay.act_rate + 2], "rad s-1",
            "grid-fin deflection rate", (t, pl))
    out.add(f"{FX}/command", run.command, "rad", "fin command computed at the sample",
            (t, pl))
    if run.jet_command is not None:
        out.add(f"{FX}/roll_jet_command", run.jet_command, "N m", "roll jets' moment "
                "command computed at the sample", (t,))
    if run.params.valve_tau > 0:
        out.add(f"{FX}/roll_jet_moment", y[:, lay.valve], "N m", "roll moment the jets' "
                "valve delivers (its first-order lag's output)", (t,))
    out.add(f"{FX}/sensed_attitude", run.sensed[:, 0::2], "rad",
            "attitude error the flight computer read (bending and filters included)", (t, pl))
    out.add(f"{FX}/sensed_rate", run.sensed[:, 1::2], "rad s-1",
            "body rate the flight computer read", (t, pl))
    out.add(f"{FX}/q_alpha", ld.q_alpha, "Pa", "dynamic pressure times the total angle of "
            "attack [Pa rad]", (t,))
    out.add(f"{FX}/bending_deflection", ld.bending_deflection, "m",
            "lateral bending displacement at the sensor stations", (t, ss, pl))
    out.add(f"{FX}/bending_moment", ld.bending_moment, "N m",
            "bending moment EI sum Z'' eta at the load stations", (t, ls, pl))
    p = run.params
    out.attributes[FX] = {"fin_max_deflection_rad": p.fin_max, "fin_max_rate_rad_s": p.fin_rate,
                          "steps_per_sample": run.steps_per_sample,
                          "sample_rate_hz": run.sample_rate_hz}
    lines = [f"flexible stage 1: {nm} modes and {npd} pendulums per plane, "
             f"{run.sample_rate_hz:g} Hz computer, {run.steps_per_sample} RK4 steps a sample"]
    if run.jet_command is not None:
        jr = float(run.model.rigid.params[I_JET_ROLL])
        lines.append(f"peak roll jet command {np.abs(run.jet_command).max():.1f} N m (limit "
                     f"{jr:.1f}); valve lag {1e3 * p.valve_tau:g} ms")
    i = int(np.argmax(ld.q_alpha))
    lines.append(f"peak q-alpha {ld.q_alpha[i] / 1e3:.2f} kPa rad at t = {run.time[i]:.2f} s")
    d = np.abs(y[:, 13:15])
    r = np.abs(y[:, lay.act_rate:lay.act_rate + 2])
    ok = fin_verdicts(run)
    at_rate = np.flatnonzero(r.max(axis=1) >= p.fin_rate * (1 - AT_LIMIT))
    at_stop = np.flatnonzero(d.max(axis=1) >= p.fin_max * (1 - AT_LIMIT))
    lines.append(f"peak fin deflection {np.degrees(d.max()):.2f} deg (limit "
                 f"{np.degrees(p.fin_max):.1f}), rate {np.degrees(r.max()):.1f} deg/s "
                 f"(limit {np.degrees(p.fin_rate):.1f})" + (
                     f"; RATE LIMIT reached {len(at_rate)} samples from t = "
                     f"{run.time[at_rate[0]]:.2f} s" if not ok["rate"] else "") + (
                     f"; DEFLECTION LIMIT reached {len(at_stop)} samples from t = "
                     f"{run.time[at_stop[0]]:.2f} s" if not ok["deflection"] else ""))
    for k, name in enumerate(ld.sensor_names):
        lines.append(f"peak bending deflection at {name} ({ld.sensor_stations[k]:g} m): "
                     f"{1e3 * np.abs(ld.bending_deflection[:, k]).max():.2f} mm")
    fr = run.frequency_response
    if fr is not None:
        w = "/trajectory/frequency_response"
        out.add(f"{w}/time", fr.time, "s", "centre of the excitation window")
        out.add(f"{w}/omega", fr.omega, "rad s-1", "excitation frequency", dims=(f"{w}/omega",))
        out.add(f"{w}/gain_db", fr.gain_db, "dB", "identified broken-loop gain |L| at the "
                "pitch actuator command", dims=(f"{w}/omega",))
        out.add(f"{w}/phase_deg", fr.phase_deg, "deg", "identified broken-loop phase of L "
                "(negative feedback)", dims=(f"{w}/omega",))
        lines.append(f"frequency response at t = {fr.time:g} s: " + ", ".join(
            f"{o:g} rad/s {g:.2f} dB {p:.1f} deg"
            for o, g, p in zip(fr.omega, fr.gain_db, fr.phase_deg, strict=True)))
        pred = predicted_response(loaded, run, fr.time, fr.omega)
        g_p = 20 * np.log10(np.abs(pred))
        ph_p = np.degrees(np.angle(pred))
        out.add(f"{w}/predicted_gain_db", g_p, "dB", "margins' sampled loop |L| at the "
                "window's centre (the flight point of the flown conditions)",
                dims=(f"{w}/omega",))
        out.add(f"{w}/predicted_phase_deg", ph_p, "deg", "margins' sampled loop phase of L "
                "at the window's centre", dims=(f"{w}/omega",))
        wc = _curve_grid(fr.omega, run.sample_rate_hz)
        curve = predicted_response(loaded, run, fr.time, wc)
        run.frequency_response = replace(fr, curve_omega=wc, curve=curve)   # for the plot
        c = f"{w}/predicted_curve"
        out.add(f"{c}/omega", wc, "rad s-1", "frequency grid of the predicted loop",
                dims=(f"{c}/omega",))
        out.add(f"{c}/gain_db", 20 * np.log10(np.abs(curve)), "dB", "margins' sampled loop "
                "|L| at the window's centre", dims=(f"{c}/omega",))
        out.add(f"{c}/phase_deg", np.degrees(np.angle(curve)), "deg", "margins' sampled loop "
                "phase of L at the window's centre", dims=(f"{c}/omega",))
        dg = fr.gain_db - g_p
        dph = np.degrees(np.angle(fr.response / pred))
        lines.append(f"measured minus predicted (margins' loop): gain {_worst(dg):+.2f} dB, "
                     f"phase {_worst(dph):+.1f} deg (largest of {len(dg)} frequencies)")
    for k, x in enumerate(ld.load_stations):
        lines.append(f"peak bending moment at {x:g} m: "
                     f"{np.abs(ld.bending_moment[:, k]).max() / 1e3:.1f} kN m")
    return lines
