"""``lvdyn margins``: the run, its summary and its checks; the benchmark loops."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.analyses.margins.verify import Verification, verify
from launcher_cli.analyses.stability.evaluation import (
    MarginsResult,
    compute_margins,
    design_cases,
    vehicle_length,
)
from launcher_cli.analyses.stability.requirements import shortfall
from launcher_cli.analyses.stability.results import (
    judged_mode_margins,
    judged_values,
    worst_cases,
    write_margins,
)
from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import Config
from launcher_cli.errors import AnalysisError
from launcher_cli.model.conditions import check_times, conditions_for
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.pitch_loop import disperse, loop

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


def check(loaded: LoadedConfig) -> None:
    """What a run checks before computing (``lvdyn validate`` runs it too): a vehicle, the
    flight-point times against the table or the flight (:func:`check_times`), the number of
    vertices, the gains of each phase."""
    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "margins")
    st = cfg.analyses.margins
    design_cases(v, st.model_copy(update={"monte_carlo": 0}), loaded.where)
    if st.flight_points is None:
        check_times(loaded, st.times_s, "analyses", "margins", "times_s")
        check_times(loaded, st.plot_times_s, "analyses", "margins", "plot_times_s")
    if st.flight_points is not None:
        conds, _ = conditions_for(loaded)
        pts = flight_points(cfg, conds, 0, st.element_length_m, False, loaded.where)
        for fp in pts:
            autopilot_at(cfg, fp, loaded.where)


# ----------------------------------------------------------------------------- results


def run(loaded: LoadedConfig, progress: Progress | None = None,
        trajectory: Path | None = None) -> AnalysisResult:
    res = compute_margins(loaded, trajectory, progress)
    st = loaded.config.analyses.margins
    if st.verify:
        v = require_vehicle(loaded.config, loaded.path, "margins")
        try:
            res.verification = verify(res, v, st, st.verify, progress=progress)
        except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
            raise AnalysisError(f"margins --verify: {exc}") from None
    out = AnalysisResult("margins", payload=res)
    write_margins(res, out, "/margins")
    g = "/margins"
    out.add(f"{g}/n_fallback", np.int64(res.n_fallback), "1", "sampled design-case loops "
            "evaluated exactly (their modal form ill-conditioned for the batched engine)")
    if res.verification is not None:
        _write_verification(res.verification, out, f"{g}/verification")
    _summary(res, out)
    if res.verification is not None:
        ver = res.verification
        out.summary.append(
            f"verification: {ver.n_failures} of {ver.n_samples} vehicles fail a requirement "
            f"at some slice (sampled loop, batched engine); 95 % upper bound on the failure "
            f"probability {ver.upper:.3g} against {ver.max_failure_probability:g}: "
            + ("pass" if ver.ok else "FAIL"))
        for i, why, t in list(zip(ver.failed, ver.failed_requirement, ver.failed_time,
                                  strict=True))[:5]:
            out.summary.append(f"  vehicle {i}: {why} at t = {t:g} s")
    return out


def _write_verification(ver: Verification, out: AnalysisResult, g: str) -> None:
    out.add(f"{g}/n_samples", np.int64(ver.n_samples), "1", "verification vehicles judged")
    out.add(f"{g}/n_failures", np.int64(ver.n_failures), "1",
            "vehicles missing a requirement at some slice")
    out.add(f"{g}/failure_probability_upper", ver.upper, "1",
            "95 % upper Clopper-Pearson bound on the probability of failure")
    out.add(f"{g}/max_failure_probability", ver.max_failure_probability, "1",
            "largest acceptable bound (analyses.margins.max_failure_probability)")
    out.add(f"{g}/pass", bool(ver.ok), "1", "the bound is at most the maximum")
    out.add(f"{g}/failed_samples", np.array(ver.failed, dtype=np.int64), "1",
            "index of each failed vehicle in the verification draws")
    out.add(f"{g}/parameter_names", ver.parameter_names or [""], "1", "dispersed parameter")
    out.add(f"{g}/parameters", ver.parameters, "1",
            "dispersion fractions of each failed vehicle (n_failed, n_parameters)")
    out.add(f"{g}/failed_requirement", ver.failed_requirement or [""], "1",
            "the first requirement each failed vehicle misses, and why")
    out.add(f"{g}/failed_time", ver.failed_time, "s", "the slice where it misses it")
    out.add(f"{g}/n_fallback", np.int64(ver.n_fallback), "1",
            "loops evaluated exactly (ill-conditioned modal form)")


def _fmt(x: float, f: str = ".1f") -> str:
    return "n/a" if not np.isfinite(x) else format(x, f)


def _summary(res: MarginsResult, out: AnalysisResult) -> None:
    nt, nc, nr = res.passed.shape
    out.summary.append(f"margins: {nt} flight slices x {nc} cases from {res.source}; verdict "
                       f"on the {res.verdict_loop} loop, rigid-body margins of the loop with "
                       "its bending modes removed")
    dname = res.requirements.delay_name
    sampled = res.verdict_loop == "sampled"
    for k, row in enumerate(res.evaluations):
        m = row[0].margins_at(res.points[k].mu_alpha, dname, sampled)
        fails = [res.requirements[j][0] for j in range(nr) if not res.passed[k, :, j].all()]
        out.summary.append(
            f"  t = {res.times[k]:7.2f} s ({res.points[k].phase}): aero GM "
            f"{_fmt(m.aero_gain_margin)} dB, rigid GM {_fmt(m.rigid_gain_margin)} dB, PM "
            f"{_fmt(m.phase_margin)} deg, delay {_fmt(m.delay_margin, '.3f')} s, "
            f"{'stable' if m.stable else 'UNSTABLE'}"
            + (f"; fails: {', '.join(fails)}" if fails else "; all requirements met"))
    bad = int((~res.passed.all(axis=2)).sum())
    out.summary.append(f"requirements ({res.verdict_loop} loop): {bad} of {nt * nc} "
                       "slice-cases miss at least one")
    if res.passed_continuous is not None and sampled:
        bad_c = int((~res.passed_continuous.all(axis=2)).sum())
        out.summary.append(f"  (continuous loop, reported beside: {bad_c} of {nt * nc})")
    # pass/fail table: per slice and requirement, how many of the cases fail
    short = {"aero_gain_margin": "aero_GM", "rigid_gain_margin": "rigid_GM",
             "phase_margin": "PM", "delay_margin": "delay", "rigid_delay_margin": "delay"}
    names = [short.get(r[0], r[0].removeprefix("mode:")) for r in res.requirements]
    widths = [max(len(n), len(f"{nc}/{nc}")) + 2 for n in names]
    out.summary.append("  failing cases per slice and requirement:")
    out.summary.append("  " + "t [s]".rjust(7) + "".join(
        n.rjust(w) for n, w in zip(names, widths, strict=True)))
    for k in range(nt):
        cells = []
        for j in range(nr):
            n_bad = int((~res.passed[k, :, j]).sum())
            cells.append(("ok" if n_bad == 0 else f"{n_bad}/{nc}").rjust(widths[j]))
        out.summary.append("  " + f"{res.times[k]:7.2f}" + "".join(cells))
    for line in _requirement_lines(res):
        out.summary.append("  " + line)


def _requirement_lines(res: MarginsResult) -> list[str]:
    """Per requirement one line: met or not, what it demands, the worst value where it is
    and by how much it is missed or met (the shortfall in the requirement's own units)."""
    nt, nc, _ = res.passed.shape
    total = nt * nc
    lines = []

    def at(k: int, c: int) -> str:
        return f"t = {res.times[k]:g} s, case {res.case_names[c]}"

    for j, w in enumerate(worst_cases(res)):
        q = res.requirements[j]
        bad = ~res.passed[:, :, j]
        n_bad = int(bad.sum())
        head = f"{'pass' if not n_bad else 'FAIL'} {q.name}"
        miss = f"; missed in {n_bad} of {total} slice-cases" if n_bad else ""
        if q.name == "stable":
            lines.append(head + (f": closed loop unstable in {n_bad} of {total} slice-cases, "
                                 f"first at {at(w.slice, w.case)}" if n_bad else
                                 f": closed loop stable in all {total} slice-cases"))
            continue
        why = [[res.fail_reasons[k][c][j] if res.fail_reasons else "" for c in range(nc)]
               for k in range(nt)]
        if q.name.startswith("mode:"):
            peak, pm = judged_mode_margins(res, q.name[5:])
            lim_pm = res.requirements.mode_phase_margin_deg
            with np.errstate(invalid="ignore"):
                gain_st = np.isfinite(peak) & (peak <= q.limit)
                phase_st = np.isfinite(peak) & (peak > q.limit) & (peak > 0) & np.isfinite(pm)
            parts = []
            if gain_st.any():
                parts.append(f"gain-stabilised in {int(gain_st.sum())} of {total} (peak "
                             f"at most {q.limit:g} dB: largest {np.max(peak[gain_st]):.2f} dB)")
            if phase_st.any():
                kk, cc = np.unravel_index(np.argmin(np.where(phase_st, pm, np.inf)), pm.shape)
                parts.append(f"phase-stabilised in {int(phase_st.sum())} (peak up to "
                             f"{np.max(peak[phase_st]):+.2f} dB, judged by its phase margin, "
                             f"at least {lim_pm:g} deg: smallest {pm[kk, cc]:.1f} deg at "
                             f"{at(int(kk), int(cc))})")
            if not np.isfinite(peak).any():
                parts.append("absent at every slice")
            text = head + ": " + "; ".join(parts) + miss
            if n_bad:
                kk, cc = np.unravel_index(np.argmax(np.where(bad, np.nan_to_num(
                    peak, nan=-np.inf), -np.inf)), peak.shape)
                text += f", worst at {at(int(kk), int(cc))}: {why[kk][cc]}"
            lines.append(text)
            continue
        u = q.units
        vals = judged_values(res, w.name)
        found = np.isfinite(vals)
        if np.isfinite(w.value):
            gap = shortfall(q, w.value)
            rel = (f"{gap:.3g} {u} below the limit {q.limit:g} {u}" if gap > 0 else
                   f"{-gap:.3g} {u} above the limit {q.limit:g} {u}")
            text = (f"{head} (at least {q.limit:g} {u}): worst {w.value:.4g} {u} at "
                    f"{at(w.slice, w.case)}, {rel}")
        else:
            text = (f"{head} (at least {q.limit:g} {u}): not found at any slice-case" +
                    (" (none needed: the airframe is aerodynamically stable)"
                     if not n_bad else ""))
        lost = [(k, c) for k in range(nt) for c in range(nc)
                if bad[k, c] and not found[k, c]]
        text += miss
        if lost and np.isfinite(w.value):
            k, c = lost[0]
            text += (f"; not found in {len(lost)} of them (first at {at(k, c)}: "
                     f"{why[k][c]})")
        elif lost:
            k, c = lost[0]
            text += f" (first at {at(k, c)}: {why[k][c]})"
        lines.append(text)
    return lines


def violations(result: AnalysisResult) -> int:
    """How many (slice, case) pairs miss a requirement, plus the failed verification
    vehicles when the failure-probability bound exceeds its maximum."""
    res = result.payload
    ver = getattr(res, "verification", None)
    return int((~res.passed.all(axis=2)).sum()) + (0 if ver is None or ver.ok else
                                                   max(ver.n_failures, 1))


def benchmark_loops(n: int, seed: int = 0, pade_order: int = 2,
                    config: str | Path | None = None) -> tuple[F, F, F, F]:
    """``n`` dispersed loops of the shipped launcher at t = 72 s (the flight condition of
    REFERENCES.md, D-PITCH), each with its delay as a Pade state space in series, stacked:
    A (n, k, k), B (n, k, 1), C (n, 1, k), D (n, 1, 1)."""
    import control

    from launcher_cli.config import load_config

    root = Path(__file__).resolve().parents[2]
    loaded = load_config(config or root / "configs" / "launcher.yaml")
    cfg: Config = loaded.config
    v = cfg.vehicle
    assert v is not None
    st = cfg.analyses.margins.model_copy(update={"monte_carlo": n, "seed": seed,
                                                 "vertices": False})
    fp = flight_points(cfg, [Conditions(72.0, 938.0, 45000.0, 2.9)], st.n_modes,
                       st.element_length_m, st.slosh)[0]
    ap = autopilot_at(cfg, fp)
    length = vehicle_length(v)
    mats = []
    for _, vals in design_cases(v, st, loaded.where)[1:]:
        sys = loop(disperse(fp, vals, length), ap)
        num, den = control.pade(sys.delay, pade_order)
        full = control.series(control.ss(control.tf(num, den)), sys.to_control())
        mats.append((np.asarray(full.A), np.asarray(full.B), np.asarray(full.C),
                     np.asarray(full.D)))
    return tuple(np.stack([m[i] for m in mats]) for i in range(4))  # type: ignore[return-value]
