"""The vehicle model: a vehicle config turned, once, into the physical quantities every
analysis uses.

- :func:`grid_fins`, :func:`lateral_jets`: the effectors and their actuators
  (:mod:`launcher_cli.physics.effectors` documents forces, arms, signs and the one
  first-order reduction of an actuator);
- :func:`tank_geometry`, :func:`pendulum_override`: the tanks for the SP-106 slosh model;
- :func:`thrust_of`: vacuum thrust and nozzle exit area versus flight time;
- :func:`aero_of`: the aerodynamic coefficients versus Mach (the one interpolation of the
  aerodynamic table, for the ascent and the frozen flight points alike);
- :func:`phase_at`, :func:`autopilot_at`: which law flies at a time, with which gains;
- :class:`VehicleModel`: all of these built once from the config, with the mass model of
  :mod:`launcher_cli.model.mass` (``beam_at``, ``stage_times``).

Flight phases: while the grid fins are active (until stage-1 burn-out, as ``trajectory``
flies them) the loop is the fin loop with ``autopilot.gains``; then, while solid stages are
attached, the lateral jets with the PD law ``trajectory`` flies
(``mission.attitude_control``: commanded moment ``I (w_n^2 theta + 2 zeta w_n q)``); after
the last separation, the upper module's jet law ``autopilot.upper_module`` with both tanks'
slosh, as ``hopf``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np

from launcher_cli.config.schema import Config, Tank, ThrustTable, Vehicle
from launcher_cli.errors import ConfigError
from launcher_cli.model.mass import BeamModel, beam_at, stage_times
from launcher_cli.physics.effectors import (
    FirstOrderActuator,
    GridFins,
    LateralJets,
    SecondOrderActuator,
)
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, Section
from launcher_cli.physics.propulsion import G0, StageTimes
from launcher_cli.physics.slosh import TankGeometry

__all__ = ["VehicleModel", "require_vehicle", "grid_fins", "lateral_jets", "tank_geometry",
           "pendulum_override", "thrust_of", "aero_of", "phase_at", "autopilot_at", "Aero"]

#: axial coefficient, normal-force slope [1/rad], centre-of-pressure station [m] at a Mach
Aero = Callable[[float], tuple[float, float, float]]


def grid_fins(v: Vehicle) -> GridFins | None:
    """The vehicle's grid fins as the physics layer's effector.

    Parameters
    ----------
    v : Vehicle
        The vehicle config (stations in m, areas in m^2, angles in deg, rates in deg/s).

    Returns
    -------
    GridFins or None
        The fins (station [m], count, area [m^2], normal-force slope [1/rad], deflection limit
        [rad], rate limit [rad/s]) with their second-order actuator (natural frequency
        [rad/s], damping ratio [1], delay [s]; ideal when the config gives none), or None
        when the vehicle has no grid fins.
    """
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
    """The vehicle's lateral jets as the physics layer's effector.

    Parameters
    ----------
    v : Vehicle
        The vehicle config.

    Returns
    -------
    LateralJets or None
        The jets (station [m], thrust [N], interaction factor [1], roll arm [m]) with their
        first-order actuator (time constant [s], delay [s]), or None without jets.
    """
    lj = v.effectors.lateral_jets
    if lj is None:
        return None
    return LateralJets(lj.station_m, lj.thrust_N, lj.interaction_factor, lj.roll_arm_m,
                       FirstOrderActuator(lj.time_constant_s, lj.delay_s))


def tank_geometry(tanks: Sequence[Tank]) -> TankGeometry:
    """The upper-module tanks as the slosh model's arrays, one entry per tank.

    Parameters
    ----------
    tanks : sequence of Tank
        The tank configs.

    Returns
    -------
    TankGeometry
        Radius [m], height [m], bottom station [m], liquid density [kg/m^3], kinematic
        viscosity [m^2/s] and baffle damping ratio [1] (NaN: no baffle) of each tank.
    """
    return TankGeometry(
        np.array([tk.radius_m for tk in tanks]), np.array([tk.height_m for tk in tanks]),
        np.array([tk.bottom_station_m for tk in tanks]),
        np.array([tk.density_kg_m3 for tk in tanks]),
        np.array([tk.kinematic_viscosity_m2_s for tk in tanks]),
        np.array([np.nan if tk.baffle_damping_ratio is None else tk.baffle_damping_ratio
                  for tk in tanks]))


def pendulum_override(tanks: Sequence[Tank]
                      ) -> Callable[[int, float], tuple[float, float, float, float]] | None:
    """Pendulum tables versus fill, where every tank gives one (``None``: SP-106).

    Parameters
    ----------
    tanks : sequence of Tank
        The tank configs; either all or none give a ``pendulum`` table.

    Returns
    -------
    callable or None
        ``f(i, fill)`` of tank ``i`` at fill fraction ``fill`` [1]: pendulum mass [kg],
        length [m], hinge station [m] and damping ratio [1], linear in the table; None
        when no tank gives a table (the SP-106 pendulum applies).

    Raises
    ------
    ValueError
        When some tanks give a table and others do not.
    """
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
    """Vacuum thrust [N] and nozzle exit area [m^2] of the solid stage burning at time t.

    Parameters
    ----------
    v : Vehicle
        The vehicle config: each solid stage's thrust table (or constant thrust, or
        propellant mass, vacuum Isp and burn time) and nozzle exit area.

    Returns
    -------
    callable
        ``thrust(t)`` at flight time ``t`` [s]: the burning stage's vacuum thrust [N] (linear
        in its table, time from its ignition) and nozzle exit area [m^2]; ``(0, 0)`` when no
        solid stage burns.
    """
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
    """``"fins"``, ``"jets"`` (solid stages attached) or ``"upper_module"`` at time t.

    Parameters
    ----------
    v : Vehicle
        The vehicle config.
    t : float
        Flight time [s].

    Returns
    -------
    str
        ``"fins"`` before the first stage's burn-out when the vehicle has grid fins,
        ``"jets"`` until the last solid stage separates, then ``"upper_module"``.
    """
    times = stage_times(v)
    if v.effectors.grid_fins is not None and times and t < times[0].burnout:
        return "fins"
    if times and t < times[-1].separation:
        return "jets"
    return "upper_module"


def aero_of(v: Vehicle) -> Aero | None:
    """``C_A``, ``C_N_alpha`` [1/rad] and the centre-of-pressure station [m] versus Mach,
    linear in the vehicle's aerodynamic table (None: no table).

    Parameters
    ----------
    v : Vehicle
        The vehicle config (``aerodynamics``: Mach, axial coefficient, normal-force slope
        [1/rad], centre-of-pressure station [m]).

    Returns
    -------
    callable or None
        ``aero(mach)`` at Mach ``mach`` [1]: ``C_A`` [1], ``C_N_alpha`` [1/rad] and the
        centre-of-pressure station [m], held at the table's ends beyond it; None when the
        vehicle has no aerodynamic table.
    """
    if v.aerodynamics is None:
        return None
    ae = v.aerodynamics
    m, ca, cn, cp = (np.asarray(ae.mach), np.asarray(ae.axial_coefficient),
                     np.asarray(ae.normal_force_slope_per_rad),
                     np.asarray(ae.centre_of_pressure_station_m))

    def aero(mach: float) -> tuple[float, float, float]:
        return (float(np.interp(mach, m, ca)), float(np.interp(mach, m, cn)),
                float(np.interp(mach, m, cp)))

    return aero


def autopilot_at(cfg: Config, fp: FlightPoint, where: Callable[..., str] | None = None
                 ) -> Autopilot:
    """The flight computer at the flight point's time (module docstring: which law).

    Parameters
    ----------
    cfg : Config
        The config (``vehicle.autopilot``: gain schedule, upper-module gains, filters,
        sample rate [Hz], computation delay [s]; ``mission.attitude_control`` [rad/s, 1]).
    fp : FlightPoint
        The flight point (its phase, time [s] and pitch inertia [kg m^2]).
    where : callable, optional
        ``where(*key_path)``: the config location of a key, for the messages.

    Returns
    -------
    Autopilot
        The gains (fins: ``K_a`` [rad/rad], ``K_r`` [s], ``K_i`` [1/s] interpolated in
        time; jets: ``I w_n^2`` [N m/rad] and ``2 zeta w_n I`` [N m s/rad]; upper module:
        its configured gains), the filters' sections, sample rate [Hz] and computation
        delay [s].

    Raises
    ------
    ConfigError
        When the fins fly and ``vehicle.autopilot.gains`` is missing.
    """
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


class VehicleModel:
    """The vehicle of a config, built once: stage times, effectors, thrust, aerodynamics,
    tanks; the mass model at a time through :meth:`beam_at`.  Each part is built on first
    use (a config without tanks never builds their slosh model).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle config (SI keys; ``_deg`` keys converted where used).
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle

    @classmethod
    def from_config(cls, cfg: Config) -> VehicleModel:
        """The vehicle model of a config.

        Parameters
        ----------
        cfg : Config
            The config.

        Returns
        -------
        VehicleModel
            The model of ``cfg.vehicle``.

        Raises
        ------
        ConfigError
            When the config has no vehicle.
        """
        if cfg.vehicle is None:
            raise ConfigError("config: vehicle: the vehicle model needs a vehicle")
        return cls(cfg.vehicle)

    @cached_property
    def stage_times(self) -> list[StageTimes]:
        """Ignition, burn-out and separation [s] of each solid stage (:func:`stage_times`)."""
        return stage_times(self.vehicle)

    @cached_property
    def fins(self) -> GridFins | None:
        """The grid fins (:func:`grid_fins`), or None."""
        return grid_fins(self.vehicle)

    @cached_property
    def jets(self) -> LateralJets | None:
        """The lateral jets (:func:`lateral_jets`), or None."""
        return lateral_jets(self.vehicle)

    @cached_property
    def thrust(self) -> Callable[[float], tuple[float, float]]:
        """``thrust(t)``: vacuum thrust [N] and nozzle exit area [m^2] at t [s]
        (:func:`thrust_of`)."""
        return thrust_of(self.vehicle)

    @cached_property
    def aero(self) -> Aero | None:
        """``aero(mach)``: ``C_A`` [1], ``C_N_alpha`` [1/rad], centre-of-pressure station [m]
        (:func:`aero_of`), or None."""
        return aero_of(self.vehicle)

    @property
    def tanks(self) -> list[Tank]:
        """The upper module's tank configs (none without an upper module)."""
        um = self.vehicle.upper_module
        return list(um.tanks) if um is not None else []

    @cached_property
    def tank_geometry(self) -> TankGeometry | None:
        """The tanks for the slosh model (:func:`tank_geometry`), or None without tanks."""
        return tank_geometry(self.tanks) if self.tanks else None

    @cached_property
    def pendulum_override(self) -> Callable[[int, float], tuple[float, float, float, float]
                                            ] | None:
        """The tanks' pendulum tables (:func:`pendulum_override`), or None: SP-106."""
        return pendulum_override(self.tanks) if self.tanks else None

    def phase_at(self, t: float) -> str:
        """Which law flies at time t (:func:`phase_at`).

        Parameters
        ----------
        t : float
            Flight time [s].

        Returns
        -------
        str
            ``"fins"``, ``"jets"`` or ``"upper_module"``.
        """
        return phase_at(self.vehicle, t)

    def beam_at(self, t: float, tank_fill: list[float] | None = None) -> BeamModel:
        """The beam of the vehicle at time t (:func:`launcher_cli.model.mass.beam_at`).

        Parameters
        ----------
        t : float
            Flight time [s].
        tank_fill : list of float, optional
            Fill fraction [1] of each upper-module tank; None: as loaded.

        Returns
        -------
        BeamModel
            The attached parts' segments and point masses.

        Raises
        ------
        ValueError
            When no part is attached at ``t`` or ``tank_fill`` has the wrong length.
        """
        return beam_at(self.vehicle, t, tank_fill)


def require_vehicle(cfg: Config, path: Path, subcommand: str) -> Vehicle:
    """The config's vehicle, or a ConfigError naming the missing key.

    Parameters
    ----------
    cfg : Config
        The config.
    path : pathlib.Path
        The config file, for the message.
    subcommand : str
        The ``lvdyn`` subcommand that needs the vehicle, for the message.

    Returns
    -------
    Vehicle
        ``cfg.vehicle``.

    Raises
    ------
    ConfigError
        When the config has no vehicle.
    """
    if cfg.vehicle is None:
        raise ConfigError(f"{path}: vehicle: 'lvdyn {subcommand}' needs a vehicle "
                          "(a 'vehicle:' key naming a vehicle file or holding one inline)")
    return cfg.vehicle
