"""The vehicle at a flight point: config to the physics layer's effectors, pendulums, modes.

The one place a vehicle config becomes the physical quantities every analysis uses:

- :func:`grid_fins`, :func:`lateral_jets`: the effectors and their actuators
  (:mod:`launcher_cli.physics.effectors` documents forces, arms, signs and the one
  first-order reduction of an actuator);
- :func:`tank_geometry`, :func:`pendulum_override`: the tanks for the SP-106 slosh model;
- :func:`thrust_of`: vacuum thrust and nozzle exit area versus flight time;
- :func:`flight_points`: the frozen vehicle (:class:`~launcher_cli.physics.pitch_loop.FlightPoint`)
  at given flight conditions, with the mass at time t, the slosh pendulums at the current
  fill and the bending modes of ``modes`` at that time;
- :func:`autopilot_at`: the flight computer flying at that time (which law, which gains).

Flight phases: while the grid fins are active (until stage-1 burn-out, as ``trajectory``
flies them) the loop is the fin loop with ``autopilot.gains``; then, while solid stages are
attached, the lateral jets with the PD law ``trajectory`` flies
(``mission.attitude_control``: commanded moment ``I (w_n^2 theta + 2 zeta w_n q)``); after
the last separation, the upper module's jet law ``autopilot.upper_module`` with both tanks'
slosh, as ``hopf``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.vehicle_model import beam_at, stage_times
from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import Config, FlightPointTable, Tank, ThrustTable, Vehicle
from launcher_cli.errors import ConfigError
from launcher_cli.physics.beam import hermite_field
from launcher_cli.physics.effectors import (
    FirstOrderActuator,
    GridFins,
    LateralJets,
    SecondOrderActuator,
)
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, Mode, Pendulum, Section
from launcher_cli.physics.propulsion import G0
from launcher_cli.physics.slosh import TankGeometry, slosh_split

__all__ = ["Conditions", "conditions_at", "grid_fins", "lateral_jets", "tank_geometry",
           "pendulum_override", "thrust_of", "phase_at", "flight_points", "autopilot_at",
           "dispersion_sample", "dispersion_draws", "correlation_matrix"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class Conditions:
    """Flight conditions at one time (SI): what the ascent gives the frozen-time models."""

    time: float                # [s]
    velocity: float            # air-relative [m/s]
    dynamic_pressure: float    # [Pa]
    mach: float                # [1]
    thrust: float | None = None  # [N]; None: vacuum thrust of the burning stage
    tank_fill: tuple[float, ...] | None = None  # None: as loaded


def grid_fins(v: Vehicle) -> GridFins | None:
    gf = v.effectors.grid_fins
    if gf is None:
        return None
    act = gf.actuator
    return GridFins(gf.station_m, gf.count, gf.area_m2, gf.normal_force_slope_per_rad,
                    float(np.radians(gf.max_deflection_deg)), float(np.radians(gf.max_rate_deg_s)),
                    SecondOrderActuator(act.natural_frequency_rad_s if act else None,
                                        act.damping_ratio if act else 0.7,
                                        act.delay_s if act else 0.0))


def lateral_jets(v: Vehicle) -> LateralJets | None:
    lj = v.effectors.lateral_jets
    if lj is None:
        return None
    return LateralJets(lj.station_m, lj.thrust_N, lj.interaction_factor, lj.roll_arm_m,
                       FirstOrderActuator(lj.time_constant_s, lj.delay_s))


def tank_geometry(tanks: Sequence[Tank]) -> TankGeometry:
    return TankGeometry(
        np.array([tk.radius_m for tk in tanks]), np.array([tk.height_m for tk in tanks]),
        np.array([tk.bottom_station_m for tk in tanks]),
        np.array([tk.density_kg_m3 for tk in tanks]),
        np.array([tk.kinematic_viscosity_m2_s for tk in tanks]),
        np.array([np.nan if tk.baffle_damping_ratio is None else tk.baffle_damping_ratio
                  for tk in tanks]))


def pendulum_override(tanks: Sequence[Tank]
                      ) -> Callable[[int, float], tuple[float, float, float, float]] | None:
    """Pendulum tables versus fill, where every tank gives one (``None``: SP-106)."""
    if not any(tk.pendulum is not None for tk in tanks):
        return None
    tabs = [tk.pendulum for tk in tanks]
    if any(t is None for t in tabs):
        raise ValueError("give 'pendulum' for every tank or for none")

    def f(i: int, eps: float) -> tuple[float, float, float, float]:
        tab = tabs[i]
        assert tab is not None
        ff = tab.fill_fraction
        return (float(np.interp(eps, ff, tab.mass_kg)), float(np.interp(eps, ff, tab.length_m)),
                float(np.interp(eps, ff, tab.hinge_station_m)),
                float(np.interp(eps, ff, tab.damping_ratio)))

    return f


def thrust_of(v: Vehicle) -> Callable[[float], tuple[float, float]]:
    """Vacuum thrust [N] and nozzle exit area [m^2] of the solid stage burning at time t."""
    times = stage_times(v)
    funcs = []
    for s, st in zip(v.stages, times, strict=True):
        tt = s.motor.thrust_vac_N
        burn = float(s.motor.burn_time_s or 0.0)
        if isinstance(tt, ThrustTable):
            tab_t, tab_f = np.asarray(tt.time_s), np.asarray(tt.thrust_N)
        else:
            const = float(tt) if tt is not None else s.propellant_mass_kg * s.motor.isp_vac_s * \
                G0 / burn
            tab_t, tab_f = np.array([0.0, burn]), np.array([const, const])
        funcs.append((st.ignition, st.burnout, tab_t, tab_f, s.motor.nozzle_exit_area_m2))

    def thrust(t: float) -> tuple[float, float]:
        for t_ign, t_bo, tab_t, tab_f, ae in funcs:
            if t_ign <= t < t_bo:
                return float(np.interp(t - t_ign, tab_t, tab_f)), ae
        return 0.0, 0.0

    return thrust


def phase_at(v: Vehicle, t: float) -> str:
    """``"fins"``, ``"jets"`` (solid stages attached) or ``"upper_module"`` at time t."""
    times = stage_times(v)
    if v.effectors.grid_fins is not None and times and t < times[0].burnout:
        return "fins"
    if times and t < times[-1].separation:
        return "jets"
    return "upper_module"


def _modes_at(slice_, stations: dict[str, float], x_cp: float, zeta: float,
              blends: dict[str, tuple[float, float]] | None = None) -> tuple[Mode, ...]:
    """Mode data at the effector, centre of pressure and sensors from a ModeSlice.

    ``blends`` maps ``"imu"`` or ``"gyro"`` to ``(x, w)``: a second sensor at ``x``
    blended with weight ``w``; that sensor's slope is then ``(1 - w) Z'(x_sensor) +
    w Z'(x)``."""
    blends = blends or {}
    vec = np.empty((2 * len(slice_.nodes), len(slice_.frequency_hz)))
    vec[0::2, :], vec[1::2, :] = slice_.shape.T, slice_.slope.T
    keys = ("imu", "gyro")
    xs = np.array([stations["effector"], x_cp, stations["imu"], stations["gyro"]]
                  + [blends[k][0] for k in keys if k in blends])
    lo, hi = slice_.nodes[0], slice_.nodes[-1]
    d, s = hermite_field(slice_.nodes, vec, np.clip(xs, lo, hi))
    sensed = {k: s[2 + i] for i, k in enumerate(keys)}
    row = 4
    for k in keys:
        if k in blends:
            sensed[k] = (1.0 - blends[k][1]) * sensed[k] + blends[k][1] * s[row]
            row += 1
    out = []
    for j in range(len(slice_.frequency_hz)):
        out.append(Mode(f"bending_{j + 1}", float(2 * np.pi * slice_.frequency_hz[j]), zeta,
                        float(slice_.generalized_mass[j]), float(d[0, j]), float(d[1, j]),
                        float(sensed["imu"][j]), float(sensed["gyro"][j])))
    return tuple(out)


