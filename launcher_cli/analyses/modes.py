"""``lvdyn modes``: free-free bending modes of the vehicle at flight-time slices.

The modal data itself is :func:`launcher_cli.model.bending.compute_modes` (the other
analyses use it from there); :func:`run` builds the results-file content.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.config import LoadedConfig
from launcher_cli.errors import ConfigError
from launcher_cli.model.bending import (
    MAX_ELEMENTS,
    ModeSlice,
    ModesResult,
    compute_modes,
    mesh_check,
    modes_check,
    station_table,
)
from launcher_cli.model.mass import BeamModel, beam_at, check_times, default_mode_times
from launcher_cli.physics.beam import hermite_field, make_mesh

__all__ = ["ModeSlice", "ModesResult", "compute_modes", "station_table", "check", "run",
           "MAX_ELEMENTS"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


def check(loaded: LoadedConfig) -> None:
    """Before computing: the times inside the mass timeline (:func:`check_times`), the mesh
    is not too fine for the limit and has room for
    ``n_modes`` modes at lift-off (the later, shorter slices are checked as they come)."""
    cfg = loaded.config
    if cfg.vehicle is None:
        return
    st = cfg.analyses.modes
    if st.times_from != "trajectory":
        check_times(loaded, st.times_s, "analyses", "modes", "times_s", model="mass")
    beam = beam_at(cfg.vehicle, 0.0)
    x0, x1 = beam.x_range
    try:
        mesh_check(x1 - x0, st.element_length_m)
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where('analyses', 'modes', 'element_length_m')}: {exc}") \
            from None
    nodes = len(make_mesh(beam.segments, st.element_length_m, beam.points.x).nodes)
    try:
        modes_check(st.n_modes, nodes, 0.0, st.element_length_m)
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where('analyses', 'modes', 'n_modes')}: {exc}") from None


def _beam_stations(beam: BeamModel) -> tuple[F, F, F]:
    """Stations with values; a repeated station marks a step in the properties."""
    s = beam.segments
    xs: list[float] = []
    ms: list[float] = []
    es: list[float] = []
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
        from launcher_cli.model.ascent import fly
        from launcher_cli.model.ascent_history import flight_conditions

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
