"""``lvdyn margins --monte-carlo N``: the campaign plan and its sample evaluations."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from launcher_cli.analyses.common import require_vehicle
from launcher_cli.analyses.stability.evaluation import (
    evaluate,
    evaluate_batch,
    vehicle_length,
)
from launcher_cli.analyses.stability.requirements import (
    MARGIN_NAMES,
    requirement_table,
)
from launcher_cli.config import LoadedConfig
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.conditions import conditions_for
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.margins import MarginsError
from launcher_cli.physics.pitch_loop import disperse

Progress = Callable[[int, int, str], None]


def campaign_plan(loaded: LoadedConfig, n: int, seed: int, trajectory: Path | None = None,
                  progress: Progress | None = None) -> Any:
    """``lvdyn margins --monte-carlo N``: N dispersed vehicles, each evaluated at every
    flight slice exactly as :func:`compute_margins` evaluates a case (:func:`evaluate`,
    :func:`passes`).  The flight points and autopilots are made once here and sent to the
    workers with the plan."""
    from launcher_cli.model.campaign import CampaignPlan, Quantity
    from launcher_cli.model.dispersions import dispersion_sample
    from launcher_cli.model.flight_point import vehicle_dispersions

    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "margins")
    st = cfg.analyses.margins
    w = loaded.where
    if not v.dispersions:
        raise ConfigError(f"{w('vehicle', 'dispersions')}: vehicle.dispersions: 'lvdyn "
                          "margins --monte-carlo' draws its samples from the vehicle's "
                          "dispersions, and there are none")
    conds, source = conditions_for(loaded, trajectory, progress)
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, st.slosh, w)
    aps = [autopilot_at(cfg, fp, w) for fp in pts]
    mode_names = [f"bending_{j + 1}" for j in range(st.n_modes)]
    tanks = v.upper_module.tanks if (v.upper_module is not None and st.slosh) else []
    mode_names += [f"slosh_{tk.name}" for tk in tanks]
    reqs = requirement_table(st, mode_names)
    # the families expanded as the design cases expand them (one slope per sensor unit and
    # mode, one displacement per mode): sample i is analyses.margins' Monte Carlo case i
    disp = vehicle_dispersions(v, st.n_modes)
    names = list(disp)
    params = np.array([[d[k] for k in names] for d in (
        dispersion_sample(disp, seed, i, v.dispersion_correlations)
        for i in range(n))]).reshape(n, len(names))
    nt, nm, nr = len(pts), len(mode_names), len(reqs)
    q: dict[str, Quantity] = {}
    kinds = [("", "")] + ([("discrete_", "sampled loop: ")] if st.discrete else [])
    for pre, text in kinds:
        for name, (units, ln) in MARGIN_NAMES.items():
            q[pre + name] = Quantity(units, text + ln, (nt,), ("time",))
        q[pre + "stable"] = Quantity("1", text + "closed loop stable (1) or not (0)", (nt,),
                                     ("time",))
    q["mode_peak_gain"] = Quantity("dB", "peak open-loop gain near each mode", (nt, nm),
                                   ("time", "mode_names"))
    q["pass"] = Quantity("1", "requirement met (1) or not (0) per slice", (nt, nr),
                         ("time", "requirement_names"))
    summary: dict[str, int] = {}
    for name, (units, ln) in MARGIN_NAMES.items():
        q[f"min_{name}"] = Quantity(units, f"smallest {ln} over the slices")
        summary[f"min_{name}"] = -1
    if nm:
        q["max_mode_peak_gain"] = Quantity("dB", "largest mode peak gain over slices and "
                                           "modes")
        summary["max_mode_peak_gain"] = 1
    requirements = []
    for name, lim, units in reqs:
        key = "met_" + name.replace(":", "_")
        q[key] = Quantity("1", f"{name} met at every slice (1) or not (0)")
        if name == "stable":
            text = "closed loop stable at every slice"
        elif name.startswith("mode:"):
            text = (f"peak gain at most {lim:g} dB, or phase-stabilised with at least "
                    f"{st.requirements.mode_phase_margin_deg:g} degree")
        else:
            text = f"at least {lim:g} {units} at every slice"
        requirements.append((name, key, text))
    times = np.array([fp.time for fp in pts])
    return CampaignPlan(
        "margins", n, seed, names, params, q, summary, requirements,
        recipe=(pts, aps, vehicle_length(v), st, mode_names),
        prepare=_campaign_prepare, evaluate=_campaign_evaluate,
        coordinates={"time": (times, "s", "flight time"),
                     "mode_names": (mode_names or [""], "1", "bending and slosh modes"),
                     "requirement_names": ([r[0] for r in reqs], "1", "requirement")},
        notes=[f"  flight slices from {source}; each sample evaluated as a margins case "
               "(continuous" + (" and sampled" if st.discrete else "") + " loop)"])


def _campaign_prepare(recipe: Any) -> Any:
    return recipe


def _campaign_sample(ctx: Any, vals: dict[str, float]) -> dict[str, Any]:
    pts, aps, length, st, mode_names = ctx
    reqs = requirement_table(st, mode_names)
    kinds = [""] + (["discrete_"] if st.discrete else [])
    out = _empty_sample(len(pts), mode_names, reqs, st.discrete)
    for k, (fp, ap) in enumerate(zip(pts, aps, strict=True)):
        try:
            ev = evaluate(fp, ap, vals, length, st, st.drift, st.discrete)
        except MarginsError as exc:
            raise AnalysisError(f"t = {fp.time:g} s: the closed-loop poles and the Nyquist "
                                f"count disagree ({exc})") from None
        except (ArithmeticError, np.linalg.LinAlgError) as exc:
            raise AnalysisError(f"t = {fp.time:g} s: {exc}") from None
        for pre, rep in (("", ev.report), ("discrete_", ev.discrete)):
            if rep is None or pre not in kinds:
                continue
            for name in MARGIN_NAMES:
                out[pre + name][k] = float(getattr(rep, name))
            out[pre + "stable"][k] = float(rep.stable)
        for j, m in enumerate(mode_names):
            out["mode_peak_gain"][k, j] = ev.report.mode_peak_gain_db.get(m, np.nan)
        out["pass"][k] = ev.judged(disperse(fp, vals, length), st, reqs)
    _campaign_summary(out, reqs, mode_names)
    return out


def _campaign_evaluate(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    from launcher_cli.model.campaign import each_sample

    st = ctx[3]
    if st.campaign_engine == "batched":
        # every sample's numbers are its own (loops are evaluated independently and the Pade
        # order is the slice's, not the chunk's), so a chunk that fails is redone one
        # sample at a time on the same engine and only the failing sample is recorded
        if len(samples) > 1:
            try:
                return _campaign_batched(ctx, samples)
            except (MarginsError, ArithmeticError, np.linalg.LinAlgError, ValueError):
                pass
        return each_sample(lambda c, vals: _campaign_batched(c, [vals])[0], ctx, samples)
    return each_sample(_campaign_sample, ctx, samples)


def _campaign_batched(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    """A chunk through the batched engines, per slice
    (:func:`~launcher_cli.analyses.stability.evaluation.evaluate_batch`: ``batch_margins``
    on every sample's loop at once, stability from ``batch_unstable`` with a Pade delay, the
    sampled loop on ``batch_sampled_margins`` when ``discrete``, each loop whole and with
    its bending modes removed); stored and judged as :func:`_campaign_sample` does (the
    verdict's loops: the sampled loop where the computer samples, the rigid-body margins
    of the bending-free loop).  No disk margin (NaN)."""
    pts, aps, length, st, mode_names = ctx
    nt = len(pts)
    reqs = requirement_table(st, mode_names)
    kinds = [""] + (["discrete_"] if st.discrete else [])
    outs = [_empty_sample(nt, mode_names, reqs, st.discrete) for _ in samples]
    for k, (fp, ap) in enumerate(zip(pts, aps, strict=True)):
        bs = evaluate_batch(fp, ap, samples, length, st, mode_names, st.drift, st.discrete)
        for o, ev, vals in zip(outs, bs.evaluations, samples, strict=True):
            for pre, rep in (("", ev.report), ("discrete_", ev.discrete)):
                if rep is None or pre not in kinds:
                    continue
                for name in MARGIN_NAMES:
                    o[pre + name][k] = float(getattr(rep, name))
                o[pre + "stable"][k] = float(rep.stable)
            for j, m in enumerate(mode_names):
                o["mode_peak_gain"][k, j] = ev.report.mode_peak_gain_db.get(m, np.nan)
            o["pass"][k] = ev.judged(disperse(fp, vals, length), st, reqs)
    for o in outs:
        _campaign_summary(o, reqs, mode_names)
    return outs


def _empty_sample(nt: int, mode_names: list[str], reqs: list[tuple[str, float, str]],
                  discrete: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for pre in [""] + (["discrete_"] if discrete else []):
        for name in MARGIN_NAMES:
            out[pre + name] = np.full(nt, np.nan)
        out[pre + "stable"] = np.full(nt, np.nan)
    out["mode_peak_gain"] = np.full((nt, len(mode_names)), np.nan)
    out["pass"] = np.zeros((nt, len(reqs)))
    return out


def _campaign_summary(out: dict[str, Any], reqs: list[tuple[str, float, str]],
                      mode_names: list[str]) -> None:
    """The per-sample scalars: worst margin over the slices, requirement met everywhere."""
    for name in MARGIN_NAMES:
        x = out[name]
        out[f"min_{name}"] = float(np.nanmin(x)) if np.isfinite(x).any() else np.nan
    if mode_names:
        x = out["mode_peak_gain"]
        out["max_mode_peak_gain"] = float(np.nanmax(x)) if np.isfinite(x).any() else np.nan
    for j, (name, _, _) in enumerate(reqs):
        out["met_" + name.replace(":", "_")] = float(out["pass"][:, j].all())