def flight_points(cfg: Config, conds: Sequence[Conditions], n_modes: int = 2,
                  element_length: float = 0.15, slosh: bool = True,
                  where: Callable[..., str] | None = None) -> list[FlightPoint]:
    """The frozen vehicle at each flight condition (see the module docstring)."""
    v = cfg.vehicle
    w = where or (lambda *p: "config")
    if v is None:
        raise ConfigError(f"{w()}: vehicle: the linear model needs a vehicle")
    if v.sensors.imu is None and v.sensors.rate_gyro is None:
        raise ConfigError(f"{w('vehicle')}: vehicle.sensors: the pitch loop needs an imu "
                          "(and a rate_gyro; without one the imu gives the rate)")
    imu = v.sensors.imu or v.sensors.rate_gyro
    gyro = v.sensors.rate_gyro or v.sensors.imu
    assert imu is not None and gyro is not None
    # every configured sensor station, by its config key (checked on the vehicle at each t)
    placed = []
    for key, sensor in (("imu", v.sensors.imu), ("rate_gyro", v.sensors.rate_gyro)):
        if sensor is not None:
            placed.append((key, sensor.station_m))
            if sensor.blend is not None:
                placed.append((f"{key}.blend", sensor.blend.station_m))
    fins, jets = grid_fins(v), lateral_jets(v)
    thrust = thrust_of(v)
    modes_res = None
    if n_modes > 0:
        from launcher_cli.analyses.modes import compute_modes

        modes_res = compute_modes(v, [c.time for c in conds], n_modes, element_length)
    tanks = v.upper_module.tanks if v.upper_module is not None else []
    geo = tank_geometry(tanks) if tanks else None
    override = pendulum_override(tanks) if tanks else None
    eps_floor = cfg.analyses.hopf.eps_floor
    out = []
    for k, c in enumerate(conds):
        phase = phase_at(v, c.time)
        if phase == "fins":
            assert fins is not None
            eff, station, force = "fins", fins.station, fins.pitch_force_per_rad(
                c.dynamic_pressure)
            act = fins.actuator
            a_kind, a_w, a_z, a_taus, a_d = "second", act.natural_frequency, \
                act.damping_ratio, (), act.delay
        else:
            if jets is None:
                raise ConfigError(f"{w('vehicle', 'effectors')}: vehicle.effectors."
                                  f"lateral_jets: the loop at t = {c.time} s flies on the "
                                  "lateral jets")
            eff, station, force = "jets", jets.station, jets.force
            a_kind, a_w, a_z, a_d = "first", None, 0.0, jets.actuator.delay
            a_taus = (jets.actuator.time_constant,)
            if phase == "upper_module":
                um = v.autopilot.upper_module
                if um is None:
                    raise ConfigError(f"{w('vehicle', 'autopilot')}: vehicle.autopilot."
                                      f"upper_module: needed for the loop at t = {c.time} s")
                a_taus = (um.actuator_time_constant_s, jets.actuator.time_constant)
        fill = list(c.tank_fill) if c.tank_fill is not None else [tk.fill_fraction
                                                                    for tk in tanks]
        beam = beam_at(v, c.time, tank_fill=fill if tanks else None)
        lo, hi = beam.x_range
        for key, x in placed:
            if not lo - 1e-9 <= x <= hi + 1e-9:
                raise ConfigError(
                    f"{w('vehicle', 'sensors', *key.split('.'), 'station_m')}: "
                    f"vehicle.sensors.{key}.station_m = {x:g} m is off the vehicle at t = "
                    f"{c.time:g} s (the parts still attached span {lo:g}..{hi:g} m): a "
                    "sensor must ride on a part that is attached at every analysed time")
        mp = mass_properties(beam.segments, beam.points)
        if c.thrust is not None:
            t_n = c.thrust
        elif phase == "upper_module":
            t_n = v.upper_module.engine.thrust_N if v.upper_module else 0.0
        else:
            t_n = thrust(c.time)[0]
        ae = v.aerodynamics
        if ae is not None:
            c_a = float(np.interp(c.mach, ae.mach, ae.axial_coefficient))
            c_na = float(np.interp(c.mach, ae.mach, ae.normal_force_slope_per_rad))
            x_cp = float(np.interp(c.mach, ae.mach, ae.centre_of_pressure_station_m))
            s_ref = ae.reference_area_m2
        else:
            c_a = c_na = s_ref = 0.0
            x_cp = mp.cg
        d_a = c.dynamic_pressure * s_ref * c_a
        accel = (t_n - d_a) / mp.mass
        body = (mp.mass, mp.cg, mp.pitch_inertia)
        pend: list[Pendulum] = []
        if slosh and geo is not None and accel > 0:
            dry_beam = beam_at(v, c.time, tank_fill=[0.0] * len(tanks))
            dry = mass_properties(dry_beam.segments, dry_beam.points)
            sp = slosh_split(dry.mass, dry.cg, dry.pitch_inertia, geo, np.asarray(fill),
                             accel, eps_floor, override)
            body = (float(sp["m0"]), float(sp["x0"]), float(sp["i0"]))
            m1 = np.asarray(sp["m1"])
            for i, tk in enumerate(tanks):
                if m1[i] > 0:
                    pend.append(Pendulum(tk.name, float(m1[i]),
                                         float(np.asarray(sp["length"])[i]),
                                         float(np.asarray(sp["x_hinge"])[i]),
                                         float(np.asarray(sp["zeta"])[i])))
        modes: tuple[Mode, ...] = ()
        if modes_res is not None:
            stations = {"effector": station, "imu": imu.station_m, "gyro": gyro.station_m}
            bl = {key: (sensor.blend.station_m, float(
                np.interp(c.time, sensor.blend.time_s, sensor.blend.weight)))
                for key, sensor in (("imu", imu), ("gyro", gyro)) if sensor.blend is not None}
            modes = _modes_at(modes_res.slices[k], stations, x_cp, v.structural_damping_ratio,
                              bl)
        out.append(FlightPoint(
            c.time, c.velocity, c.dynamic_pressure, c.mach, t_n, d_a, mp.mass, mp.cg,
            mp.pitch_inertia, body[0], body[1], body[2], c.dynamic_pressure * s_ref * c_na,
            x_cp, eff, station, force, a_kind, a_w, a_z, a_taus, a_d, imu.station_m,
            gyro.station_m, imu.bandwidth_rad_s, gyro.bandwidth_rad_s, tuple(pend), modes,
            phase))
    return out


