"""``lvdyn trajectory``: 6-DOF ascent of the launcher and the flight conditions of the others.

The ascent itself (the mission, the phases, the integrators) is :mod:`launcher_cli.model.
ascent`, with its flight model in :mod:`launcher_cli.model.flight_model` and its history and
flight conditions in :mod:`launcher_cli.model.ascent_history`; :func:`run` flies it and builds
the results-file content.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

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
from launcher_cli.model.flight_model import Segment, TrajectoryResult, build_mission
from launcher_cli.physics.flight.guidance import target_plane_normal

__all__ = ["TrajectoryResult", "TrajectoryHistory", "Segment", "fly", "flight_conditions",
           "history", "run", "build_mission", "target_plane_normal"]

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


def run(loaded: LoadedConfig, progress: Progress | None = None) -> AnalysisResult:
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
    for k, vv in fc.items():
        u, ln = _FC_UNITS.get(k, ("kg", f"propellant left in {k.split('/')[-1]}"))
        out.add(f"/trajectory/flight_conditions/{k}", vv, u, ln)
    out.attributes["/trajectory"] = {"pitch_rate_deg_s": res.pitch_rate_deg_s,
                                     "rhs_evaluations": res.rhs_evaluations,
                                     "notes": "; ".join(res.notes)}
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
