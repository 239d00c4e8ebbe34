"""``lvdyn hopf-locus``: slosh-vehicle stability over the fill fractions of two tanks.

epsilon_i is the fill fraction of tank i (liquid depth / tank height, 0 empty to 1 full);
epsilon_1 belongs to the first tank listed under ``vehicle.upper_module.tanks``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import Config, HopfSettings
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.mass import beam_at, stage_times
from launcher_cli.model.vehicle import lateral_jets, pendulum_override, tank_geometry
from launcher_cli.physics.continuation import ContinuationError
from launcher_cli.physics.hopf import (
    HopfCounter,
    HopfLocus,
    eigen_at,
    find_locus,
    path_crossings,
)
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.slosh import SloshVehicle, simulate, state_size

__all__ = ["HopfResult", "build_slosh_vehicle", "check", "compute_hopf", "path_function", "run"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


@dataclass
class HopfResult:
    vehicle: SloshVehicle
    locus: HopfLocus
    map_eps: F
    map_max_real: F            # (n, n): [i2, i1]
    path_eps: F                # (n, 2)
    path_time: F
    path_max_real: F
    vertex_eps: F              # (k, 2) the configured path points
    vertex_time: F
    crossing_eps: F
    crossing_time: F
    crossing_direction: F
    sim_time: F
    sim_state: F
    evaluations: int
    tank_names: list[str]


def build_slosh_vehicle(cfg: Config, where: Callable[..., str]) -> SloshVehicle:
    """The coupled model's inputs from a config; a missing piece is a ConfigError."""
    if cfg.vehicle is None:
        raise ConfigError(f"{where()}: vehicle: 'lvdyn hopf' needs a vehicle with an upper "
                          "module and two tanks")
    v = cfg.vehicle
    st: HopfSettings = cfg.analyses.hopf
    missing = []
    if v.upper_module is None:
        missing.append(f"{where('vehicle')}: vehicle.upper_module: the slosh analysis needs "
                       "the upper module and its tanks")
    elif len(v.upper_module.tanks) != 2:
        missing.append(f"{where('vehicle', 'upper_module')}: vehicle.upper_module.tanks: the "
                       f"Hopf locus needs exactly two tanks (found "
                       f"{len(v.upper_module.tanks)})")
    if v.effectors.lateral_jets is None:
        missing.append(f"{where('vehicle')}: vehicle.effectors.lateral_jets: needed as the "
                       "upper module's control force")
    if v.autopilot.upper_module is None:
        missing.append(f"{where('vehicle')}: vehicle.autopilot.upper_module: needed: the "
                       "Hopf points belong to the closed loop")
    if missing:
        raise ConfigError(missing)
    assert v.upper_module is not None and v.effectors.lateral_jets is not None
    ctl = v.autopilot.upper_module
    assert ctl is not None
    if st.time_s is not None:
        t = st.time_s
    else:
        ends = [s.separation for s in stage_times(v)]
        if v.fairing is not None:
            ends.append(v.fairing.jettison_time_s)
        t = max(ends, default=0.0) + 1.0
    tanks = v.upper_module.tanks
    beam = beam_at(v, t, tank_fill=[0.0] * len(tanks))
    stages = {s.name for s in v.stages}
    if any(n in stages for n in beam.parts) or "fairing" in beam.parts:
        raise ConfigError(f"{where('analyses', 'hopf', 'time_s')}: analyses.hopf.time_s = {t} "
                          f"s: parts {beam.parts} are still attached; the slosh analysis is "
                          "of the upper composite")
    mp = mass_properties(beam.segments, beam.points)
    geo = tank_geometry(tanks)
    try:
        override = pendulum_override(tanks)
    except ValueError as exc:
        raise ConfigError(f"{where('vehicle', 'upper_module', 'tanks')}: {exc}") from None
    jets = lateral_jets(v)
    assert jets is not None
    # the attitude law's own lag and the jets' valve lag and delay, by the one first-order
    # reduction of physics/effectors.py
    tau = ctl.actuator_time_constant_s + jets.actuator.equivalent_time_constant
    return SloshVehicle(mp.mass, mp.cg, mp.pitch_inertia, v.upper_module.engine.thrust_N,
                        jets.station, ctl.attitude_gain_N_m_per_rad,
                        ctl.rate_gain_N_m_s_per_rad, tau, geo,
                        st.eps_floor, ctl.disturbance_moment_N_m, override)


def path_function(vertex_eps: F, vertex_time: F) -> Callable[[float], F]:
    def eps_of_t(t: float) -> F:
        return np.array([np.interp(t, vertex_time, vertex_eps[:, 0]),
                         np.interp(t, vertex_time, vertex_eps[:, 1])])

    return eps_of_t


