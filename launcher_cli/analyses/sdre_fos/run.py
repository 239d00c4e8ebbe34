"""``lvdyn sdre-fos-sim``: the cases flown (nominal, aero-scaled, dispersed) and their results."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.analyses.sdre_fos.problem import (
    RIGID_DISPERSIONS,
    SdreCase,
    SdreResult,
    build_problem,
    case_metrics,
    dispersed_truth,
    dispersion_values,
)
from launcher_cli.config import LoadedConfig
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.physics.sdre import (
    SdreFailure,
)
from launcher_cli.physics.sdre_sim import (
    simulate_sdre_fos,
)

__all__ = ["compute_sdre", "run"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
_SDC_TOL = 1e-9


def compute_sdre(loaded: LoadedConfig, progress: Progress | None = None,
                 trajectory: Path | None = None) -> SdreResult:
    pb = build_problem(loaded, trajectory)
    st = loaded.config.analyses.sdre_fos
    assert st is not None
    cases: list[tuple[str, float, bool, dict[str, float]]] = [
        (name, c.aero_scale, c.noise, {}) for name, c in st.cases.items()]
    if st.dispersion.n:
        v = loaded.config.vehicle
        if pb.flight_point is None or v is None or not v.dispersions:
            raise ConfigError(f"{loaded.where('analyses', 'sdre_fos', 'dispersion')}: "
                              "analyses.sdre_fos.dispersion: the cases are drawn from "
                              "vehicle.dispersions, for the launcher plant (use cases: "
                              "{name: {aero_scale}} for the others)")
        for i, vals in enumerate(dispersion_values(loaded, st.dispersion.n, st.seed)):
            cases.append((f"dispersion_{i:03d}", 1.0, False,
                          {k: x for k, x in vals.items() if k in RIGID_DISPERSIONS}))
    change = np.asarray(st.command.time_s[1:]) if st.command is not None else np.zeros(0)
    out = []
    for i, (name, aero, noise, vals) in enumerate(cases):
        base, tr = (dispersed_truth(pb, vals) if vals else (pb.truth_base, pb.truth))
        if not noise:
            tr = replace(tr, noise_sigma=None, bias=None, quantum=None)
        try:
            rec = simulate_sdre_fos(base.scaled(aero), pb.nominal, pb.x0, st.duration_s,
                                    pb.command, pb.ctl, tr, pb.alpha_index)
        except SdreFailure as exc:
            raise AnalysisError(f"SDRE-FOS, case '{name}': {exc}") from None
        out.append(SdreCase(name, aero, noise, rec,
                            case_metrics(rec, pb.alpha_index, pb.command, st.settle_band_rad,
                                         change), vals))
        if progress:
            progress(i + 1, len(cases), f"SDRE-FOS case {name}")
    ct = np.asarray(st.command.time_s) if st.command else np.zeros(1)
    ca = np.asarray(st.command.values) if st.command else np.array([pb.command(0.0)])
    ct, ca = np.append(ct, st.duration_s), np.append(ca, ca[-1])   # held to the end
    tracking = "regulation about the commanded trim point" + (
        " with integral action" if pb.ctl.integral_weight > 0 else "")
    return SdreResult(pb.state_names, pb.input_names, list(st.outputs), out, ct, ca,
                      pb.alpha_index, pb.obs_index, tracking, pb.source)


_UNITS = {"alpha": "rad", "q": "rad s-1", "mach": "1", "gamma": "rad", "theta": "rad",
          "drift_velocity": "m s-1"}
_GROUP = "/sdre-fos-sim"


def _input_unit(name: str) -> str:
    return "1" if name == "u_jet" else "rad"


def _state_unit(name: str, inputs: list[str]) -> str:
    """UDUNITS unit of a state: the benchmark's and launcher's states by name, a modelled
    actuator state (``<input>_actual``) as its input; a user plant's states are taken as
    dimensionless ("1"), as lvdyn cannot know them."""
    for u in inputs:
        if name == f"{u}_actual":
            return _input_unit(u)
        if name == f"{u}_rate":
            return _ratio_unit(_input_unit(u), "s")
    return _UNITS.get(name, "1")


def _ratio_unit(num: str, den: str) -> str:
    if den == "1":
        return num
    if num == den:
        return "1"
    return f"{num} ({den})-1" if " " in den else f"{num} {den}-1"


def run(loaded: LoadedConfig, progress: Progress | None = None,
        trajectory: Path | None = None) -> AnalysisResult:
    """Results layout (format 2): ``/sdre_fos/case`` (the case dimension) with per-metric
    arrays ``/sdre_fos/metrics/<metric>``; per case ``/sdre_fos/cases/<case>/`` the control
    instants ``time`` and output samples ``fine_time`` (dimension scales), and one dataset per
    state and input with its own UDUNITS unit: ``state/<s>``, ``state_estimate/<s>``,
    ``reference/<s>``, ``control/<u>``, ``gain/<u>/<s>`` (on ``time``), ``fine_state/<s>``,
    ``deflection/<u>`` (on ``fine_time``)."""
    res = compute_sdre(loaded, progress, trajectory)
    out = AnalysisResult("sdre-fos-sim", payload=res)
    g0 = _GROUP
    sn, un = res.state_names, res.input_names
    su = {s: _state_unit(s, un) for s in sn}
    CASE = f"{g0}/case"
    out.add(CASE, [c.name for c in res.cases], "1", "simulated case", dims=(CASE,))
    out.add(f"{g0}/state_names", sn, "1", "state order", dims=(f"{g0}/state_names",))
    out.add(f"{g0}/input_names", un, "1", "input order", dims=(f"{g0}/input_names",))
    out.add(f"{g0}/output_names", res.output_names, "1", "measured outputs",
            dims=(f"{g0}/output_names",))
    out.add(f"{g0}/aero_scale", [c.aero_scale for c in res.cases], "1",
            "truth-plant aerodynamics / nominal", dims=(CASE,))
    out.attributes[g0] = {"observability_index": res.observability_index,
                          "tracking": res.tracking, "flight_point": res.source}
    for k in (res.cases[0].metrics if res.cases else {}):
        unit = "s" if k.endswith("_s") else ("rad" if k.endswith("_rad") else "1")
        out.add(f"{g0}/metrics/{k}", [c.metrics[k] for c in res.cases], unit,
                k.replace("_", " "), dims=(CASE,))
    for c in res.cases:
        g = f"{g0}/cases/{c.name}"
        r = c.record
        T, FT = f"{g}/time", f"{g}/fine_time"
        out.add(T, r.time, "s", "control instants kT", dims=(T,))
        out.add(FT, r.fine_time, "s", "output sample times", dims=(FT,))
        for i, s in enumerate(sn):
            out.add(f"{g}/state/{s}", r.state[:, i], su[s], f"truth {s} at kT", dims=(T,))
            out.add(f"{g}/state_estimate/{s}", r.estimate[:, i], su[s],
                    f"FOS estimate of {s} at kT", dims=(T,))
            out.add(f"{g}/reference/{s}", r.reference[:, i], su[s],
                    f"{s} of the commanded trim point", dims=(T,))
            out.add(f"{g}/fine_state/{s}", r.fine_state[:, i], su[s],
                    f"truth {s} at the output samples", dims=(FT,))
        for j, u in enumerate(un):
            uu = _input_unit(u)
            out.add(f"{g}/control/{u}", r.control[:, j], uu, f"commanded {u}", dims=(T,))
            out.add(f"{g}/deflection/{u}", r.deflection[:, j], uu,
                    f"actual actuator position of {u}", dims=(FT,))
            for i, s in enumerate(sn):
                out.add(f"{g}/gain/{u}/{s}", r.gain[:, j, i], _ratio_unit(uu, su[s]),
                        f"SDRE gain K of {u} on {s}", dims=(T,))
            if r.gain.shape[2] > len(sn):          # integral action: the last column
                track = sn[res.alpha_index] if res.alpha_index is not None else sn[0]
                out.add(f"{g}/gain/{u}/integral", r.gain[:, j, len(sn)],
                        _ratio_unit(uu, f"{su[track]} s"),
                        f"SDRE gain K of {u} on the integral of the {track} error",
                        dims=(T,))
        out.attributes[g] = {"aero_scale": c.aero_scale, "noise": int(c.noise),
                             "newton_fallbacks": r.newton_fallbacks,
                             **{f"dispersion_{k}": x for k, x in c.dispersion.items()}}
        msg = ", ".join(f"{k} {v:.4g}" for k, v in c.metrics.items())
        out.summary.append(f"{c.name:>14s} (aero x{c.aero_scale:.2f}): {msg}")
    return out


