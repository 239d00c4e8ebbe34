"""Campaign plans of ``trajectory`` (those of ``margins`` and ``sdre-fos-sim`` are their
analyses' own ``campaign_plan`` and ``sdre_plan``).

Every sample is the analysis' own model run on a dispersed input, never a second copy:

- ``trajectory``: the config with the sample's dispersions applied
  (:func:`dispersed_ascent_config`, pydantic ``model_copy`` of the vehicle, the mission and
  the flexible ascent's gust) flown by :func:`launcher_cli.model.ascent.fly`, with the
  flexible model's stage-1 loads (:func:`launcher_cli.model.flexible.loads`) when
  ``analyses.trajectory.model`` is ``flexible``;
- ``sdre-fos-sim``: the truth plant of ``sdre_fos.dispersed_truth`` simulated by the
  analysis' closed loop, measured by its ``case_metrics``.

Sample ``i``'s vehicle dispersions are the same in every analysis (``SeedSequence(seed,
spawn_key=(i,))``); the mission's come from the independent stream ``spawn_key=(i, 1)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from launcher_cli.analyses.common import require_vehicle
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import MISSION_DISPERSION_KEYS, Config, ThrustTable
from launcher_cli.errors import ConfigError
from launcher_cli.model.campaign import CampaignPlan, Quantity, each_sample
from launcher_cli.model.dispersions import sample_matrix
from launcher_cli.physics.propulsion import G0

__all__ = ["trajectory_plan", "dispersed_ascent_config", "ASCENT_VEHICLE_KEYS",
           "MISSION_STREAM", "GUST_KEYS"]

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
    it to mu_c: the grid fins' C_N_delta and the lateral jets' thrust); mission ``gust``
    (the flexible ascent's gust: peak east and north components x (1 + d)) and
    ``gust_time`` (its start time x (1 + d))."""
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
    analyses = cfg.analyses
    gust = analyses.trajectory.flexible.gust
    if gust is not None and ("gust" in vals or "gust_time" in vals):
        fg = 1.0 + vals.get("gust", 0.0)
        gust = gust.model_copy(update={"east_m_s": gust.east_m_s * fg,
                                       "north_m_s": gust.north_m_s * fg,
                                       "time_s": gust.time_s * (1.0 + vals.get("gust_time",
                                                                               0.0))})
        st = analyses.trajectory
        analyses = analyses.model_copy(update={"trajectory": st.model_copy(update={
            "flexible": st.flexible.model_copy(update={"gust": gust})})})
    return cfg.model_copy(update={"vehicle": v.model_copy(update=upd), "mission": mission,
                                  "analyses": analyses})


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
#: the flexible stage 1's loads (``analyses.trajectory.model: flexible``), per sample
_FLEXIBLE_QUANTITIES = {
    "max_q_alpha": ("Pa", "peak dynamic pressure x total angle of attack of the flexible "
                    "stage 1, the gust included [Pa rad]", 1),
    "max_q_alpha_time": ("s", "time of the peak q-alpha", 1),
    "max_fin_deflection": ("rad", "peak grid-fin deflection (either plane)", 1),
    "max_fin_rate": ("rad s-1", "peak grid-fin deflection rate (either plane)", 1),
    "fins_off_deflection_limit": ("1", "1 if the peak fin deflection stays below "
                                  "grid_fins.max_deflection_deg, else 0", -1),
    "fins_off_rate_limit": ("1", "1 if the peak fin rate stays below grid_fins."
                            "max_rate_deg_s, else 0", -1),
}
#: with analyses.trajectory.flexible.load_stations_m
_MOMENT_QUANTITY = {
    "max_bending_moment": ("N m", "peak |bending moment| over the load stations and "
                           "planes (EI sum Z'' eta)", 1),
}
#: mission dispersions that act on the flexible ascent's gust
GUST_KEYS = ("gust", "gust_time")