def autopilot_at(cfg: Config, fp: FlightPoint, where: Callable[..., str] | None = None
                 ) -> Autopilot:
    """The flight computer at the flight point's time (module docstring: which law)."""
    v = cfg.vehicle
    assert v is not None
    w = where or (lambda *p: "config")
    ap = v.autopilot
    if fp.phase == "fins":
        g = ap.gains
        if g is None:
            raise ConfigError(f"{w('vehicle', 'autopilot')}: vehicle.autopilot.gains: the fin "
                              f"loop at t = {fp.time} s needs the gain schedule")
        ka = float(np.interp(fp.time, g.time_s, g.attitude))
        kr = float(np.interp(fp.time, g.time_s, g.rate))
        ki = float(np.interp(fp.time, g.time_s, g.integral)) if g.integral else 0.0
    elif fp.phase == "jets":
        ki = 0.0
        ac = cfg.mission.attitude_control
        ka = fp.pitch_inertia * ac.natural_frequency_rad_s**2
        kr = fp.pitch_inertia * 2 * ac.damping_ratio * ac.natural_frequency_rad_s
    else:
        um = ap.upper_module
        assert um is not None
        ka, kr, ki = um.attitude_gain_N_m_per_rad, um.rate_gain_N_m_s_per_rad, 0.0
    sec = [tuple(Section(s.wn_rad_s, s.zeta_n, s.wd_rad_s, s.zeta_d) for s in lst)
           for lst in (ap.filters.attitude, ap.filters.rate)]
    return Autopilot(ka, kr, sec[0], sec[1], ap.sample_rate_hz, ap.computation_delay_s, ki)