def compute_hopf(sv: SloshVehicle, st: HopfSettings, progress: Progress | None = None,
                 names: list[str] | None = None) -> HopfResult:
    counter = HopfCounter()
    total = 4
    try:
        if progress:
            progress(0, total, "Hopf locus: continuation")
        locus = find_locus(sv, st.seed_grid, st.tolerance, st.step, st.max_step, st.min_step,
                           st.max_points, counter)
        n_cont = counter.evaluations
        if progress:
            progress(1, total, "Hopf locus: stability map")
        g = np.linspace(0.0, 1.0, st.grid)
        mp = np.array([[float(np.max(eigen_at(sv, np.array([a, b])).real)) for a in g]
                       for b in g])
        if progress:
            progress(2, total, "Hopf locus: drain-out path")
        if st.path:
            ve = np.array([p.eps for p in st.path], dtype=float)
            vt = np.cumsum([p.duration_s for p in st.path])
            if np.any(np.diff(vt) <= 0):
                raise ConfigError("analyses.hopf.path: every point after the first needs a "
                                  "positive duration_s")
            pe, pt = [], []
            for k in range(len(ve) - 1):
                s = np.linspace(0.0, 1.0, 201)[:-1]
                pe.append(ve[k] + s[:, None] * (ve[k + 1] - ve[k]))
                pt.append(vt[k] + s * (vt[k + 1] - vt[k]))
            pe.append(ve[-1:])
            pt.append(vt[-1:])
            path_eps = np.concatenate(pe)
            path_time = np.concatenate(pt)
            path_max = np.array([float(np.max(eigen_at(sv, e).real)) for e in path_eps])
            c_eps, c_t, c_dir = path_crossings(sv, path_eps, path_time)
            if progress:
                progress(3, total, "Hopf locus: nonlinear drain-out simulation")
            n = 2
            x0 = np.zeros(state_size(sv.params(ve[0])))
            x0[2:2 + n] = st.initial_slosh_rad
            ts, xs = simulate(sv, path_function(ve, vt), float(vt[-1]), x0,
                              n_out=st.simulation_points)
        else:
            path_eps = np.zeros((0, 2))
            path_time = path_max = np.zeros(0)
            ve, vt = np.zeros((0, 2)), np.zeros(0)
            c_eps, c_t, c_dir = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
            ts, xs = np.zeros(0), np.zeros((0, 6))
    except ContinuationError as exc:
        raise AnalysisError(f"Hopf continuation: {exc}") from None
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        raise AnalysisError(f"Hopf analysis: {exc}") from None
    if progress:
        progress(total, total, "Hopf locus: done")
    return HopfResult(sv, locus, g, mp, path_eps, path_time, path_max, ve, vt, c_eps, c_t,
                      c_dir, ts, xs, n_cont, names or ["tank 1", "tank 2"])


def _check_path(st: HopfSettings, where: Callable[..., str]) -> None:
    for i, pt in enumerate(st.path[1:], start=1):
        if pt.duration_s <= 0:
            raise ConfigError(f"{where('analyses', 'hopf', 'path', i, 'duration_s')}: "
                              f"analyses.hopf.path[{i}].duration_s: every point after the "
                              "first needs a positive duration_s")


def check(loaded: LoadedConfig) -> None:
    """Before computing: the slosh model can be built and the drain-out path is valid."""
    build_slosh_vehicle(loaded.config, loaded.where)
    _check_path(loaded.config.analyses.hopf, loaded.where)


