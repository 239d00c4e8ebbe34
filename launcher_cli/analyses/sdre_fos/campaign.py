"""``lvdyn sdre-fos-sim --monte-carlo N``: dispersed launcher truth plants flown by the
SDRE-FOS loop."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.sdre_fos.problem import (
    RIGID_DISPERSIONS,
    build_problem,
    case_metrics,
    dispersed_truth,
)
from launcher_cli.config import LoadedConfig
from launcher_cli.errors import ConfigError
from launcher_cli.model.campaign import CampaignPlan, Quantity, each_sample
from launcher_cli.model.dispersions import sample_matrix
from launcher_cli.model.flight_point import vehicle_dispersions
from launcher_cli.physics.sdre_sim import (
    simulate_sdre_fos,
)

__all__ = ["sdre_plan"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
_SDC_TOL = 1e-9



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
    # the vehicle sampler of every analysis: the families expanded as margins expands them
    disp = vehicle_dispersions(v, cfg.analyses.margins.n_modes)
    names_v, pv = sample_matrix(disp, v.dispersion_correlations, n, seed, None)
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
    return CampaignPlan("sdre-fos-sim", n, seed, names, pv[:, keep].reshape(n, len(names)), q,
                        {k: s for k, (_, _, s) in _SDRE_QUANTITIES.items()}, [],
                        recipe=(loaded, trajectory), prepare=_sdre_prepare,
                        evaluate=_sdre_evaluate, notes=notes)


def _sdre_prepare(recipe: Any) -> Any:
    loaded, trajectory = recipe
    return loaded, build_problem(loaded, trajectory)


def _sdre_sample(ctx: Any, vals: dict[str, float]) -> dict[str, Any]:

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
