"""The vehicle frozen at flight points: flight conditions in, the physics layer's
:class:`~launcher_cli.physics.pitch_loop.FlightPoint` out.

:func:`flight_points` takes the :class:`Conditions` (from a source the caller chooses:
:mod:`launcher_cli.model.conditions`) and the :class:`~launcher_cli.model.vehicle.
VehicleModel`, and gives the mass at time t, the slosh pendulums at the current fill and the
bending modes at that time (:mod:`launcher_cli.model.bending`).  A flight point is put
together from named records (:class:`Body`, :class:`Aerodynamics`, :class:`Effector`,
:class:`Sensors`, the pendulums and the modes) by :func:`assemble`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from launcher_cli.config.schema import Config, Vehicle
from launcher_cli.errors import ConfigError
from launcher_cli.model.bending import compute_modes
from launcher_cli.model.dispersions import expand_members
from launcher_cli.model.vehicle import VehicleModel
from launcher_cli.physics.beam import hermite_field
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.pitch_loop import FlightPoint, Mode, Pendulum, effector_key, unit_key
from launcher_cli.physics.slosh import slosh_split

__all__ = ["Conditions", "Body", "Aerodynamics", "Effector", "Sensors", "assemble",
           "modes_at", "flight_points", "sensor_units", "anti_alias_cutoff",
           "dispersion_members", "vehicle_dispersions"]


@dataclass(frozen=True)
class Conditions:
    """Flight conditions at one time (SI): what the ascent gives the frozen-time models.

    Attributes
    ----------
    time : float
        Flight time [s].
    velocity : float
        Air-relative speed [m/s].
    dynamic_pressure : float
        Dynamic pressure [Pa].
    mach : float
        Mach number [1].
    thrust : float, optional
        Thrust [N]; None: the vacuum thrust of the burning stage.
    tank_fill : tuple of float, optional
        Fill fraction [1] of each upper-module tank; None: as loaded.
    """

    time: float                # [s]
    velocity: float            # air-relative [m/s]
    dynamic_pressure: float    # [Pa]
    mach: float                # [1]
    thrust: float | None = None  # [N]; None: vacuum thrust of the burning stage
    tank_fill: tuple[float, ...] | None = None  # None: as loaded


@dataclass(frozen=True)
class Body:
    """Mass properties: the whole vehicle with the liquids frozen, and the non-sloshing body
    (what remains when the pendulum masses are taken out).

    Attributes
    ----------
    mass, body_mass : float
        Mass [kg] of the whole vehicle and of the non-sloshing body.
    cg, body_cg : float
        Their CG stations [m].
    pitch_inertia, body_inertia : float
        Their pitch inertias about their own CG [kg m^2].
    """

    mass: float                  # [kg]
    cg: float                    # [m]
    pitch_inertia: float         # [kg m^2]
    body_mass: float             # [kg]
    body_cg: float               # [m]
    body_inertia: float          # [kg m^2]


@dataclass(frozen=True)
class Aerodynamics:
    """The aerodynamic loads at the flight condition.

    Attributes
    ----------
    axial_force : float
        ``D_A = qbar S C_A`` [N].
    normal_force_slope : float
        ``N_alpha = qbar S C_N_alpha`` [N/rad].
    cp_station : float
        Centre-of-pressure station [m].
    """

    axial_force: float           # D_A = qbar S C_A [N]
    normal_force_slope: float    # N_alpha = qbar S C_N_alpha [N/rad]
    cp_station: float            # [m]


@dataclass(frozen=True)
class Effector:
    """The effector flying the loop and its actuator.

    Attributes
    ----------
    kind : {"fins", "jets"}
        The effector.
    station : float
        Its station [m].
    force : float
        Fins: lateral force per rad of deflection [N/rad]; jets: ``T k`` [N].
    actuator_kind : {"second", "first"}
        Second order (``w_n``, ``zeta``) or first-order lags (``tau``).
    actuator_frequency : float or None
        Natural frequency [rad/s]; None: ideal.
    actuator_damping : float
        Damping ratio [1].
    actuator_time_constants : tuple of float
        First-order lags in series [s].
    actuator_delay : float
        Pure delay [s].
    """

    kind: str                    # "fins" or "jets"
    station: float               # [m]
    force: float                 # fins: lateral force per rad [N/rad]; jets: T k [N]
    actuator_kind: str           # "second" (w_n, zeta) or "first" (tau)
    actuator_frequency: float | None  # [rad/s]; None: ideal
    actuator_damping: float      # [1]
    actuator_time_constants: tuple[float, ...]   # first-order lags in series [s]
    actuator_delay: float        # [s]


@dataclass(frozen=True)
class Sensors:
    """Where the attitude and rate sensors sit and their bandwidths.

    Attributes
    ----------
    imu_station, gyro_station : float
        IMU and rate-gyro stations [m].
    imu_bandwidth, gyro_bandwidth : float or None
        Their bandwidths [rad/s]; None: ideal.
    """

    imu_station: float           # [m]
    gyro_station: float          # [m]
    imu_bandwidth: float | None  # [rad/s]
    gyro_bandwidth: float | None  # [rad/s]


def assemble(conditions: Conditions, *, thrust: float, body: Body, aero: Aerodynamics,
             effector: Effector, sensors: Sensors, pendulums: tuple[Pendulum, ...] = (),
             modes: tuple[Mode, ...] = (), phase: str = "", **more: Any) -> FlightPoint:
    """The physics layer's flight point from the named records (``more``: further
    :class:`FlightPoint` fields, e.g. the sensor units and the model-term switches).

    Parameters
    ----------
    conditions : Conditions
        Flight time [s], air-relative speed [m/s], dynamic pressure [Pa] and Mach [1].
    thrust : float
        Thrust [N].
    body : Body
        Mass [kg], CG station [m] and pitch inertia [kg m^2] of the whole vehicle and of the
        non-sloshing body.
    aero : Aerodynamics
        Axial force [N], normal-force slope [N/rad] and centre-of-pressure station [m].
    effector : Effector
        The effector (station [m], force [N/rad] or [N]) and its actuator ([rad/s], [1],
        [s]).
    sensors : Sensors
        IMU and rate-gyro stations [m] and bandwidths [rad/s].
    pendulums : tuple of Pendulum, default ()
        The slosh pendulums (mass [kg], length [m], hinge station [m], damping ratio [1]).
    modes : tuple of Mode, default ()
        The bending modes (:func:`modes_at`).
    phase : str, default ""
        The flight phase (``"fins"``, ``"jets"``, ``"upper_module"``).
    **more
        Further :class:`~launcher_cli.physics.pitch_loop.FlightPoint` fields, in their own
        units.

    Returns
    -------
    FlightPoint
        The physics layer's flight point, SI.
    """
    c = conditions
    return FlightPoint(**more,
        time=c.time, velocity=c.velocity, dynamic_pressure=c.dynamic_pressure, mach=c.mach,
        thrust=thrust, axial_force=aero.axial_force, mass=body.mass, cg=body.cg,
        pitch_inertia=body.pitch_inertia, body_mass=body.body_mass, body_cg=body.body_cg,
        body_inertia=body.body_inertia, normal_force_slope=aero.normal_force_slope,
        cp_station=aero.cp_station, effector=effector.kind,
        effector_station=effector.station, effector_force=effector.force,
        actuator_kind=effector.actuator_kind, actuator_frequency=effector.actuator_frequency,
        actuator_damping=effector.actuator_damping,
        actuator_time_constants=effector.actuator_time_constants,
        actuator_delay=effector.actuator_delay, imu_station=sensors.imu_station,
        gyro_station=sensors.gyro_station, imu_bandwidth=sensors.imu_bandwidth,
        gyro_bandwidth=sensors.gyro_bandwidth, pendulums=pendulums, modes=modes,
        phase=phase)


def modes_at(slice_, *, effector: float, cp: float, imu: Sequence[tuple[float, float]],
             gyro: Sequence[tuple[float, float]], zeta: float, nozzle: float | None = None,
             hinges: Sequence[float] = ()) -> tuple[Mode, ...]:
    """Mode data from a ModeSlice at the effector, the centre of pressure, each sensor unit
    (``imu``, ``gyro``: ``(station, weight)`` per unit, in the order of the flight point's
    unit names), the nozzle and each pendulum hinge (stations [m]; held at the beam's ends
    beyond them).

    Parameters
    ----------
    slice_ : ModeSlice
        The modes at the flight point's time
        (:func:`~launcher_cli.model.bending.compute_modes`).
    effector : float
        Effector station [m].
    cp : float
        Centre-of-pressure station [m].
    imu, gyro : sequence of (float, float)
        Station [m] and blending weight [1] of each IMU and rate-gyro unit.
    zeta : float
        Structural damping ratio [1] of every mode.
    nozzle : float, optional
        Station [m] where the thrust acts; None: no nozzle data (its displacement and slope
        are 0).
    hinges : sequence of float, default ()
        Hinge station [m] of each pendulum.

    Returns
    -------
    tuple of Mode
        One per mode (``bending_1``, ...): circular frequency [rad/s], damping ratio [1],
        generalized mass [kg], displacements [1] and slopes [1/m] at those stations.
    """
    vec = np.empty((2 * len(slice_.nodes), len(slice_.frequency_hz)))
    vec[0::2, :], vec[1::2, :] = slice_.shape.T, slice_.slope.T
    xn = nozzle if nozzle is not None else effector
    xs = np.array([effector, cp, xn, *[x for x, _ in imu], *[x for x, _ in gyro], *hinges],
                  dtype=float)
    lo, hi = slice_.nodes[0], slice_.nodes[-1]
    d, s = hermite_field(slice_.nodes, vec, np.clip(xs, lo, hi))
    ni, ng = len(imu), len(gyro)
    out = []
    for j in range(len(slice_.frequency_hz)):
        out.append(Mode(
            f"bending_{j + 1}", float(2 * np.pi * slice_.frequency_hz[j]), zeta,
            float(slice_.generalized_mass[j]), float(d[0, j]), float(d[1, j]),
            imu_slopes=tuple(float(x) for x in s[3:3 + ni, j]),
            gyro_slopes=tuple(float(x) for x in s[3 + ni:3 + ni + ng, j]),
            imu_weights=tuple(w for _, w in imu), gyro_weights=tuple(w for _, w in gyro),
            effector_slope=float(s[0, j]), cp_slope=float(s[1, j]),
            nozzle_displacement=float(d[2, j]) if nozzle is not None else 0.0,
            nozzle_slope=float(s[2, j]) if nozzle is not None else 0.0,
            hinge_displacements=tuple(float(x) for x in d[3 + ni + ng:, j])))
    return tuple(out)


def sensor_units(v: Vehicle, t: float) -> dict[str, list[tuple[str, float, float]]]:
    """Each channel's units at flight time ``t`` [s]: ``{"imu": [(name, station [m], weight
    [1]), ...], "gyro": [...]}``.  A unit is named by its config key (``imu``,
    ``imu.blend``, ``rate_gyro``, ``rate_gyro.blend``); a unit at the station of one
    already named is that unit (one instrument, one slope error, in both channels).  A
    missing sensor is stood in for by the other, with its blend.

    Parameters
    ----------
    v : Vehicle
        The vehicle config (``sensors``, with at least one of ``imu`` and ``rate_gyro``).
    t : float
        Flight time [s] (the blend weights are interpolated in time).

    Returns
    -------
    dict of str to list of (str, float, float)
        For ``"imu"`` and ``"gyro"``: each unit's name, station [m] and weight [1].
    """
    imu = v.sensors.imu or v.sensors.rate_gyro
    gyro = v.sensors.rate_gyro or v.sensors.imu
    key_imu = "imu" if v.sensors.imu is not None else "rate_gyro"
    key_gyro = "rate_gyro" if v.sensors.rate_gyro is not None else "imu"
    named: dict[float, str] = {}
    out: dict[str, list[tuple[str, float, float]]] = {}
    for ch, sensor, key in (("imu", imu, key_imu), ("gyro", gyro, key_gyro)):
        assert sensor is not None
        w = 0.0 if sensor.blend is None else float(np.interp(t, sensor.blend.time_s,
                                                             sensor.blend.weight))
        rows = [(key, sensor.station_m, 1.0 - w)]
        if sensor.blend is not None:
            rows.append((f"{key}.blend", sensor.blend.station_m, w))
        out[ch] = [(named.setdefault(float(x), name), x, wt) for name, x, wt in rows]
    return out


def dispersion_members(v: Vehicle, n_modes: int) -> dict[str, list[str]]:
    """The members of each dispersion family for the vehicle with ``n_modes`` bending modes:
    the names :func:`launcher_cli.physics.pitch_loop.disperse` reads
    (:func:`~launcher_cli.physics.pitch_loop.unit_key` of each distinct sensor unit and
    mode, :func:`~launcher_cli.physics.pitch_loop.effector_key` of each mode).

    Parameters
    ----------
    v : Vehicle
        The vehicle config (its sensor units).
    n_modes : int
        Number of bending modes.

    Returns
    -------
    dict of str to list of str
        The member keys of ``sensor_slope`` and of ``effector_displacement``.
    """
    units = list(dict.fromkeys(u for rows in sensor_units(v, 0.0).values() for u, _, _ in rows))
    modes = [f"bending_{j + 1}" for j in range(n_modes)]
    return {"sensor_slope": [unit_key(u, m) for m in modes for u in units],
            "effector_displacement": [effector_key(m) for m in modes]}


def vehicle_dispersions(v: Vehicle, n_modes: int) -> dict[str, Any]:
    """``vehicle.dispersions`` with its families expanded for ``n_modes`` modes
    (:func:`launcher_cli.model.dispersions.expand_members`): what vertices and Monte Carlo
    draw from.

    Parameters
    ----------
    v : Vehicle
        The vehicle config (``dispersions``, sensors).
    n_modes : int
        Number of bending modes.

    Returns
    -------
    dict of str to Dispersion
        The dispersions, fractions [1] of their nominal values, families expanded.
    """
    return expand_members(v.dispersions, dispersion_members(v, n_modes))


def anti_alias_cutoff(sensor, sample_rate_hz: float) -> float | None:
    """A sensor's anti-alias cut-off [rad/s]: ``anti_alias_hz`` (``"auto"``: a quarter of
    the flight computer's sample rate; 0 or None: no filter).

    Parameters
    ----------
    sensor : Sensor
        The sensor config (``anti_alias_hz`` [Hz], ``"auto"``, 0 or None).
    sample_rate_hz : float
        The flight computer's sample rate [Hz].

    Returns
    -------
    float or None
        The cut-off [rad/s], or None without a filter.
    """
    f = sensor.anti_alias_hz
    if f == "auto":
        f = sample_rate_hz / 4.0
    return None if not f else float(2 * np.pi * float(f))


def flight_points(cfg: Config, conds: Sequence[Conditions], n_modes: int = 2,
                  element_length: float = 0.15, slosh: bool = True,
                  where: Callable[..., str] | None = None) -> list[FlightPoint]:
    """The frozen vehicle at each flight condition (see the module docstring).

    Parameters
    ----------
    cfg : Config
        The config (``vehicle``; ``analyses.hopf.eps_floor`` [1], the fill below which the
        SP-106 pendulum geometry is frozen).


    conds : sequence of Conditions
        The flight conditions (time [s], air-relative speed [m/s], dynamic pressure [Pa],
        Mach [1], thrust [N], tank fills [1]).
    n_modes : int, default 2
        Number of bending modes (0: rigid).
    element_length : float, default 0.15
        Beam element length [m] of the modes.
    slosh : bool, default True
        Model the upper-module tanks' slosh pendulums (when the vehicle accelerates).
    where : callable, optional
        ``where(*key_path)``: the config location of a key, for the messages.

    Returns
    -------
    list of FlightPoint
        One per condition, SI.

    Raises
    ------
    ConfigError
        When the config has no vehicle or no sensor, a phase needs lateral jets or the upper
        module's autopilot that the config lacks, a sensor is off the attached vehicle, or
        the modes' mesh is refused (:func:`launcher_cli.model.bending.compute_modes`).
    AnalysisError
        When the modes' eigen-solution fails.
    """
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
    vm = VehicleModel(v)
    fins, jets = vm.fins, vm.jets
    thrust = vm.thrust
    modes_res = None
    if n_modes > 0:
        modes_res = compute_modes(v, [c.time for c in conds], n_modes, element_length)
    tanks = vm.tanks
    geo = vm.tank_geometry
    override = vm.pendulum_override
    eps_floor = cfg.analyses.hopf.eps_floor
    out = []
    for k, c in enumerate(conds):
        phase = vm.phase_at(c.time)
        a_taus: tuple[float, ...]            # the actuator's first-order lags [s]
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
        beam = vm.beam_at(c.time, tank_fill=fill if tanks else None)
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
        if vm.aero is not None and v.aerodynamics is not None:
            c_a, c_na, x_cp = vm.aero(c.mach)
            s_ref = v.aerodynamics.reference_area_m2
        else:
            c_a = c_na = s_ref = 0.0
            x_cp = mp.cg
        d_a = c.dynamic_pressure * s_ref * c_a
        accel = (t_n - d_a) / mp.mass
        body = (mp.mass, mp.cg, mp.pitch_inertia)
        pend: list[Pendulum] = []
        if slosh and geo is not None and accel > 0:
            dry_beam = vm.beam_at(c.time, tank_fill=[0.0] * len(tanks))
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
        units = sensor_units(v, c.time)
        terms = v.model_terms
        x_noz = terms.nozzle_station_m if terms.nozzle_station_m is not None else hi
        if modes_res is not None:
            modes = modes_at(modes_res.slices[k], effector=station, cp=x_cp,
                             imu=[(x, wt) for _, x, wt in units["imu"]],
                             gyro=[(x, wt) for _, x, wt in units["gyro"]],
                             zeta=v.structural_damping_ratio, nozzle=x_noz,
                             hinges=[p.hinge_station for p in pend])
        out.append(assemble(
            c, thrust=t_n, phase=phase,
            body=Body(mp.mass, mp.cg, mp.pitch_inertia, body[0], body[1], body[2]),
            aero=Aerodynamics(d_a, c.dynamic_pressure * s_ref * c_na, x_cp),
            effector=Effector(eff, station, force, a_kind, a_w, a_z, a_taus, a_d),
            sensors=Sensors(imu.station_m, gyro.station_m, imu.bandwidth_rad_s,
                            gyro.bandwidth_rad_s),
            pendulums=tuple(pend), modes=modes,
            imu_units=tuple(u for u, _, _ in units["imu"]),
            gyro_units=tuple(u for u, _, _ in units["gyro"]),
            imu_anti_alias=anti_alias_cutoff(imu, v.autopilot.sample_rate_hz),
            gyro_anti_alias=anti_alias_cutoff(gyro, v.autopilot.sample_rate_hz),
            nozzle_station=x_noz, thrust_follower=terms.thrust_follower,
            bending_aerodynamics=terms.bending_aerodynamics,
            slosh_bending=terms.slosh_bending))
    return out
