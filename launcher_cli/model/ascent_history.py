"""What a flown ascent gives: its time history (``/trajectory``) and the frozen-time flight
conditions the linear analyses use (``margins``, ``modes``, ``sdre-fos-sim``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config import LoadedConfig
from launcher_cli.model.flight_model import (
    Mission,
    TrajectoryResult,
    compiled_model,
)
from launcher_cli.model.mass_tables import (
    props_from_tables,
)
from launcher_cli.model.vehicle import grid_fins, lateral_jets
from launcher_cli.physics.flight.compiled import CompiledFlight
from launcher_cli.physics.flight.guidance import (
    CoastLaw,
)
from launcher_cli.physics.flight.reference import FlightModel, derived
from launcher_cli.physics.propulsion import G0

__all__ = ["TrajectoryHistory", "HISTORY_UNITS", "history", "flight_conditions"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
Model = FlightModel | CompiledFlight


@dataclass(frozen=True)
class TrajectoryHistory:
    """The sampled time history, one field per ``/trajectory/<name>`` dataset (units and
    meaning in :data:`HISTORY_UNITS`).

    Time stamps are strictly increasing: each segment is sampled at ``output_interval_s`` or
    finer, and where a segment starts at the time the previous one ends (a scheduled event,
    apogee, ignition) one sample is kept, the later segment's (the state is continuous; the
    mass, thrust and control there are those after the event, as the per-phase tables hold
    [a, b)).  ``numpy.gradient`` on any history is therefore well defined.

    Each field is an ndarray over the samples (shape (n,), or (n, 3) for
    ``position_eci``, ``velocity_eci`` and ``omega_body``, (n, 4) for ``quaternion``), in
    the unit :data:`HISTORY_UNITS` gives for its name: ``time`` [s]; ``position_eci`` [m];
    ``velocity_eci``, ``inertial_speed``, ``relative_speed`` [m/s]; ``quaternion``
    [1]; ``omega_body`` [rad/s]; ``altitude`` [m]; ``latitude``, ``longitude``,
    ``flight_path_angle``, ``alpha``, ``beta``, ``fin_pitch``, ``fin_yaw``,
    ``pitch_angle`` [rad]; ``mach``, ``axial_load_factor`` [1]; ``dynamic_pressure``
    [Pa]; ``mass`` [kg]; ``cg`` (station) [m]; ``roll_inertia``, ``pitch_inertia``
    [kg m^2]; ``thrust`` [N].
    """

    time: F
    position_eci: F
    velocity_eci: F
    quaternion: F
    omega_body: F
    altitude: F
    latitude: F
    longitude: F
    inertial_speed: F
    relative_speed: F
    flight_path_angle: F
    alpha: F
    beta: F
    mach: F
    dynamic_pressure: F
    axial_load_factor: F
    mass: F
    cg: F
    roll_inertia: F
    pitch_inertia: F
    thrust: F
    fin_pitch: F
    fin_yaw: F
    pitch_angle: F
HISTORY_UNITS = {
    "time": ("s", "flight time"),
    "position_eci": ("m", "position, ECI (aligned with ECEF at lift-off)"),
    "velocity_eci": ("m s-1", "inertial velocity, ECI"),
    "quaternion": ("1", "attitude, body to ECI, scalar first"),
    "omega_body": ("rad s-1", "body rates"),
    "altitude": ("m", "geodetic altitude"), "latitude": ("rad", "geodetic latitude"),
    "longitude": ("rad", "longitude"), "inertial_speed": ("m s-1", "inertial speed"),
    "relative_speed": ("m s-1", "Earth-relative (air) speed"),
    "flight_path_angle": ("rad", "Earth-relative flight-path angle"),
    "alpha": ("rad", "angle of attack"), "beta": ("rad", "sideslip angle"),
    "mach": ("1", "Mach number"), "dynamic_pressure": ("Pa", "dynamic pressure"),
    "axial_load_factor": ("1", "thrust acceleration / g0"), "mass": ("kg", "mass"),
    "cg": ("m", "CG station from the nose"), "roll_inertia": ("kg m2", "roll inertia"),
    "pitch_inertia": ("kg m2", "pitch inertia"), "thrust": ("N", "thrust"),
    "fin_pitch": ("rad", "grid-fin pitch deflection"),
    "fin_yaw": ("rad", "grid-fin yaw deflection"),
    "pitch_angle": ("rad", "body axis above the local (geocentric) horizontal")}


def _samples(res: TrajectoryResult, dt: float) -> tuple[F, F, list[tuple[Model, slice]]]:
    """Time samples of every segment (one per time stamp, see :class:`TrajectoryHistory`)
    with the model each was flown with."""
    ts: list[F] = []
    ys: list[F] = []
    models: list[tuple[Model, slice]] = []
    n_done = 0
    for s in res.segments:
        n = max(2, int(np.ceil((s.t[-1] - s.t[0]) / dt)) + 1)
        tt = np.linspace(s.t[0], s.t[-1], n)
        yy = np.asarray(s.sol(tt)).T  # type: ignore[operator]
        yy[:, 6:10] /= np.linalg.norm(yy[:, 6:10], axis=1)[:, None]
        if ts and ts[-1][-1] >= tt[0]:          # the event time: keep the later sample
            ts[-1], ys[-1] = ts[-1][:-1], ys[-1][:-1]
            n_done -= 1
            pm, sl = models[-1]
            models[-1] = (pm, slice(sl.start, sl.stop - 1))
        ts.append(tt)
        ys.append(yy)
        assert s.model is not None
        models.append((s.model, slice(n_done, n_done + n)))
        n_done += n
    return np.concatenate(ts), np.concatenate(ys), models


def _reference_outputs(fm: FlightModel, ts: F, ys: F) -> dict[str, F]:
    """:meth:`CompiledFlight.outputs` of a reference model (through ``derived``)."""
    cols: dict[str, list[float]] = {}
    for t, y in zip(ts, ys, strict=True):
        d = derived(float(t), y, fm)
        m, xcg, ix, it = fm.mass_props(float(t))
        c = np.asarray(d["c_bi"])
        vr = np.asarray(d["v_rel"])
        row = {"alt": d["alt"], "lat": d["lat"], "lon": d["lon"], "speed": d["speed"],
               "qbar": d["qbar"], "mach": d["mach"], "alpha": d["alpha"], "beta": d["beta"],
               "thrust": d["thrust"], "m": m, "xcg": xcg, "ix": ix, "it": it,
               "v_rel_x": vr[0], "v_rel_y": vr[1], "v_rel_z": vr[2], "x_body_x": c[0, 0],
               "x_body_y": c[1, 0], "x_body_z": c[2, 0], "rho": d["rho"], "p": d["p"]}
        for k, val in row.items():
            cols.setdefault(k, []).append(float(val))
    return {k: np.asarray(val) for k, val in cols.items()}


def _outputs(fm: Model, ts: F, ys: F) -> dict[str, F]:
    if isinstance(fm, CompiledFlight):
        return fm.outputs(ts, ys)
    return _reference_outputs(fm, ts, ys)


def history(res: TrajectoryResult, dt: float) -> TrajectoryHistory:
    """The time history sampled at ``dt`` or finer (:class:`TrajectoryHistory`).

    Parameters
    ----------
    res : TrajectoryResult
        The flown ascent (:func:`launcher_cli.model.ascent.fly`).
    dt : float
        Largest sample interval [s]; each segment is sampled evenly at ``dt`` or finer, its
        ends included.

    Returns
    -------
    TrajectoryHistory
        One array per ``/trajectory`` dataset, units in :data:`HISTORY_UNITS`.
    """
    ts, ys, models = _samples(res, dt)
    parts = [_outputs(fm, ts[sl], ys[sl]) for fm, sl in models]
    o = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    r, vv = ys[:, 0:3], ys[:, 3:6]
    rn = np.linalg.norm(r, axis=1)
    v_rel = np.column_stack([o["v_rel_x"], o["v_rel_y"], o["v_rel_z"]])
    x_body = np.column_stack([o["x_body_x"], o["x_body_y"], o["x_body_z"]])
    fpa = np.arcsin(np.clip(np.einsum("ij,ij->i", r, v_rel) / (rn * np.maximum(o["speed"],
                                                                              1e-9)), -1, 1))
    pitch = np.arcsin(np.clip(np.einsum("ij,ij->i", x_body, r) / rn, -1.0, 1.0))
    return TrajectoryHistory(
        time=ts, position_eci=ys[:, 0:3], velocity_eci=ys[:, 3:6], quaternion=ys[:, 6:10],
        omega_body=ys[:, 10:13], altitude=o["alt"], latitude=o["lat"], longitude=o["lon"],
        inertial_speed=np.linalg.norm(vv, axis=1), relative_speed=o["speed"],
        flight_path_angle=fpa, alpha=o["alpha"], beta=o["beta"], mach=o["mach"],
        dynamic_pressure=o["qbar"], axial_load_factor=o["thrust"] / o["m"] / G0,
        mass=o["m"], cg=o["xcg"], roll_inertia=o["ix"], pitch_inertia=o["it"],
        thrust=o["thrust"], fin_pitch=ys[:, 13], fin_yaw=ys[:, 14], pitch_angle=pitch)


def _ascent_outputs(ms: Mission, ts: F, ys: F) -> dict[str, F]:
    """Derived quantities of the solid-stage ascent model (no command needed)."""
    fm = compiled_model(ms, CoastLaw(), ms.tables, ms.thrust_table)
    return fm.outputs(np.atleast_1d(np.asarray(ts, float)), np.atleast_2d(ys))


def flight_conditions(loaded: LoadedConfig, res: TrajectoryResult,
                      times: list[float] | None = None) -> dict[str, F]:
    """Frozen-time quantities for the pitch-plane linear model at the requested times
    (default: every flight_condition_interval_s to stage-1 burn-out and at max qbar).

    Parameters
    ----------
    loaded : LoadedConfig
        The config (``analyses.trajectory.flight_condition_times_s`` and
        ``flight_condition_interval_s`` [s]).
    res : TrajectoryResult
        The flown ascent.
    times : list of float, optional
        Flight times [s], each clipped to [0, min(end of the flight, last solid burn-out)];
        None: ``flight_condition_times_s`` when given, else every
        ``flight_condition_interval_s`` from 0 to stage-1 burn-out and the time of maximum
        dynamic pressure (on 0.5 s samples).

    Returns
    -------
    dict of str to ndarray
        One value per time: ``time`` [s], ``velocity`` (air-relative speed) [m/s],
        ``dynamic_pressure`` [Pa], ``mach`` [1], ``mass`` [kg], ``cg`` (station) [m],
        ``pitch_inertia`` [kg m^2], ``thrust`` [N], ``mu_alpha`` (aerodynamic moment per
        angle of attack over pitch inertia, ``qbar S C_N_alpha (x_cg - x_cp) / I``)
        [1/s^2], ``mu_c_fins`` (fin pitch moment per rad of deflection over inertia)
        [1/s^2], ``mu_c_jets`` (the jets' pitch moment over inertia) [rad/s^2],
        ``altitude`` [m], and ``propellant/<tank>`` (each upper-module tank's liquid mass as
        loaded) [kg].
    """
    cfg = loaded.config
    ms = res.mission
    v = ms.vehicle
    st = cfg.analyses.trajectory
    ts_s, ys, _ = _samples(res, 0.5)
    q_all = np.where(ts_s <= ms.t_last, _ascent_outputs(ms, ts_s, ys)["qbar"], 0.0)
    t_maxq = float(ts_s[int(np.argmax(q_all))])
    if times is None and st.flight_condition_times_s is not None:
        times = list(st.flight_condition_times_s)
    if times is None:
        times = list(np.arange(0.0, ms.t_bo1, st.flight_condition_interval_s))
        times = sorted(set(times) | {t_maxq})
    fins, jets = grid_fins(v), lateral_jets(v)
    keys = ["time", "velocity", "dynamic_pressure", "mach", "mass", "cg", "pitch_inertia",
            "thrust", "mu_alpha", "mu_c_fins", "mu_c_jets", "altitude"]
    out: dict[str, list[float]] = {k: [] for k in keys}
    tanks = v.upper_module.tanks if v.upper_module else []
    prop: dict[str, list[float]] = {tk.name: [] for tk in tanks}
    tt = np.array([float(np.clip(t, 0.0, min(res.t_end, ms.t_last))) for t in times])
    d = _ascent_outputs(ms, tt, np.array([res.state_at(t) for t in tt]).reshape(len(tt), -1))
    s_ref = v.aerodynamics.reference_area_m2 if v.aerodynamics else 0.0
    for k, t in enumerate(tt):
        m, xcg, _, it = props_from_tables(ms.tables, float(t))
        qbar, mach = float(d["qbar"][k]), float(d["mach"][k])
        c_a, c_na, xcp = ms.aero(mach) if ms.aero else (0.0, 0.0, 0.0)  # type: ignore
        out["time"].append(float(t))
        out["velocity"].append(float(d["speed"][k]))
        out["dynamic_pressure"].append(qbar)
        out["mach"].append(mach)
        out["mass"].append(m)
        out["cg"].append(xcg)
        out["pitch_inertia"].append(it)
        out["thrust"].append(float(d["thrust"][k]))
        out["mu_alpha"].append(qbar * s_ref * c_na * (xcg - xcp) / it)
        out["mu_c_fins"].append(fins.pitch_moment_per_rad(qbar, xcg) / it if fins else 0.0)
        out["mu_c_jets"].append(abs(jets.pitch_moment(xcg)) / it if jets else 0.0)
        out["altitude"].append(float(d["alt"][k]))
        for tk in tanks:
            prop[tk.name].append(tk.density_kg_m3 * np.pi * tk.radius_m**2 * tk.height_m *
                                 tk.fill_fraction)
    res_out = {k: np.asarray(vv) for k, vv in out.items()}
    for name, vv in prop.items():
        res_out[f"propellant/{name}"] = np.asarray(vv)
    return res_out
