"""The margins results layout (written under ``/margins``, ``margins_before``/``_after``) and
the worst case per requirement."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.analyses.stability.evaluation import MarginsResult
from launcher_cli.analyses.stability.requirements import MARGIN_NAMES, RIGID_BODY_NAMES
from launcher_cli.physics.margins import MarginReport
from launcher_cli.physics.pitch_loop import discrete_loop

F = NDArray[np.float64]


def _grid(res: MarginsResult, get: Callable[[MarginReport], float], discrete: bool = False
          ) -> F:
    out = np.full((len(res.times), len(res.case_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            rep = ev.discrete if discrete else ev.report
            if rep is not None:
                out[k, c] = get(rep)
    return out


def _per_mode(res: MarginsResult, disc: bool, attr: str) -> np.ndarray:
    """A per-mode margin report field (``attr``: a dict mode -> value) of every slice and
    case, (slices, cases, modes), NaN where the report (or the mode) is missing."""
    out = np.full((len(res.times), len(res.case_names), len(res.mode_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            rep = ev.discrete if disc else ev.report
            if rep is None:
                continue
            values = getattr(rep, attr)
            for j, m in enumerate(res.mode_names):
                out[k, c, j] = values.get(m, np.nan)
    return out


def write_margins(res: MarginsResult, out: AnalysisResult, g: str) -> None:
    """The margins datasets of ``res`` under the group ``g`` (``/margins`` for ``lvdyn
    margins``; ``filter-opt`` writes the same layout under ``margins_before``/``_after``)."""
    out.add(f"{g}/time", res.times, "s", "flight time")
    out.add(f"{g}/case_names", res.case_names, "1", "design case")
    out.add(f"{g}/mode_names", res.mode_names, "1", "bending and slosh modes")
    out.add(f"{g}/requirement_names", [r[0] for r in res.requirements], "1", "requirement")
    tc = (f"{g}/time", f"{g}/case_names")
    tcm = tc + (f"{g}/mode_names",)
    names = sorted({k for vals in res.case_values for k in vals})
    if names:
        out.add(f"{g}/case_parameters", np.array([[vals.get(k, 0.0) for k in names]
                                                   for vals in res.case_values]), "1",
                "dispersion fraction per case and parameter")
        out.add(f"{g}/parameter_names", names, "1", "dispersed parameter")
        out.datasets[f"{g}/case_parameters"].dims = (f"{g}/case_names", f"{g}/parameter_names")
    for disc, base in ((False, g), (True, f"{g}/discrete")):
        if disc and not any(ev.discrete for row in res.evaluations for ev in row):
            continue
        for name, (units, ln) in MARGIN_NAMES.items():
            out.add(f"{base}/{name}", _grid(res, lambda r, n=name: float(getattr(r, n)), disc),
                    units, ("sampled loop: " if disc else "") + ln, dims=tc)
        out.add(f"{base}/stable", _grid(res, lambda r: float(r.stable), disc) > 0.5, "1",
                "closed loop stable (poles, cross-checked by the Nyquist count)", dims=tc)
        out.add(f"{base}/crossover_frequency", _grid(res, lambda r: r.crossover_omega, disc),
                "rad s-1", "rigid-body gain crossover", dims=tc)
        out.add(f"{base}/mode_peak_gain", _per_mode(res, disc, "mode_peak_gain_db"), "dB",
                "peak open-loop gain near each mode", dims=tcm)
    for disc, base in ((False, g), (True, f"{g}/discrete")):
        if disc and not any(ev.discrete for row in res.evaluations for ev in row):
            continue
        out.add(f"{base}/mode_phase_margin", _per_mode(res, disc, "mode_phase_margin_deg"),
                "degree", ("sampled loop: " if disc else "")
                + "phase margin of a phase-stabilised mode (NaN: gain-stabilised)", dims=tcm)
    # every crossing
    rows = [(k, c, x) for k, row in enumerate(res.evaluations) for c, ev in enumerate(row)
            for x in ev.report.crossings]
    cg = f"{g}/crossings"
    out.add(f"{cg}/slice", np.array([r[0] for r in rows], dtype=np.int64), "1", "slice index")
    out.add(f"{cg}/case", np.array([r[1] for r in rows], dtype=np.int64), "1", "case index")
    out.add(f"{cg}/kind", [r[2].kind for r in rows] or [""], "1", "gain or phase crossing")
    out.add(f"{cg}/source", [r[2].source for r in rows] or [""], "1",
            "rigid, drift, or the mode the crossing belongs to")
    out.add(f"{cg}/frequency", np.array([r[2].omega for r in rows]), "rad s-1", "frequency")
    out.add(f"{cg}/gain", np.array([r[2].gain_db for r in rows]), "dB", "|L| at the crossing")
    out.add(f"{cg}/phase", np.array([r[2].phase_deg for r in rows]), "degree",
            "arg L at the crossing")
    out.add(f"{cg}/margin", np.array([r[2].margin for r in rows]), "1",
            "phase margin [degree] of a gain crossing, gain margin [dB] of a phase crossing")
    out.add(f"{cg}/delay_margin", np.array([r[2].delay_margin for r in rows]), "s",
            "delay margin of a gain crossing")
    # requirements
    out.add(f"{g}/requirements/name", [r[0] for r in res.requirements], "1", "requirement")
    out.add(f"{g}/requirements/limit", np.array([r[1] for r in res.requirements]), "1",
            f"limit (units in {g}/requirements/units)")
    out.add(f"{g}/requirements/units", [r[2] for r in res.requirements], "1", "units")
    out.add(f"{g}/requirements/criterion", [res.requirements.criterion(q)
                                            for q in res.requirements], "1",
            f"what each requirement demands, judged on the {res.verdict_loop} loop")
    out.attributes[f"{g}/requirements"] = {
        "mode_phase_margin_deg": res.requirements.mode_phase_margin_deg,
        "delay_requirement": res.requirements.delay_name,
        "verdict_loop": res.verdict_loop}
    out.add(f"{g}/pass", res.passed, "1", f"requirement met (n_t, n_c, n_req), judged on the "
            f"{res.verdict_loop} loop (the verdict)", dims=tc + (f"{g}/requirement_names",))
    if res.passed_continuous is not None:
        out.add(f"{g}/pass_continuous", res.passed_continuous, "1", "requirement met by the "
                "continuous loop (reported beside the verdict)",
                dims=tc + (f"{g}/requirement_names",))
    if res.fail_reasons:
        out.add(f"{g}/fail_reasons", np.array(
            [[" | ".join(f"{q.name}: {w}" for q, w in zip(res.requirements, cell, strict=True)
                         if w) or "-" for cell in row] for row in res.fail_reasons],
            dtype=object).astype(str), "1", "why each missed requirement is missed", dims=tc)
    # the rigid-body margins judged: of the loop with its bending modes removed
    for disc, base in ((False, f"{g}/rigid_body"), (True, f"{g}/discrete/rigid_body")):
        reps = [[(ev.rigid_discrete if disc else ev.rigid) for ev in row]
                for row in res.evaluations]
        if not any(r is not None for row in reps for r in row):
            continue
        for name in RIGID_BODY_NAMES + ("delay_margin",):
            units, ln = MARGIN_NAMES[name]
            val = np.array([[float(getattr(r, name)) if r is not None else np.nan for r in row]
                            for row in reps])
            out.add(f"{base}/{name}", val, units, ("sampled loop: " if disc else "") + ln
                    + ", of the loop with its bending modes removed (slosh kept)", dims=tc)
    worst = worst_cases(res)
    out.add(f"{g}/worst/value", np.array([w[3] for w in worst]), "1",
            "worst value per requirement (units in /margins/requirements/units; stable: the "
            "count of unstable slice-cases)")
    out.add(f"{g}/worst/time", np.array([res.times[w[4]] if w[4] >= 0 else np.nan
                                         for w in worst]), "s", "slice of the worst value")
    out.add(f"{g}/worst/case", [res.case_names[w[5]] if w[5] >= 0 else "" for w in worst],
            "1", "case of the worst value")
    out.add(f"{g}/nan_reasons", np.array([["; ".join(f"{k}: {v}" for k, v in
                                                     ev.report.reasons.items()) or "-"
                                           for ev in row] for row in res.evaluations],
                                         dtype=object).astype(str), "1",
            "why a margin of the slice-case is NaN (does not exist)", dims=tc)
    # the nominal loops, exactly as evaluated, and their frequency responses
    for k, row in enumerate(res.evaluations):
        ev = row[0]
        s = f"{g}/slices/{k}"
        out.add(f"{s}/A", ev.loop.A, "1", "L(s) = (C (sI - A)^-1 B + D) exp(-s delay), SI")
        out.add(f"{s}/B", ev.loop.B, "1", "input matrix")
        out.add(f"{s}/C", ev.loop.C, "1", "output matrix")
        out.add(f"{s}/D", ev.loop.D, "1", "feed-through")
        out.add(f"{s}/state_names", ev.loop.states, "1", "state names")
        out.add(f"{s}/delay", ev.loop.delay, "s", "pure delay of the loop")
        out.add(f"{s}/mode_names", list(ev.modes) or [""], "1",
                "modes whose bands classify the crossings")
        out.add(f"{s}/mode_frequency", np.array(list(ev.modes.values())), "rad s-1",
                "natural frequency of each mode")
        out.add(f"{s}/omega_range", np.array(ev.omega_range), "rad s-1",
                "frequency range searched for crossings")
        fp = res.points[k]
        out.attributes[s] = {"time_s": fp.time, "phase": fp.phase, "mu_alpha_s-2": fp.mu_alpha,
                             "mu_c": fp.mu_c, "dynamic_pressure_Pa": fp.dynamic_pressure,
                             "mode_band": res.mode_band,
                             "attitude_gain": res.autopilots[k].attitude_gain,
                             "rate_gain": res.autopilots[k].rate_gain}
        omega = plot_grid(ev.modes)
        resp = ev.loop.response(omega)
        f = f"{g}/frequency_response/{k}"
        out.add(f"{f}/omega", omega, "rad s-1", "frequency")
        out.add(f"{f}/gain_db", 20 * np.log10(np.abs(resp)), "dB", "|L(j omega)|, nominal")
        out.add(f"{f}/phase_deg", np.degrees(np.unwrap(np.angle(resp))), "degree",
                "arg L(j omega), nominal, unwrapped")
        ap = res.autopilots[k]
        if res.verdict_loop == "sampled" and ap.sample_rate > 0:
            # the flight computer's loop L(exp(j omega T)), up to its Nyquist frequency
            below = omega < np.pi * ap.sample_rate
            dsys = discrete_loop(fp, ap, res.drift)
            for m in ("A", "B", "C", "D"):
                out.add(f"{s}/sampled/{m}", getattr(dsys, m), "1", "the nominal sampled loop "
                        "L(z) = C (zI - A)^-1 B + D, z = exp(j omega dt), as the verdict "
                        "evaluates it")
            out.add(f"{s}/sampled/dt", np.float64(dsys.dt), "s", "sample period")
            out.add(f"{s}/sampled/delay", np.float64(dsys.delay), "s",
                    "pure delay beyond the samples (L times exp(-j omega delay))")
            zresp = np.full(omega.shape, np.nan + 0j)
            zresp[below] = dsys.response(omega[below])
            ph = np.full(omega.shape, np.nan)
            ph[below] = np.degrees(np.unwrap(np.angle(zresp[below])))
            with np.errstate(divide="ignore", invalid="ignore"):
                out.add(f"{f}/sampled_gain_db", 20 * np.log10(np.abs(zresp)), "dB",
                        "|L(exp(j omega T))| of the sampled loop, nominal (NaN above the "
                        "Nyquist frequency)")
            out.add(f"{f}/sampled_phase_deg", ph, "degree",
                    "arg L(exp(j omega T)) of the sampled loop, nominal, unwrapped")
        if k in res.plot_slices and len(row) > 1:
            cases = np.array([e.loop.response(omega) for e in row])
            out.add(f"{f}/cases_gain_db", 20 * np.log10(np.abs(cases)), "dB",
                    "|L| of every case (n_c, n_omega)")
            out.add(f"{f}/cases_phase_deg", np.degrees(np.unwrap(np.angle(cases), axis=1)),
                    "degree", "arg L of every case, unwrapped")
    out.attributes[g] = {"source": res.source, "verdict_loop": res.verdict_loop,
                         "plot_slices": ",".join(map(str, res.plot_slices)),
                         "convention": "L(s) broken at the actuator command, negative feedback"
                         " (closed loop 1/(1+L)); gain margins positive dB: aero = reduction, "
                         "rigid = increase; NaN: the margin does not exist"}


def plot_grid(modes: dict[str, float]) -> F:
    """Frequencies [rad/s] for Bode and Nichols: log-spaced, dense around every mode."""
    base = np.logspace(-2, 3, 1500)
    extra = [w * (1 + np.linspace(-0.05, 0.05, 41)) for w in modes.values()]
    return np.unique(np.concatenate([base] + extra))


class WorstCase(NamedTuple):
    """The worst case of one requirement over every slice and case (the verdict's loop).

    ``value``: the smallest margin (the largest mode peak gain [dB]; for ``stable`` the count
    of unstable slice-cases), in the requirement's units; ``slice`` and ``case`` indices (-1:
    none); ``ok``: met everywhere."""

    name: str
    limit: float
    units: str
    value: float
    slice: int
    case: int
    ok: bool


def judged_values(res: MarginsResult, name: str) -> F:
    """The value requirement ``name`` judges, (n_t, n_c): of the verdict's loop (sampled
    where the computer samples), the rigid-body margins of the bending-truncated loop."""
    dname = res.requirements.delay_name
    sampled = res.verdict_loop == "sampled"
    out = np.full((len(res.times), len(res.case_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            m = ev.margins_at(res.points[k].mu_alpha, dname, sampled)
            if name.startswith("mode:"):
                out[k, c] = m.mode_peak_gain_db.get(name[5:], np.nan)
            elif name == "stable":
                out[k, c] = float(m.stable)
            else:
                out[k, c] = float(getattr(m, "delay_margin" if name == dname else name))
    return out


def judged_mode_margins(res: MarginsResult, mode: str) -> tuple[F, F]:
    """A mode's peak gain [dB] and phase margin [degree] (NaN: gain-stabilised), (n_t, n_c)
    each, of the verdict's loop: what its requirement judges."""
    sampled = res.verdict_loop == "sampled"
    dname = res.requirements.delay_name
    peak = np.full((len(res.times), len(res.case_names)), np.nan)
    pm = np.full_like(peak, np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            m = ev.margins_at(res.points[k].mu_alpha, dname, sampled)
            peak[k, c] = m.mode_peak_gain_db.get(mode, np.nan)
            pm[k, c] = m.mode_phase_margin_deg.get(mode, np.nan)
    return peak, pm


def worst_cases(res: MarginsResult) -> list[WorstCase]:
    """Per requirement its :class:`WorstCase` (name, limit, units, worst value, slice, case,
    all pass), over every slice and case of the verdict's loop."""
    rows = []
    for j, (name, lim, units) in enumerate(res.requirements):
        ok = bool(res.passed[:, :, j].all())
        if name == "stable":
            bad = np.argwhere(~res.passed[:, :, j])
            k, c = (int(bad[0][0]), int(bad[0][1])) if len(bad) else (-1, -1)
            rows.append(WorstCase(name, lim, units, float(len(bad)), k, c, ok))
            continue
        vals = judged_values(res, name)
        sign = -1.0 if name.startswith("mode:") else 1.0
        if not np.isfinite(vals).any():
            rows.append(WorstCase(name, lim, units, float("nan"), -1, -1, ok))
            continue
        flat = int(np.nanargmin(sign * vals))
        k, c = divmod(flat, vals.shape[1])
        rows.append(WorstCase(name, lim, units, float(vals[k, c]), int(k), int(c), ok))
    return rows
