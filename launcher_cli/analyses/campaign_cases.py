"""Campaign plans of ``trajectory`` and ``sdre-fos-sim`` (``margins``: :func:`launcher_cli.
analyses.margins.campaign_plan`).

Every sample is the analysis' own model run on a dispersed input, never a second copy:

- ``trajectory``: the config with the sample's dispersions applied
  (:func:`dispersed_ascent_config`, pydantic ``model_copy`` of the vehicle and mission)
  flown by :func:`launcher_cli.model.ascent.fly`;
- ``sdre-fos-sim``: the truth plant of :func:`launcher_cli.analyses.sdre_fos.dispersed_truth`
  simulated by the analysis' closed loop, measured by its ``case_metrics``.

Sample ``i``'s vehicle dispersions are the same in every analysis (``SeedSequence(seed,
spawn_key=(i,))``); the mission's come from the independent stream ``spawn_key=(i, 1)``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from launcher_cli.analyses.common import require_vehicle
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Config, ThrustTable
from launcher_cli.errors import ConfigError
from launcher_cli.model.campaign import CampaignPlan, Quantity, each_sample
from launcher_cli.model.dispersions import dispersion_sample
from launcher_cli.physics.propulsion import G0

__all__ = ["trajectory_plan", "sdre_plan", "dispersed_ascent_config", "ASCENT_VEHICLE_KEYS",
           "MISSION_STREAM"]

#: spawn-key suffix of the mission's dispersions
MISSION_STREAM = 1
#: vehicle.dispersions that the 6-DOF ascent carries (the others act on the linear loop's
#: bending, slosh, actuator and delay, which the ascent does not model)
ASCENT_VEHICLE_KEYS = ("normal_force_slope", "centre_of_pressure", "control_effectiveness")


def _scaled(xs: list[float], f: float) -> list[float]:
    return [float(x) * f for x in xs]


def dispersed_ascent_config(cfg: Config, vals: dict[str, float]) -> Config:
    """The config with one sample's ascent dispersions applied (fractions ``d``):
    mission ``wind`` (profile x (1 + d)), ``thrust`` (every solid stage's vacuum thrust x
    (1 + d); a thrust the schema computes from the Isp is made explicit first), ``isp``
    (solid stages' and the upper module's Isp x (1 + d)); vehicle ``normal_force_slope``
    (C_N_alpha table x (1 + d)), ``centre_of_pressure`` (stations + d x vehicle length) and
    ``control_effectiveness`` (the delivered effector force x (1 + d), as ``margins`` applies
    it to mu_c: the grid fins' C_N_delta and the lateral jets' thrust)."""
    v = cfg.vehicle
    assert v is not None
    mission = cfg.mission
    if "wind" in vals and mission.atmosphere.wind is not None:
        w = mission.atmosphere.wind
        f = 1.0 + vals["wind"]
        wind = w.model_copy(update={"east_m_s": _scaled(w.east_m_s, f),
                                    "north_m_s": _scaled(w.north_m_s, f)})
        mission = mission.model_copy(update={"atmosphere": mission.atmosphere.model_copy(
            update={"wind": wind})})
    upd: dict[str, Any] = {}
    fi, ft = 1.0 + vals.get("isp", 0.0), 1.0 + vals.get("thrust", 0.0)
    if "isp" in vals or "thrust" in vals:
        stages = []
        for s in v.stages:
            m = s.motor
            isp = m.isp_vac_s * fi
            tt = m.thrust_vac_N
            if isinstance(tt, ThrustTable):
                thrust: Any = tt.model_copy(update={"thrust_N": _scaled(tt.thrust_N, ft)})
            elif tt is not None:
                thrust = float(tt) * ft
            else:            # as the schema's default: from propellant, Isp and burn time
                thrust = s.propellant_mass_kg * isp * G0 / float(m.burn_time_s or 1.0) * ft
            stages.append(s.model_copy(update={"motor": m.model_copy(update={
                "isp_vac_s": isp, "thrust_vac_N": thrust})}))
        upd["stages"] = stages
        if v.upper_module is not None and "isp" in vals:
            um = v.upper_module
            upd["upper_module"] = um.model_copy(update={"engine": um.engine.model_copy(
                update={"isp_s": um.engine.isp_s * fi})})
    ae = v.aerodynamics
    if ae is not None and ("normal_force_slope" in vals or "centre_of_pressure" in vals):
        parts = vehicle_parts(v)
        length = float(max(p[3] for p in parts) - min(p[2] for p in parts)) if parts else 1.0
        dx = vals.get("centre_of_pressure", 0.0) * length
        upd["aerodynamics"] = ae.model_copy(update={
            "normal_force_slope_per_rad": _scaled(ae.normal_force_slope_per_rad,
                                                  1.0 + vals.get("normal_force_slope", 0.0)),
            "centre_of_pressure_station_m": [float(x) + dx for x in
                                             ae.centre_of_pressure_station_m]})
    if "control_effectiveness" in vals:
        fc = 1.0 + vals["control_effectiveness"]
        ef = v.effectors
        eu: dict[str, Any] = {}
        if ef.grid_fins is not None:
            eu["grid_fins"] = ef.grid_fins.model_copy(update={
                "normal_force_slope_per_rad": ef.grid_fins.normal_force_slope_per_rad * fc})
        if ef.lateral_jets is not None:
            eu["lateral_jets"] = ef.lateral_jets.model_copy(update={
                "thrust_N": ef.lateral_jets.thrust_N * fc})
        upd["effectors"] = ef.model_copy(update=eu)
    return cfg.model_copy(update={"vehicle": v.model_copy(update=upd), "mission": mission})


def _draws(dispersions: dict[str, Any], correlations: Any, n: int, seed: int,
           stream: int | None) -> tuple[list[str], np.ndarray]:
    names = list(dispersions)
    rows = [dispersion_sample(dispersions, seed, i, correlations, stream) for i in range(n)]
    return names, np.array([[r[k] for k in names] for r in rows]).reshape(n, len(names))


# ----------------------------------------------------------------------------- trajectory

_ASCENT_QUANTITIES = {
    "perigee_altitude": ("m", "perigee altitude of the final orbit", -1),
    "apogee_altitude": ("m", "apogee altitude of the final orbit", -1),
    "inclination": ("rad", "inclination of the final orbit", 1),
    "perigee_error": ("m", "perigee altitude - target", 0),
    "apogee_error": ("m", "apogee altitude - target", 0),
    "inclination_error": ("rad", "inclination - target", 0),
    "max_dynamic_pressure": ("Pa", "maximum dynamic pressure", 1),
    "max_dynamic_pressure_time": ("s", "time of maximum dynamic pressure", 1),
    "pitch_rate": ("degree s-1", "pitch programme rate (solved or given)", 1),
}


def trajectory_plan(loaded: LoadedConfig, n: int, seed: int) -> CampaignPlan:
    """``lvdyn trajectory --monte-carlo N``: N dispersed ascents (mission.dispersions, and
    the vehicle.dispersions the ascent carries: :data:`ASCENT_VEHICLE_KEYS`)."""
    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "trajectory")
    w = loaded.where
    if "wind" in cfg.mission.dispersions and cfg.mission.atmosphere.wind is None:
        raise ConfigError(f"{w('mission', 'dispersions', 'wind')}: mission.dispersions.wind "
                          "scales mission.atmosphere.wind, and there is no wind profile")
    from launcher_cli.model.flight_model import build_mission

    build_mission(cfg, w)            # the ascent's own checks, before any sample runs
    vkeys = {k: d for k, d in v.dispersions.items() if k in ASCENT_VEHICLE_KEYS}
    if vkeys and v.aerodynamics is None:
        vkeys = {}
    if not cfg.mission.dispersions and not vkeys:
        raise ConfigError(f"{w('mission')}: mission.dispersions: 'lvdyn trajectory "
                          "--monte-carlo' needs ascent dispersions (mission.dispersions: "
                          "wind, thrust, isp; or vehicle.dispersions "
                          f"{', '.join(ASCENT_VEHICLE_KEYS)})")
    names_v, pv = _draws(v.dispersions, v.dispersion_correlations, n, seed, None)
    keep = [names_v.index(k) for k in vkeys]
    names_m, pm = _draws(cfg.mission.dispersions, cfg.mission.dispersion_correlations, n,
                         seed, MISSION_STREAM)
    names = [names_v[j] for j in keep] + names_m
    params = np.hstack([pv[:, keep], pm]).reshape(n, len(names))
    q = {k: Quantity(u, ln) for k, (u, ln, _) in _ASCENT_QUANTITIES.items()}
    unused = [k for k in v.dispersions if k not in vkeys]
    notes = [f"  vehicle dispersions the ascent does not carry (linear-loop only): "
             f"{', '.join(unused)}"] if unused else []
    return CampaignPlan("trajectory", n, seed, names, params, q,
                        {k: s for k, (_, _, s) in _ASCENT_QUANTITIES.items()}, [],
                        recipe=loaded, prepare=_same, evaluate=_trajectory_evaluate,
                        notes=notes)


def _same(recipe: Any) -> Any:
    return recipe


def _trajectory_sample(loaded: LoadedConfig, vals: dict[str, float]) -> dict[str, Any]:
    from launcher_cli.model.ascent import fly
    from launcher_cli.model.ascent_history import history

    d = LoadedConfig(dispersed_ascent_config(loaded.config, vals), loaded.path,
                     loaded.locations)
    res = fly(d)
    h = history(res, d.config.analyses.trajectory.output_interval_s)
    i = int(np.argmax(h.dynamic_pressure))
    o, t = res.orbit, res.target
    return {"perigee_altitude": o["perigee_altitude_m"], "apogee_altitude":
            o["apogee_altitude_m"], "inclination": o["inclination_rad"],
            "perigee_error": o["perigee_altitude_m"] - t["perigee_altitude_m"],
            "apogee_error": o["apogee_altitude_m"] - t["apogee_altitude_m"],
            "inclination_error": o["inclination_rad"] - t["inclination_rad"],
            "max_dynamic_pressure": float(h.dynamic_pressure[i]),
            "max_dynamic_pressure_time": float(h.time[i]),
            "pitch_rate": res.pitch_rate_deg_s}


def _trajectory_evaluate(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    return each_sample(_trajectory_sample, ctx, samples)


# ----------------------------------------------------------------------------- sdre-fos

_SDRE_QUANTITIES = {
    "settling_time_s": ("s", "settling time of the last command step", 1),
    "overshoot_percent": ("percent", "overshoot of the last command step", 1),
    "steady_state_error_rad": ("rad", "mean |tracking error| over the last 10 %", 1),
    "peak_control": ("1", "peak |control| (SI units of the input)", 1),
    "rms_control": ("1", "RMS control (SI units of the input)", 1),
    "peak_estimation_error": ("1", "peak FOS estimation error (SI units of the state)", 1),
    "limit_fraction": ("1", "fraction of the time at an actuator limit", 1),
    "max_abs_state": ("1", "peak |state| (SI units)", 1),
}


def sdre_plan(loaded: LoadedConfig, n: int, seed: int, trajectory: Path | None = None
              ) -> CampaignPlan:
    """``lvdyn sdre-fos-sim --monte-carlo N``: N dispersed launcher truth plants (the rigid
    dispersions of vehicle.dispersions, as the analysis' own dispersion cases), no sensor
    noise, each flown by the SDRE-FOS loop."""
    from launcher_cli.analyses.sdre_fos import RIGID_DISPERSIONS, build_problem

    cfg = loaded.config
    st = cfg.analyses.sdre_fos
    if st is None:
        raise ConfigError(f"{loaded.path}: analyses.sdre_fos: 'lvdyn sdre-fos-sim' needs this "
                          "section")
    pb = build_problem(loaded, trajectory)       # every check before the campaign starts
    v = cfg.vehicle
    if pb.flight_point is None or v is None or not v.dispersions:
        raise ConfigError(f"{loaded.where('analyses', 'sdre_fos', 'plant')}: 'lvdyn "
                          "sdre-fos-sim --monte-carlo' draws from vehicle.dispersions, for "
                          "the launcher plant (kind: launcher) of a vehicle with dispersions")
    names_v, pv = _draws(v.dispersions, v.dispersion_correlations, n, seed, None)
    keep = [j for j, k in enumerate(names_v) if k in RIGID_DISPERSIONS]
    if not keep:
        raise ConfigError(f"{loaded.where('vehicle', 'dispersions')}: vehicle.dispersions: "
                          "none acts on the rigid launcher plant (it carries "
                          f"{', '.join(RIGID_DISPERSIONS)})")
    names = [names_v[j] for j in keep]
    q = {k: Quantity(u, ln) for k, (u, ln, _) in _SDRE_QUANTITIES.items()}
    unused = [k for k in v.dispersions if k not in names]
    notes = [f"  vehicle dispersions the rigid plant does not carry: {', '.join(unused)}"
             ] if unused else []
    return CampaignPlan("sdre_fos", n, seed, names, pv[:, keep].reshape(n, len(names)), q,
                        {k: s for k, (_, _, s) in _SDRE_QUANTITIES.items()}, [],
                        recipe=(loaded, trajectory), prepare=_sdre_prepare,
                        evaluate=_sdre_evaluate, notes=notes)


def _sdre_prepare(recipe: Any) -> Any:
    from launcher_cli.analyses.sdre_fos import build_problem

    loaded, trajectory = recipe
    return loaded, build_problem(loaded, trajectory)


def _sdre_sample(ctx: Any, vals: dict[str, float]) -> dict[str, Any]:
    from launcher_cli.analyses.sdre_fos import case_metrics, dispersed_truth
    from launcher_cli.physics.sdre_sim import simulate_sdre_fos

    loaded, pb = ctx
    st = loaded.config.analyses.sdre_fos
    base, tr = dispersed_truth(pb, vals)
    tr = replace(tr, noise_sigma=None, bias=None, quantum=None)
    rec = simulate_sdre_fos(base.scaled(1.0), pb.nominal, pb.x0, st.duration_s, pb.command,
                            pb.ctl, tr, pb.alpha_index)
    change = np.asarray(st.command.time_s[1:]) if st.command is not None else np.zeros(0)
    m = case_metrics(rec, pb.alpha_index, pb.command, st.settle_band_rad, change)
    return {k: float(m.get(k, np.nan)) for k in _SDRE_QUANTITIES}


def _sdre_evaluate(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    return each_sample(_sdre_sample, ctx, samples)