def _quantity_table(cfg: Config) -> dict[str, tuple[str, str, int]]:
    """The trajectory campaign's per-sample quantities: the orbit and ascent's, and with
    the flexible model its stage-1 loads."""
    q = dict(_ASCENT_QUANTITIES)
    st = cfg.analyses.trajectory
    if st.model == "flexible":
        q.update(_FLEXIBLE_QUANTITIES)
        if st.flexible.load_stations_m:
            q.update(_MOMENT_QUANTITY)
    return q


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

    for key in GUST_KEYS:
        if key in cfg.mission.dispersions and (cfg.analyses.trajectory.model != "flexible"
                                               or cfg.analyses.trajectory.flexible.gust
                                               is None):
            raise ConfigError(f"{w('mission', 'dispersions', key)}: mission.dispersions."
                              f"{key} disperses analyses.trajectory.flexible.gust, which "
                              "only analyses.trajectory.model: flexible flies: set both")
    build_mission(cfg, w)            # the ascent's own checks, before any sample runs
    vkeys = {k: d for k, d in v.dispersions.items() if k in ASCENT_VEHICLE_KEYS}
    if vkeys and v.aerodynamics is None:
        vkeys = {}
    if not cfg.mission.dispersions and not vkeys:
        raise ConfigError(f"{w('mission')}: mission.dispersions: 'lvdyn trajectory "
                          "--monte-carlo' needs ascent dispersions (mission.dispersions: "
                          f"{', '.join(MISSION_DISPERSION_KEYS)}; or vehicle.dispersions "
                          f"{', '.join(ASCENT_VEHICLE_KEYS)})")
    names_v, pv = sample_matrix(v.dispersions, v.dispersion_correlations, n, seed, None)
    keep = [names_v.index(k) for k in vkeys]
    names_m, pm = sample_matrix(cfg.mission.dispersions, cfg.mission.dispersion_correlations, n,
                         seed, MISSION_STREAM)
    names = [names_v[j] for j in keep] + names_m
    params = np.hstack([pv[:, keep], pm]).reshape(n, len(names))
    table = _quantity_table(cfg)
    q = {k: Quantity(u, ln) for k, (u, ln, _) in table.items()}
    unused = [k for k in v.dispersions if k not in vkeys]
    notes = [f"  vehicle dispersions the ascent does not carry (linear-loop only): "
             f"{', '.join(unused)}"] if unused else []
    reqs = []
    if cfg.analyses.trajectory.model == "flexible" and v.effectors.grid_fins is not None:
        gf = v.effectors.grid_fins
        reqs = [("fin deflection below its limit", "fins_off_deflection_limit",
                 f"{gf.max_deflection_deg:g} deg"),
                ("fin rate below its limit", "fins_off_rate_limit",
                 f"{gf.max_rate_deg_s:g} deg/s")]
    return CampaignPlan("trajectory", n, seed, names, params, q,
                        {k: s for k, (_, _, s) in table.items()}, reqs,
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
            "pitch_rate": res.pitch_rate_deg_s, **_flexible_loads(d.config, res)}


def _flexible_loads(cfg: Config, res: Any) -> dict[str, float]:
    """The peak loads of a flexible stage 1 (:func:`launcher_cli.model.flexible.loads`, as
    the analysis writes them), or none for the rigid model."""
    if res.flex is None:
        return {}
    from launcher_cli.model.flexible import fin_verdicts, loads

    run = res.flex
    ld = loads(cfg, run)
    lay = run.layout
    i = int(np.argmax(ld.q_alpha))
    out = {"max_q_alpha": float(ld.q_alpha[i]), "max_q_alpha_time": float(run.time[i]),
           "max_fin_deflection": float(np.abs(run.y[:, 13:15]).max()),
           "max_fin_rate": float(np.abs(run.y[:, lay.act_rate:lay.act_rate + 2]).max())}
    ok = fin_verdicts(run)
    out["fins_off_deflection_limit"] = float(ok["deflection"])
    out["fins_off_rate_limit"] = float(ok["rate"])
    if ld.bending_moment.size:
        out["max_bending_moment"] = float(np.abs(ld.bending_moment).max())
    return out


def _trajectory_evaluate(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    return each_sample(_trajectory_sample, ctx, samples)


# ----------------------------------------------------------------------------- sdre-fos
