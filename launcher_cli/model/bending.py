"""Free-free bending modes of the vehicle at flight times (the modal data of ``modes``,
``margins``, ``filter-opt`` and ``sdre-fos-sim``): the beam of :mod:`launcher_cli.model.mass`
solved by :func:`launcher_cli.physics.beam.beam_modes`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config.schema import Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.mass import BeamModel, beam_at
from launcher_cli.physics.beam import beam_modes, hermite_field, make_mesh
from launcher_cli.physics.massprops import MassProperties, mass_properties

__all__ = ["ModeSlice", "ModesResult", "compute_modes", "station_table", "mesh_check",
           "modes_check", "MAX_ELEMENTS"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
# Mesh bound: 20,000 elements solve in about a second; a finer mesh gains nothing (the
# frequencies converge as h^4, 1e-9 already at 2,000 elements) and costs memory and time.
MAX_ELEMENTS = 20_000
KEY = "analyses.modes"


@dataclass(frozen=True)
class ModeSlice:
    """Modes of the vehicle at one flight time.

    Attributes
    ----------
    time : float
        Flight time [s].
    beam : BeamModel
        The vehicle's beam then.
    mass : MassProperties
        Its mass properties (mass [kg], CG station [m], pitch inertia [kg m^2]).
    nodes : ndarray
        This slice's mesh nodes [m], shape (n_nodes,).
    frequency_hz : ndarray
        Natural frequencies [Hz], shape (n_modes,).
    shape : ndarray
        Displacements [1], max ``|Z| = 1``, shape (n_modes, n_nodes).
    slope : ndarray
        Slopes [1/m], shape (n_modes, n_nodes).
    generalized_mass : ndarray
        Generalized masses [kg] of the normalised shapes, shape (n_modes,).
    stations : dict of str to (ndarray, ndarray)
        Displacement [1] and slope [1/m] of each mode at each named station.
    """

    time: float                       # [s]
    beam: BeamModel
    mass: MassProperties
    nodes: F                          # [m] this slice's mesh
    frequency_hz: F                   # (n_modes,)
    shape: F                          # (n_modes, n_nodes) displacement, max |Z| = 1
    slope: F                          # (n_modes, n_nodes) [1/m]
    generalized_mass: F               # (n_modes,) [kg]
    stations: dict[str, tuple[F, F]]  # name -> (displacement, slope [1/m]) per mode

    @property
    def omega(self) -> F:
        """Circular frequencies [rad/s] of the modes, shape (n_modes,)."""
        return 2 * np.pi * self.frequency_hz


@dataclass(frozen=True)
class ModesResult:
    """The modes at every requested time (:func:`compute_modes`).

    Attributes
    ----------
    slices : list of ModeSlice
        One per flight time, in the order asked.
    station_x : dict of str to float
        The named sensor and effector stations [m] (:func:`station_table`).
    theory : str
        The beam theory (``"euler-bernoulli"`` or ``"timoshenko"``).
    """

    slices: list[ModeSlice]

    station_x: dict[str, float]       # name -> station [m]
    theory: str


def station_table(v: Vehicle) -> dict[str, float]:
    """Sensor and actuator stations [m] named in the vehicle config.

    Parameters
    ----------
    v : Vehicle
        The vehicle config (``sensors`` and ``effectors``).

    Returns
    -------
    dict of str to float
        Station [m] (from the nose, positive aft) of each configured unit, by name:
        ``imu``, ``imu_blend``, ``rate_gyro``, ``rate_gyro_blend``, ``grid_fins``,
        ``lateral_jets``.
    """
    out = {}
    for key in ("imu", "rate_gyro"):
        s = getattr(v.sensors, key)
        if s is not None:
            out[key] = s.station_m
            if s.blend is not None:
                out[f"{key}_blend"] = s.blend.station_m
    for key in ("grid_fins", "lateral_jets"):
        e = getattr(v.effectors, key)
        if e is not None:
            out[key] = e.station_m
    return out


def mesh_check(length: float, element_length: float) -> None:
    """Refuse a mesh finer than the element limit, naming the key and the smallest length.

    Parameters
    ----------
    length : float
        Vehicle length [m].
    element_length : float
        Requested beam element length [m].

    Raises
    ------
    ConfigError
        When ``length / element_length`` exceeds ``MAX_ELEMENTS``.
    """
    n = length / element_length
    if n > MAX_ELEMENTS:
        raise ConfigError(f"{KEY}.element_length_m = {element_length:g} m: the {length:.2f} m "
                          f"vehicle would need {n:,.0f} elements, more than the limit of "
                          f"{MAX_ELEMENTS:,}; use element_length_m >= "
                          f"{np.ceil(length / MAX_ELEMENTS * 1e4) / 1e4:g} m")


def modes_check(n_modes: int, n_nodes: int, t: float, element_length: float) -> None:
    """Refuse more elastic modes than the mesh has, naming the key and the slice.

    Parameters
    ----------
    n_modes : int
        Requested number of elastic modes.
    n_nodes : int
        Number of beam nodes of the mesh at time ``t``.
    t : float
        Flight time of the slice [s].
    element_length : float
        Beam element length [m] (for the message).

    Raises
    ------
    ConfigError
        When ``n_modes`` exceeds ``2 n_nodes - 3`` (the degrees of freedom less the two
        rigid-body modes, less one).
    """
    available = 2 * n_nodes - 3          # degrees of freedom less the rigid pair, less one
    if n_modes > available:
        raise ConfigError(f"{KEY}.n_modes = {n_modes}: the mesh at t = {t:g} s has "
                          f"{n_nodes} nodes, which give at most {available} elastic modes; "
                          f"reduce n_modes or element_length_m (now {element_length:g} m)")


def compute_modes(v: Vehicle, times: list[float], n_modes: int = 4,
                  element_length: float = 0.15, theory: str = "euler-bernoulli",
                  progress: Progress | None = None) -> ModesResult:
    """Bending modes at each flight time [s]; all slices share the lift-off mesh nodes.

    Parameters
    ----------
    v : Vehicle
        The vehicle config (structure tables, propellant, point masses, stage times).
    times : list of float
        Flight times [s] of the slices.
    n_modes : int, default 4
        Number of elastic modes per slice.
    element_length : float, default 0.15
        Beam element length [m] of the lift-off mesh.
    theory : {"euler-bernoulli", "timoshenko"}, default "euler-bernoulli"
        Beam theory; Timoshenko needs ``shear_stiffness_N`` in every structure table.
    progress : callable, optional
        ``progress(done, total, message)``, called after each slice.

    Returns
    -------
    ModesResult
        One :class:`ModeSlice` per time (frequencies [Hz], shapes [1] and slopes [1/m] at
        the mesh nodes [m] and at the named stations, generalized masses [kg]), the
        stations [m] of :func:`station_table` and the theory.

    Raises
    ------
    ConfigError
        When the mesh would exceed ``MAX_ELEMENTS`` elements or has fewer degrees of freedom
        than ``n_modes`` needs (:func:`mesh_check`, :func:`modes_check`).
    ValueError
        When no part of the vehicle is attached at a time
        (:func:`launcher_cli.model.mass.beam_at`).
    AnalysisError
        When Timoshenko theory lacks a shear stiffness or the eigen-solution fails.
    """
    timo = theory == "timoshenko"
    stations = station_table(v)
    sx = np.array(list(stations.values()), dtype=float)
    slices: list[ModeSlice] = []
    nodes0 = None
    for k, t in enumerate(times):
        beam = beam_at(v, t)
        lo, hi = beam.x_range
        mesh_check(hi - lo, element_length)
        if nodes0 is None:
            n_nodes = len(make_mesh(beam.segments, element_length, beam.points.x).nodes)
        else:
            n_nodes = int(np.count_nonzero((nodes0 >= lo - 1e-9) & (nodes0 <= hi + 1e-9)))
        modes_check(n_modes, n_nodes, float(t), element_length)
        if timo and beam.segments.ga0 is None:
            raise AnalysisError(f"modes at t = {t} s: Timoshenko theory needs "
                                "shear_stiffness_N in every structure table")
        try:
            sol = beam_modes(beam.segments, beam.points, n_modes, element_length, sx, timo,
                             nodes=nodes0)
        except (ArithmeticError, RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            raise AnalysisError(f"modes at t = {t} s: the eigen-solution failed ({exc})") \
                from None
        if nodes0 is None:
            nodes0 = sol.mesh.nodes
        vec = sol.modes.vectors
        shape = vec[0::2, :].T
        slope = vec[1::2, :].T
        st = {}
        if len(sx):
            d, s = hermite_field(sol.mesh.nodes, vec, sx)
            for i, name in enumerate(stations):
                st[name] = (d[i], s[i])
        slices.append(ModeSlice(float(t), beam, mass_properties(beam.segments, beam.points),
                                sol.mesh.nodes, sol.modes.omega / (2 * np.pi), shape, slope,
                                sol.modes.generalized_mass, st))
        if progress:
            progress(k + 1, len(times), f"modes at t = {t:g} s")
    return ModesResult(slices, stations, theory)
