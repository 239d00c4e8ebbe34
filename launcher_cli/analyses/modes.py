"""``lvdyn modes``: free-free bending modes of the vehicle at flight-time slices.

Call :func:`compute_modes` from other analyses (margins, filter design) for the modal data;
:func:`run` builds the results-file content.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.analyses.vehicle_model import BeamModel, beam_at, default_mode_times
from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.physics.beam import beam_modes, hermite_field, make_mesh
from launcher_cli.physics.massprops import MassProperties, mass_properties

__all__ = ["ModeSlice", "ModesResult", "compute_modes", "station_table", "check", "run",
           "MAX_ELEMENTS"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
# Mesh bound: 20,000 elements solve in about a second; a finer mesh gains nothing (the
# frequencies converge as h^4, 1e-9 already at 2,000 elements) and costs memory and time.
MAX_ELEMENTS = 20_000
_KEY = "analyses.modes"


@dataclass(frozen=True)
class ModeSlice:
    """Modes of the vehicle at one flight time."""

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
        return 2 * np.pi * self.frequency_hz


@dataclass(frozen=True)
class ModesResult:
    slices: list[ModeSlice]
    station_x: dict[str, float]       # name -> station [m]
    theory: str


def station_table(v: Vehicle) -> dict[str, float]:
    """Sensor and actuator stations [m] named in the vehicle config."""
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


def _mesh_check(length: float, element_length: float) -> None:
    n = length / element_length
    if n > MAX_ELEMENTS:
        raise ConfigError(f"{_KEY}.element_length_m = {element_length:g} m: the {length:.2f} m "
                          f"vehicle would need {n:,.0f} elements, more than the limit of "
                          f"{MAX_ELEMENTS:,}; use element_length_m >= "
                          f"{np.ceil(length / MAX_ELEMENTS * 1e4) / 1e4:g} m")


def _modes_check(n_modes: int, n_nodes: int, t: float, element_length: float) -> None:
    available = 2 * n_nodes - 3          # degrees of freedom less the rigid pair, less one
    if n_modes > available:
        raise ConfigError(f"{_KEY}.n_modes = {n_modes}: the mesh at t = {t:g} s has "
                          f"{n_nodes} nodes, which give at most {available} elastic modes; "
                          f"reduce n_modes or element_length_m (now {element_length:g} m)")


def check(loaded: LoadedConfig) -> None:
    """Before computing: the mesh is not too fine for the limit and has room for
    ``n_modes`` modes at lift-off (the later, shorter slices are checked as they come)."""
    cfg = loaded.config
    if cfg.vehicle is None:
        return
    st = cfg.analyses.modes
    beam = beam_at(cfg.vehicle, 0.0)
    x0, x1 = beam.x_range
    try:
        _mesh_check(x1 - x0, st.element_length_m)
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where('analyses', 'modes', 'element_length_m')}: {exc}") \
            from None
    nodes = len(make_mesh(beam.segments, st.element_length_m, beam.points.x).nodes)
    try:
        _modes_check(st.n_modes, nodes, 0.0, st.element_length_m)
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where('analyses', 'modes', 'n_modes')}: {exc}") from None


def compute_modes(v: Vehicle, times: list[float], n_modes: int = 4,
                  element_length: float = 0.15, theory: str = "euler-bernoulli",
                  progress: Progress | None = None) -> ModesResult:
    """Bending modes at each flight time [s]; all slices share the lift-off mesh nodes."""
    timo = theory == "timoshenko"
    stations = station_table(v)
    sx = np.array(list(stations.values()), dtype=float)
    slices: list[ModeSlice] = []
    nodes0 = None
    for k, t in enumerate(times):
        beam = beam_at(v, t)
        lo, hi = beam.x_range
        _mesh_check(hi - lo, element_length)
        if nodes0 is None:
            n_nodes = len(make_mesh(beam.segments, element_length, beam.points.x).nodes)
        else:
            n_nodes = int(np.count_nonzero((nodes0 >= lo - 1e-9) & (nodes0 <= hi + 1e-9)))
        _modes_check(n_modes, n_nodes, float(t), element_length)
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


def _beam_stations(beam: BeamModel) -> tuple[F, F, F]:
    """Stations with values; a repeated station marks a step in the properties."""
    s = beam.segments
    xs, ms, es = [], [], []
    for i in range(len(s.x0)):
        first = (s.x0[i], s.m0[i], s.ei0[i])
        if not xs or (xs[-1], ms[-1], es[-1]) != first:
            xs.append(first[0])
            ms.append(first[1])
            es.append(first[2])
        xs.append(s.x1[i])
        ms.append(s.m1[i])
        es.append(s.ei1[i])
    return np.array(xs), np.array(ms), np.array(es)


def run(loaded: LoadedConfig, progress: Progress | None = None) -> AnalysisResult:
    cfg = loaded.config
    st = cfg.analyses.modes
    v = require_vehicle(cfg, loaded.path, "modes")
    check(loaded)
    if st.times_from == "trajectory":
        from launcher_cli.analyses.trajectory import flight_conditions, fly

        times = [float(t) for t in flight_conditions(loaded, fly(loaded))["time"]]
    else:
        times = st.times_s if st.times_s is not None else default_mode_times(v)
    try:
        res = compute_modes(v, list(times), st.n_modes, st.element_length_m, st.theory,
                            progress)
    except ConfigError as exc:       # a later, shorter slice has too few nodes
        raise ConfigError(f"{loaded.where('analyses', 'modes', 'n_modes')}: {exc}") from None
    out = AnalysisResult("modes", payload=res)
    x0 = res.slices[0].nodes
    nt, nm, nn = len(res.slices), st.n_modes, len(x0)
    shape = np.full((nt, nm, nn), np.nan)
    slope = np.full((nt, nm, nn), np.nan)
    for k, sl in enumerate(res.slices):
        if k == 0:
            shape[k], slope[k] = sl.shape, sl.slope
        else:
            vec = np.empty((2 * len(sl.nodes), nm))
            vec[0::2, :], vec[1::2, :] = sl.shape.T, sl.slope.T
            d, s = hermite_field(sl.nodes, vec, x0)
            shape[k], slope[k] = d.T, s.T
    T, M, X = "/modes/time", "/modes/mode", "/modes/x"
    out.add(T, [s.time for s in res.slices], "s", "flight time", dims=(T,))
    out.add(M, np.arange(1, nm + 1), "1", "mode number (1: first bending mode)", dims=(M,))
    out.add(X, x0, "m", "station from the nose tip (lift-off mesh)", dims=(X,))
    out.add("/modes/frequency", np.array([s.frequency_hz for s in res.slices]), "Hz",
            "bending frequency", dims=(T, M))
    out.add("/modes/shape", shape, "1", "mode shape (max |Z| = 1)", dims=(T, M, X))
    out.add("/modes/slope", slope, "m-1", "mode slope dZ/dx", dims=(T, M, X))
    out.add("/modes/generalized_mass", np.array([s.generalized_mass for s in res.slices]),
            "kg", "generalized mass", dims=(T, M))
    out.add("/modes/mass", [s.mass.mass for s in res.slices], "kg", "vehicle mass", dims=(T,))
    out.add("/modes/cg", [s.mass.cg for s in res.slices], "m", "CG station from the nose tip",
            dims=(T,))
    out.add("/modes/pitch_inertia", [s.mass.pitch_inertia for s in res.slices], "kg m2",
            "pitch inertia about the CG", dims=(T,))
    for name, x in res.station_x.items():
        out.add(f"/modes/stations/{name}/displacement",
                np.array([s.stations[name][0] for s in res.slices]), "1",
                f"mode displacement at {name}", dims=(T, M))
        out.add(f"/modes/stations/{name}/slope",
                np.array([s.stations[name][1] for s in res.slices]), "m-1",
                f"mode slope at {name}", dims=(T, M))
        out.attributes[f"/modes/stations/{name}"] = {"station_m": x}
    for k, sl in enumerate(res.slices):
        bx, bm, be = _beam_stations(sl.beam)
        g = f"/modes/beam/{k}"
        out.add(f"{g}/x", bx, "m", "station from the nose tip (repeated = step)",
                dims=(f"{g}/x",))
        out.add(f"{g}/mass_per_length", bm, "kg m-1", "mass per length", dims=(f"{g}/x",))
        out.add(f"{g}/EI", be, "N m2", "bending stiffness", dims=(f"{g}/x",))
        px = f"{g}/point_mass_x"
        out.add(px, sl.beam.points.x, "m", "point mass station", dims=(px,))
        out.add(f"{g}/point_mass", sl.beam.points.m, "kg", "point mass", dims=(px,))
        out.add(f"{g}/point_inertia", sl.beam.points.inertia, "kg m2", "point rotary inertia",
                dims=(px,))
    out.attributes["/modes"] = {"theory": res.theory, "element_length_m": st.element_length_m}
    for sl in res.slices:
        f = ", ".join(f"{v:.3f}" for v in sl.frequency_hz)
        out.summary.append(f"t = {sl.time:7.2f} s  mass {sl.mass.mass:9.1f} kg  "
                           f"length {sl.beam.x_range[1] - sl.beam.x_range[0]:6.2f} m  "
                           f"f = [{f}] Hz")
    return out