def run(loaded: LoadedConfig, progress: Progress | None = None) -> AnalysisResult:
    cfg = loaded.config
    sv = build_slosh_vehicle(cfg, loaded.where)
    _check_path(cfg.analyses.hopf, loaded.where)
    assert cfg.vehicle is not None and cfg.vehicle.upper_module is not None
    names = [t.name for t in cfg.vehicle.upper_module.tanks]
    res = compute_hopf(sv, cfg.analyses.hopf, progress, names)
    out = AnalysisResult("hopf-locus", payload=res)
    pts, freq, branch, normal = [], [], [], []
    for k, br in enumerate(res.locus.branches):
        for u, (lam, _), gr in zip(br.points, br.tokens, br.gradients, strict=True):
            pts.append(u)
            freq.append(abs(lam.imag) / (2 * np.pi))
            branch.append(k)
            normal.append(gr / np.linalg.norm(gr))
    p = np.array(pts).reshape(-1, 2)
    TK, PT = "/hopf-locus/tank", "/hopf-locus/locus/point"
    out.add(TK, np.array([1, 2]), "1", "tank index (1: the first tank listed)", dims=(TK,))
    out.add(PT, np.arange(len(p)), "1", "locus point index", dims=(PT,))
    out.add("/hopf-locus/locus/eps1", p[:, 0], "1", f"fill fraction of tank 1 ({names[0]})",
            dims=(PT,))
    out.add("/hopf-locus/locus/eps2", p[:, 1], "1", f"fill fraction of tank 2 ({names[1]})",
            dims=(PT,))
    out.add("/hopf-locus/locus/frequency", np.array(freq), "Hz", "crossing frequency", dims=(PT,))
    out.add("/hopf-locus/locus/branch", np.array(branch, dtype=np.int64), "1", "branch index",
            dims=(PT,))
    out.add("/hopf-locus/locus/unstable_normal", np.array(normal).reshape(-1, 2), "1",
            "unit normal pointing to the unstable side (grad Re lambda)", dims=(PT, TK))
    out.attributes["/hopf-locus/locus"] = {
        "n_branches": len(res.locus.branches),
        "branch_ends": "; ".join(f"branch {k}: " + " | ".join(b.ends)
                                 for k, b in enumerate(res.locus.branches)),
        "closed_branches": ",".join(str(k) for k, b in enumerate(res.locus.branches)
                                    if b.closed),
        "eigen_evaluations": res.evaluations,
        "non_hopf_crossings": len(res.locus.non_hopf),
    }
    E1, E2 = "/hopf-locus/map/eps1", "/hopf-locus/map/eps2"
    out.add(E1, res.map_eps, "1", "fill fraction of tank 1", dims=(E1,))
    out.add(E2, res.map_eps, "1", "fill fraction of tank 2", dims=(E2,))
    out.add("/hopf-locus/map/max_real", res.map_max_real, "s-1",
            "max real part of the closed-loop eigenvalues [i_eps2, i_eps1]", dims=(E2, E1))
    PTM, VT = "/hopf-locus/path/time", "/hopf-locus/path/vertex_time"
    CT = "/hopf-locus/path/crossings/time"
    out.add(PTM, res.path_time, "s", "time along the path", dims=(PTM,))
    out.add("/hopf-locus/path/eps1", res.path_eps[:, 0], "1", "fill fraction of tank 1 on the path",
            dims=(PTM,))
    out.add("/hopf-locus/path/eps2", res.path_eps[:, 1], "1", "fill fraction of tank 2 on the path",
            dims=(PTM,))
    out.add("/hopf-locus/path/max_real", res.path_max_real, "s-1", "max real part along the path",
            dims=(PTM,))
    out.add(VT, res.vertex_time, "s", "time at the path points", dims=(VT,))
    out.add("/hopf-locus/path/vertex_eps", res.vertex_eps, "1", "configured path points",
            dims=(VT, TK))
    out.add(CT, res.crossing_time, "s", "crossing time", dims=(CT,))
    out.add("/hopf-locus/path/crossings/eps1", res.crossing_eps[:, 0], "1", "crossing, tank 1 fill",
            dims=(CT,))
    out.add("/hopf-locus/path/crossings/eps2", res.crossing_eps[:, 1], "1", "crossing, tank 2 fill",
            dims=(CT,))
    out.add("/hopf-locus/path/crossings/direction", res.crossing_direction, "1",
            "+1 becomes unstable, -1 becomes stable", dims=(CT,))
    ST = "/hopf-locus/simulation/time"
    out.add(ST, res.sim_time, "s", "time", dims=(ST,))
    if len(res.sim_time):
        out.add("/hopf-locus/simulation/slosh_angle", res.sim_state[:, 2:4], "rad",
                "slosh angle phi_i from the body axis (n_t, n_tanks)", dims=(ST, TK))
        out.add("/hopf-locus/simulation/theta", res.sim_state[:, 0], "rad", "attitude angle",
                dims=(ST,))
    out.attributes["/hopf-locus"] = {"epsilon_definition": "epsilon_i = fill fraction of tank i "
                               "(liquid depth / tank height)", "tanks": ",".join(names)}
    nb = len(res.locus.branches)
    out.summary.append(f"Hopf locus: {nb} branch(es), {len(p)} points, "
                       f"{res.evaluations} eigen-evaluations")
    for k, br in enumerate(res.locus.branches):
        fr = [abs(t[0].imag) / (2 * np.pi) for t in br.tokens]
        out.summary.append(f"  branch {k}: {len(br.points)} points, {min(fr):.4f}-"
                           f"{max(fr):.4f} Hz; " + " | ".join(br.ends))
    for e, t, d in zip(res.crossing_eps, res.crossing_time, res.crossing_direction,
                       strict=True):
        out.summary.append(f"  path crosses at t = {t:8.2f} s, eps = ({e[0]:.4f}, {e[1]:.4f})"
                           f": becomes {'unstable' if d > 0 else 'stable'}")
    return out