def _first_difference(a: Any, b: Any, path: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return path.lstrip(".")
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_difference(x, y, f"{path}.{i}")
            if d:
                return d
        return None
    return None if a == b else path.lstrip(".")


def trajectory_history(loaded: LoadedConfig, path: Path) -> tuple[F, dict[str, F]]:
    """Time [s] and the histories ``relative_speed`` [m/s], ``dynamic_pressure`` [Pa],
    ``mach``, ``thrust`` [N] (and the file's flight-condition times as ``fc_time``) of a
    trajectory results file, after checking that it comes from the config's vehicle and
    mission (a ConfigError names the first differing key)."""
    import yaml

    from launcher_cli.io.h5 import open_results

    with open_results(path, "trajectory") as f:
        stored = f["/provenance/config_yaml"][()]
        stored = stored.decode() if isinstance(stored, bytes) else str(stored)
        g = f["/trajectory"]
        t = g["time"][()]
        hist = {k: g[k][()] for k in ("relative_speed", "dynamic_pressure", "mach", "thrust")}
        hist["fc_time"] = g["flight_conditions/time"][()] if "flight_conditions/time" in g \
            else t
    now = loaded.config.model_dump(mode="json")
    then = yaml.safe_load(stored) or {}
    for part in ("vehicle", "mission"):
        d = _first_difference(now.get(part), then.get(part), part)
        if d:
            raise ConfigError(f"{path}: --trajectory: this file was made from a different "
                              f"{part} (first difference at '{d}'); re-run 'lvdyn "
                              f"trajectory' on {loaded.path}")
    return t, hist


def correlation_matrix(keys: list[str], correlations: Sequence[Any] = ()) -> F:
    """The correlation matrix (len(keys), len(keys)) of the standard normals behind the
    dispersions ``keys``, from ``{a, b, rho}`` entries (the schema checks it)."""
    m = np.eye(len(keys))
    idx = {k: i for i, k in enumerate(keys)}
    for c in correlations:
        m[idx[c.a], idx[c.b]] = m[idx[c.b], idx[c.a]] = float(c.rho)
    return m


def dispersion_sample(dispersions: dict[str, Any], seed: int, index: int,
                      correlations: Sequence[Any] = (), stream: int | None = None
                      ) -> dict[str, float]:
    """Draw ``index`` (fractions) of a seeded set: one generator from
    ``SeedSequence(seed, spawn_key=(index,))`` (identical to ``SeedSequence(seed).spawn(n)
    [index]``, so a draw depends neither on how many there are nor on who draws it; with
    ``stream`` s, ``spawn_key=(index, s)``: an independent stream of the same sample, e.g.
    the mission's dispersions beside the vehicle's), one
    standard normal per dispersion in the config's order, correlated through the Cholesky
    factor of ``correlations``, then each mapped to its own distribution (normal, uniform,
    truncated normal: :func:`launcher_cli.physics.statistics.from_standard_normal`)."""
    from launcher_cli.physics.statistics import correlate, from_standard_normal

    keys = list(dispersions)
    key = (index,) if stream is None else (index, stream)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
    z = rng.standard_normal(len(keys))
    if correlations:
        z = correlate(z, correlation_matrix(keys, correlations))
    out = {}
    for k, zk in zip(keys, z, strict=True):
        d = dispersions[k]
        spread = float((d.range_fraction if d.kind == "uniform" else d.sigma_fraction) or 0.0)
        out[k] = float(from_standard_normal(zk, d.kind, spread, d.truncation_sigmas))
    return out


def vertex_half_width(d: Any, normal_vertex_sigmas: float) -> float:
    """The vertex of one dispersion (a fraction): a uniform's range; a normal's
    ``normal_vertex_sigmas`` sigma; a truncated normal's the same, but never beyond its
    truncation (its support ends there)."""
    if d.kind == "uniform":
        return float(d.range_fraction or 0.0)
    k = float(normal_vertex_sigmas)
    if d.kind == "truncated_normal" and d.truncation_sigmas is not None:
        k = min(k, float(d.truncation_sigmas))
    return k * float(d.sigma_fraction or 0.0)


def dispersion_draws(dispersions: dict[str, Any], n: int, seed: int,
                     correlations: Sequence[Any] = ()) -> list[dict[str, float]]:
    """``n`` seeded draws (fractions) from ``vehicle.dispersions``
    (:func:`dispersion_sample` for 0..n-1; ``margins`` and ``sdre-fos-sim``)."""
    return [dispersion_sample(dispersions, seed, i, correlations) for i in range(n)]


def conditions_at(loaded: LoadedConfig, time: float | None, key: str,
                  table: FlightPointTable | None = None, trajectory: Path | None = None
                  ) -> tuple[Conditions, str]:
    """The flight conditions at ``time`` [s] (None: at maximum dynamic pressure), and where
    they came from: a ``--trajectory`` results file (which must come from the same vehicle
    and mission), a table given in the config, or else the ascent flown by ``trajectory``
    (as ``margins`` takes its slices).  ``key`` is the config path named in errors."""
    fields = ("velocity", "dynamic_pressure", "mach", "thrust")
    if trajectory is not None:
        t, hist = trajectory_history(loaded, trajectory)
        x = float(t[int(np.argmax(hist["dynamic_pressure"]))]) if time is None else time
        if not float(t[0]) <= x <= float(t[-1]):
            raise ConfigError(f"{key}: t = {x} s is outside the flight in {trajectory}")
        return Conditions(x, *(float(np.interp(x, t, hist[k])) for k in (
            "relative_speed", "dynamic_pressure", "mach", "thrust"))), \
            f"trajectory file {trajectory}"
    if table is not None:
        tt = table.time_s
        if time is None:
            i = int(np.argmax(table.dynamic_pressure_Pa))
            x = tt[i]
        else:
            x = time
            if not tt[0] <= x <= tt[-1]:
                raise ConfigError(f"{key}: t = {x} s is outside the flight_points table "
                                  f"({tt[0]} to {tt[-1]} s)")
        vals = [float(np.interp(x, tt, v)) for v in (table.velocity_m_s,
                                                     table.dynamic_pressure_Pa, table.mach)]
        thrust = None if table.thrust_N is None else float(np.interp(x, tt, table.thrust_N))
        return Conditions(float(x), *vals, thrust), "the flight_points table"
    from launcher_cli.analyses.trajectory import flight_conditions, fly

    res = fly(loaded)
    if time is not None and not 0.0 <= time <= res.t_end:
        raise ConfigError(f"{key}: t = {time} s is outside the flight (0 to "
                          f"{res.t_end:.1f} s)")
    fc = flight_conditions(loaded, res, None if time is None else [time])
    i = int(np.argmax(fc["dynamic_pressure"])) if time is None else 0
    return Conditions(float(fc["time"][i]), *(float(fc[k][i]) for k in fields)), \
        "the ascent flown by trajectory"
