"""Thin Typer commands: parse, call one analysis function, write results, report.

One command per row of :mod:`launcher_cli.registry` (and its aliases), with the options the
row has.  Exit codes (:mod:`launcher_cli.errors`): 0 success, 1 analysis failed
(numerical), 2 bad usage or bad config, 3 a requirement missed with ``--fail-on-violation``
(``RequirementMissed``, after the results are written), 4 ``compare`` found a change
(``ResultsDiffer``), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).  No traceback is
shown unless ``--debug`` (or ``LVDYN_DEBUG=1``) is given; a run's outputs (results file
and plots) are written into a private temporary directory inside the output directory and
renamed into place together at the end, so a failed or interrupted run leaves nothing behind.
"""

from __future__ import annotations

import numbers
import os
import shlex
import sys
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from launcher_cli import __version__
from launcher_cli.cli.runtime import (
    DEBUG,
    WRITING,
    Terminated,
    check_outputs,
    err,
    fail,
    guard,
    out,
    progress_bar,
    usage_line,
    warn_unread,
    write_plain,
)
from launcher_cli.errors import (
    EXIT_CODES,
    ConfigError,
    RequirementMissed,
    ResultsDiffer,
)
from launcher_cli.io.staging import (
    OutputStage,
    check_output_dir,
    check_output_file,
    remove_stale_temporaries,
)
from launcher_cli.registry import ANALYSES, Analysis


def _exit_codes(*extra: int) -> str:
    """The exit codes every command has, and ``extra`` ones (3 a missed requirement, 4
    compare's change), for the help texts."""
    return ("Exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()
                                       if k not in (3, 4) or k in extra)
            + ". Add --debug before the subcommand for a traceback.")


_EXIT_CODES = _exit_codes()

app = typer.Typer(name="lvdyn", no_args_is_help=True, add_completion=False,
                  pretty_exceptions_show_locals=False,
                  help="Design analyses for the flight dynamics and autopilot of small launch "
                       "vehicles. Each subcommand reads one YAML config and writes one HDF5 "
                       "results file and its plots.\n\n" + _EXIT_CODES)


class PlotFormat(str, Enum):
    png = "png"
    pdf = "pdf"
    svg = "svg"


ConfigArg = Annotated[Path, typer.Argument(help="YAML config file", show_default=False)]
# a str, not a Path: Path('') is '.', and an empty --out must be an error, not the cwd
OutOpt = Annotated[str | None, typer.Option("--out", help="output directory "
                                            r"\[default: results/<config stem>]",
                                            show_default=False)]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="override a config value: "
                                                  "KEY=VALUE by dotted path (repeatable)")]
NoPlotsOpt = Annotated[bool, typer.Option("--no-plots", help="write no plots")]
FmtOpt = Annotated[PlotFormat, typer.Option("--plot-format", help="plot file format")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar, no summary")]


def _version(value: bool) -> None:
    if value:
        out.print(f"lvdyn {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version,
                                                is_eager=True, help="print the version")]
          = False,
          debug: Annotated[bool, typer.Option("--debug", help="show the Python traceback of "
                                              "an error (also LVDYN_DEBUG=1)")] = False
          ) -> None:
    """lvdyn: launch-vehicle dynamics and autopilot design analyses."""
    if debug:
        DEBUG["on"] = True


def _run(sub: str, config: Path, out_dir: str | Path | None, sets: list[str] | None,
         no_plots: bool, fmt: PlotFormat, quiet: bool,
         runner: Callable[..., Any], plotter: Callable[..., list[Path]] | None) -> Any:
    """Check the output directory, load the config, run, then write the results file and
    the plots into a private stage and rename them into place together."""
    with guard():
        from launcher_cli.config import load_config

        if out_dir is not None and not str(out_dir).strip():
            raise ConfigError("--out '': the output directory is empty (give a directory, "
                              "e.g. --out results/run1, or leave --out out for "
                              "results/<config stem>)")
        target = Path(out_dir) if out_dir is not None else Path("results") / Path(config).stem
        check_output_dir(target)
        check_outputs(target, [f"{sub}.h5", "filters.yaml"], [f"{sub}_"])
        WRITING["to"] = target
        loaded = load_config(config, sets or [])
        warn_unread(loaded)
        with OutputStage(target, sub) as stage:
            with progress_bar(quiet) as step:
                result = runner(loaded, progress=step)
            from launcher_cli.io.h5 import write_results

            command = "lvdyn " + " ".join(shlex.quote(a) for a in sys.argv[1:])
            write_results(result, stage.dir, loaded.resolved_yaml(), command)
            if not (no_plots or plotter is None):
                plotter(result.payload, stage.dir, fmt.value)
            written = stage.commit()
    if not quiet:
        for line in result.summary:
            out.print(line, markup=False)
        for p in written:
            out.print(f"wrote {p}", markup=False)
    return result


#: most samples of a campaign (as analyses.margins.monte_carlo): each is a full analysis
MAX_MONTE_CARLO = 100_000
#: a seed of numpy's SeedSequence and scipy's RandomState (config.schema.MAX_SEED)
MAX_SEED = 2**32 - 1
#: most local worker processes of a campaign (each one a Python process with the models)
MAX_WORKERS = 256
#: most --verify vehicles (as analyses.margins.verify)
MAX_VERIFY = 1_000_000
McOpt = Annotated[int | None, typer.Option(
    "--monte-carlo", min=1, max=MAX_MONTE_CARLO, help="run a Monte Carlo campaign of N "
    "dispersed samples into OUT/<name>_campaign.h5, N at most 100,000 (docs/campaigns.md)",
    show_default=False)]


def _seed(value: int) -> int:
    """A campaign's ``--seed``: refused (exit 2) before the plan unless 0 .. 2**32 - 1."""
    if not 0 <= value <= MAX_SEED:
        raise ConfigError(f"--seed {value}: a seed is an integer from 0 to {MAX_SEED:,} "
                          "(2^32 - 1; numpy's SeedSequence takes no negative seed)")
    return value
WorkersOpt = Annotated[int | None, typer.Option(
    "--workers", min=1, max=MAX_WORKERS, help="campaign: Dask LocalCluster processes, at "
    r"most 256; 1 runs serially in this process \[default: the machine's cores]",
    show_default=False)]
SchedulerOpt = Annotated[str | None, typer.Option(
    "--scheduler", help="campaign: submit to the Dask scheduler at ADDRESS "
    "(e.g. tcp://host:8786)", show_default=False)]
ResumeOpt = Annotated[bool, typer.Option(
    "--resume", help="campaign: continue OUT/<name>_campaign.partial.h5, computing only "
    "the missing samples")]
ChunkOpt = Annotated[int | None, typer.Option(
    "--chunk", min=1, help=r"campaign: samples per task \[default: about 4 tasks per "
    "worker, at most 32]", show_default=False)]


def _campaign_flags_need_monte_carlo(workers: int | None, scheduler: str | None,
                                     resume: bool, chunk: int | None) -> None:
    """The campaign options mean nothing without --monte-carlo: bad input (exit 2), not a
    silently ignored flag."""
    given = [f for f, v in (("--workers", workers), ("--scheduler", scheduler),
                            ("--resume", resume or None), ("--chunk", chunk)) if v is not None]
    if given:
        err.print(f"config error: {', '.join(given)} need --monte-carlo N (a campaign)",
                  markup=False)
        raise typer.Exit(2)


def _campaign(sub: str, config: Path, out_dir: str | None, sets: list[str] | None,
              no_plots: bool, fmt: PlotFormat, quiet: bool, planner: Callable[..., Any],
              workers: int | None, scheduler: str | None, resume: bool,
              chunk: int | None) -> Any:
    """Load, plan and run a campaign into OUT (incremental file, renamed into place when
    finished), then plot and summarise; exit 1 after writing everything when a sample
    failed, 130/143 on an interruption (the partial file is kept for --resume)."""
    with guard():
        from launcher_cli.config import load_config
        from launcher_cli.io.campaign_h5 import campaign_paths, campaign_store
        from launcher_cli.model.campaign import run_campaign

        if out_dir is not None and not str(out_dir).strip():
            raise ConfigError("--out '': the output directory is empty")
        target = Path(out_dir) if out_dir is not None else Path("results") / Path(config).stem
        check_output_dir(target)
        final, partial = campaign_paths(target, sub)
        check_outputs(target, [final.name, partial.name], [f"{sub}_campaign_"])
        if target.is_dir():
            remove_stale_temporaries(target)      # stages of killed runs
        WRITING["to"] = target
        loaded = load_config(config, sets or [])
        warn_unread(loaded)
        command = "lvdyn " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        try:
            with progress_bar(quiet) as step:
                plan = planner(loaded, step)
                store = campaign_store(target, plan, loaded.resolved_yaml(), command, resume)
                outcome = run_campaign(plan, store, workers, scheduler, chunk, step)
        except (KeyboardInterrupt, Terminated) as exc:
            code = 130 if isinstance(exc, KeyboardInterrupt) else 143
            if partial.exists():
                err.print(f"{'interrupted' if code == 130 else 'terminated'}: the samples "
                          f"done are kept in {partial}; --resume continues", markup=False)
            else:
                err.print(f"{'interrupted' if code == 130 else 'terminated'}: no output "
                          "written", markup=False)
            raise typer.Exit(code) from None
        written = [outcome.path]
        if not no_plots:
            from launcher_cli.io.campaign_plots import plot_campaign

            written += plot_campaign(outcome, target, fmt.value)
    if not quiet:
        from launcher_cli.model.campaign import summary_lines

        for line in summary_lines(outcome.plan, outcome.stats):
            out.print(line, markup=False)
        for p in written:
            out.print(f"wrote {p}", markup=False)
    if outcome.n_failed:
        for i, msg in outcome.errors[:5]:
            err.print(f"analysis failed: sample {i}: {msg}", markup=False)
        err.print(f"{outcome.n_failed} of {outcome.plan.n} samples failed (all recorded in "
                  f"{outcome.path}: /campaign/status, /campaign/error)", markup=False)
        raise typer.Exit(1)
    return outcome


@app.command(epilog="Example: lvdyn validate configs/launcher.yaml --set "
                    "analyses.modes.n_modes=6 > resolved.yaml\n\n" + _EXIT_CODES)
def validate(config: ConfigArg, sets: SetOpt = None) -> None:
    """Check a config and print it resolved, with every default filled in.

    Runs every check a run makes before computing: the schema, the physical checks across
    fields, and the checks of each analysis whose section the config names (expressions,
    matrix shapes, mesh size, ...)."""
    with guard():
        from launcher_cli.config import load_config

        loaded = load_config(config, sets or [])
        _preflight(loaded)
        warn_unread(loaded)
        write_plain(loaded.resolved_yaml())


def _preflight(loaded: Any) -> None:
    """The pre-computation checks (``check(loaded)``) of every analysis whose config
    section (``analyses.<section>``) the config file names with something other than its
    defaults.  A section at its defaults is checked when its command runs: the resolved
    config (this command's output) writes every section out, and must validate again
    exactly as the config it came from."""
    from launcher_cli.registry import ANALYSES, resolve

    for a in ANALYSES:
        if a.check is None or ("analyses", a.section) not in loaded.locations:
            continue
        section = getattr(loaded.config.analyses, a.section, None)
        if section is None:
            continue
        try:
            if section == type(section)():      # at its defaults: not asked for
                continue
        except (TypeError, ValueError):        # a section without defaults: always named
            pass
        resolve(a.check)(loaded)


@app.command(epilog="Example: lvdyn show results/launcher/modes.h5\n\n" + _EXIT_CODES)
def show(results: Annotated[Path, typer.Argument(help="an lvdyn .h5 results file")]) -> None:
    """Print what a results file holds: groups, datasets, shapes, units, provenance."""
    with guard():
        from launcher_cli.io.h5 import describe

        write_plain(describe(results))


def _lazy(dotted: str) -> Callable[..., Any]:
    """The function a registry path names, imported on first call: a config or
    output-directory error is reported before the analysis and plotting libraries are even
    imported."""

    def call(*args: Any, **kw: Any) -> Any:
        from launcher_cli.registry import resolve

        return resolve(dotted)(*args, **kw)

    return call


def _epilog(a: Analysis) -> str:
    """Help epilog of an analysis command: an example, its config section, its outputs,
    the exit codes."""
    example = f"Example: lvdyn {a.name} configs/launcher.yaml --out results/run1"
    if a.trajectory:
        example += " --trajectory results/launcher/trajectory.h5"
    if a.requirements:
        example += " --fail-on-violation"
    text = (f"{example} --set analyses.{a.section}.KEY=VALUE\n\n"
            f"Config section: analyses.{a.section} (see {a.doc}); check a config with "
            f"'lvdyn validate CONFIG.yaml'.\n\n"
            f"Writes OUT/{a.results_file} and plots OUT/{a.name}_<what>.<format>, all or "
            "nothing.")
    if a.campaign:
        text += (f" With --monte-carlo N: OUT/{a.name}_campaign.h5 (docs/campaigns.md), "
                 "kept as OUT/" + a.name + "_campaign.partial.h5 for --resume when "
                 "interrupted.")
    if a.requirements:
        text += ("\n\nRequirements: a missed one exits 3 with --fail-on-violation, after "
                 "the results are written; without it the run exits 0 and the results file "
                 "and the report hold the verdicts.")
    return text + "\n\n" + _exit_codes(3 if a.requirements else 0)

TrajectoryOpt = Annotated[Path | None, typer.Option(
    "--trajectory", help="take the flight points from this trajectory results file (same "
    "vehicle and mission) instead of flying the ascent", show_default=False)]
FailOpt = Annotated[bool, typer.Option(
    "--fail-on-violation", help="exit 3 when a requirement is missed (after writing the "
    "results)")]
VerifyOpt = Annotated[int | None, typer.Option(
    "--verify", min=0, max=MAX_VERIFY, help="judge N vehicles (at most 1,000,000) drawn "
    "from the dispersions at every slice "
    "(analyses.margins.verify; with --fail-on-violation exit 3 when the failure-probability "
    "bound exceeds analyses.margins.max_failure_probability)", show_default=False)]
AllowOpt = Annotated[bool, typer.Option(
    "--allow-infeasible", hidden=True, help="no effect: a missed requirement exits 0 unless "
    "--fail-on-violation (kept for old scripts)")]


def _seed_opt(section: str) -> Any:
    return Annotated[int | None, typer.Option(
        "--seed", help=f"seed of the campaign (with --monte-carlo); without it, "
        f"analyses.{section}.seed where that section has one \\[default: "
        f"analyses.{section}.seed, else 0]", show_default=False)]


def _section_has_seed(section: str) -> bool:
    """Whether the settings of ``analyses.<section>`` have a ``seed`` field."""
    from launcher_cli.config.schema import Analyses

    ann = Analyses.model_fields[section].annotation
    return any("seed" in getattr(c, "model_fields", {})
               for c in (getattr(ann, "__args__", None) or (ann,)))


def _normalised_misses(missed: Any) -> list[str]:
    """A requirements function's answer as lines: a list of lines, or a number of misses."""
    if isinstance(missed, numbers.Integral):
        return [f"{int(missed)} slice-case(s) miss a requirement"] if missed else []
    return [str(m) for m in missed]


def _fail_on_misses(a: Analysis, misses: list[str], fail: bool, quiet: bool) -> None:
    """The one rule for a missed requirement: with ``--fail-on-violation``,
    :class:`RequirementMissed` (exit 3, the results already written); without, exit 0 and
    a note on stderr."""
    if not misses:
        return
    if fail:
        with guard():
            raise RequirementMissed([*misses, f"(results written; {a.name} without "
                                               "--fail-on-violation exits 0)"])
    if not quiet:
        hint = "; --fail-on-violation exits 3" if a.requirements else ""   # its option
        err.print(f"note: {len(misses)} requirement verdict(s) failed ({misses[0]}"
                  f"{', ...' if len(misses) > 1 else ''}){hint}", markup=False)


def _campaign_misses(outcome: Any) -> list[str]:
    """The requirements some samples of a campaign missed (campaigns whose statistics have
    requirement probabilities)."""
    st = outcome.stats
    if "requirement_names" not in st:
        return []
    return [f"{name}: met by {int(n_met)} of {int(st['n_ok'][0])} samples"
            for name, n_met in zip(st["requirement_names"][0], st["n_met"][0], strict=True)
            if n_met < st["n_ok"][0]]


def _analysis_command(a: Analysis) -> Callable[..., None]:
    """The Typer command of one registry row: the common options, plus ``--trajectory``,
    the campaign options and ``--fail-on-violation`` where the row has them."""
    seed_in_section = None

    def command(config: Path, out_dir: str | None = None, sets: list[str] | None = None,
                trajectory: Path | None = None, monte_carlo: int | None = None,
                seed: int | None = None, workers: int | None = None,
                scheduler: str | None = None, resume: bool = False, chunk: int | None = None,
                fail_on_violation: bool = False, allow_infeasible: bool = False,
                verify: int | None = None,
                no_plots: bool = False, plot_format: PlotFormat = PlotFormat.png,
                quiet: bool = False) -> None:
        nonlocal seed_in_section
        extra = list(sets or [])
        if seed is not None and seed_in_section is None:
            seed_in_section = _section_has_seed(a.section)
        if monte_carlo is not None:
            plan_fn = _lazy(a.campaign or "")

            def plan(loaded: Any, step: Any) -> Any:
                import inspect

                from launcher_cli.registry import resolve

                s = seed
                if s is None:
                    st = getattr(loaded.config.analyses, a.section, None)
                    s = getattr(st, "seed", 0) if st is not None else 0
                params = inspect.signature(resolve(a.campaign or "")).parameters
                kw: dict[str, Any] = {}
                if "trajectory" in params:
                    kw["trajectory"] = trajectory
                if "progress" in params:
                    kw["progress"] = step
                return plan_fn(loaded, monte_carlo, _seed(s), **kw)

            outcome = _campaign(a.name, config, out_dir, extra, no_plots, plot_format,
                                quiet, plan, workers, scheduler, resume, chunk)
            _fail_on_misses(a, _campaign_misses(outcome), fail_on_violation, quiet)
            return
        _campaign_flags_need_monte_carlo(workers, scheduler, resume, chunk)
        if seed is not None:
            if not seed_in_section:
                err.print(f"config error: --seed is the campaign seed of {a.name}: it needs "
                          "--monte-carlo N", markup=False)
                raise typer.Exit(2)
            extra.append(f"analyses.{a.section}.seed={seed}")
        if verify is not None:
            extra.append(f"analyses.{a.section}.verify={verify}")
        analysis = _lazy(a.run)

        def runner(loaded: Any, progress: Any = None) -> Any:
            if a.trajectory:
                return analysis(loaded, progress, trajectory=trajectory)
            return analysis(loaded, progress)

        result = _run(a.name, config, out_dir, extra, no_plots, plot_format, quiet, runner,
                      _lazy(a.plot))
        if a.requirements:
            _fail_on_misses(a, _normalised_misses(_lazy(a.requirements)(result)),
                            fail_on_violation, quiet)

    import inspect

    options: list[tuple[str, Any, Any]] = [
        ("config", ConfigArg, inspect.Parameter.empty), ("out_dir", OutOpt, None),
        ("sets", SetOpt, None)]
    if a.trajectory:
        options.append(("trajectory", TrajectoryOpt, None))
    if a.campaign:
        options += [("monte_carlo", McOpt, None), ("seed", _seed_opt(a.section), None),
                    ("workers", WorkersOpt, None), ("scheduler", SchedulerOpt, None),
                    ("resume", ResumeOpt, False), ("chunk", ChunkOpt, None)]
    if a.requirements:
        options.append(("fail_on_violation", FailOpt, False))
        if a.name == "filter-opt":          # its former opt-out, now the default
            options.append(("allow_infeasible", AllowOpt, False))
        if a.name == "margins":             # the out-of-sample verdict
            options.append(("verify", VerifyOpt, None))
    options += [("no_plots", NoPlotsOpt, False), ("plot_format", FmtOpt, PlotFormat.png),
                ("quiet", QuietOpt, False)]

    def cli(**kw: Any) -> None:
        command(**kw)

    cli.__signature__ = inspect.Signature([  # type: ignore[attr-defined]
        inspect.Parameter(n, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=d, annotation=t)
        for n, t, d in options])
    cli.__annotations__ = {n: t for n, t, _ in options}
    cli.__doc__ = a.help
    return cli


for _a in ANALYSES:
    for _cmd in (_a.name, *_a.aliases):
        app.command(_cmd, help=_a.help if _cmd == _a.name else f"Alias of {_a.name}.",
                    epilog=_epilog(_a))(_analysis_command(_a))


@app.command()
def report(results: Annotated[Path, typer.Argument(help="results directory", show_default=False)],
           out_file: Annotated[Path | None, typer.Option(
               "--out", help="HTML file [default: RESULTS/report/index.html]")] = None,
           summary: Annotated[Path | None, typer.Option(
               "--summary", help="also write the key numbers and verdicts as JSON")] = None,
           ) -> None:
    """One self-contained HTML page from the results files under a directory (nothing is
    recomputed): verdicts first, then a section per analysis."""
    with guard():
        from launcher_cli.io.report import write_report

        page_path = out_file if out_file is not None else results / "report" / "index.html"
        check_output_file(page_path, "--out")
        if summary is not None:
            check_output_file(summary, "--summary")
        WRITING["to"] = page_path
        page, summ = write_report(results, out_file, summary)
    for line in summ.get("failures", []):
        err.print(f"report: {line}", markup=False)
    out.print(f"{summ['n_passed']} requirement(s) met, {summ['n_failed']} not met; "
              f"not run: {', '.join(summ['not_run']) or 'none'}")
    out.print(f"wrote {page}" + (f" and {summary}" if summary else ""))


@app.command(epilog=_exit_codes(4))
def compare(a: Annotated[Path, typer.Argument(help="results directory (or .h5) A",
                                              show_default=False)],
            b: Annotated[Path, typer.Argument(help="results directory (or .h5) B",
                                              show_default=False)],
            rtol: Annotated[float, typer.Option(help="relative tolerance")] = 1e-6,
            atol: Annotated[float, typer.Option(help="absolute tolerance")] = 1e-9,
            as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout")] = False,
            ) -> None:
    """Compare every dataset of the results files present in both A and B. Exit 0 when
    nothing changed beyond |b - a| <= atol + rtol |a|, 4 when something did."""
    with guard():
        from launcher_cli.io.compare import compare_runs, render_comparison

        cmp = compare_runs(a, b, rtol, atol)
    render_comparison(cmp, out, as_json)
    if cmp.changed:                         # the table (or the JSON) named the changes
        if as_json:                         # stdout is the JSON document alone
            raise typer.Exit(ResultsDiffer.exit_code)
        raise fail(ResultsDiffer(f"{len(cmp.changes)} change(s) beyond tolerance"))


def main() -> None:
    """Console entry point.  A usage error (click's: a bad option value, an unknown option
    or command, a missing argument) is one line, exit 2, like every other bad input.  After a
    Ctrl-C, exit with 130 at once: a KeyboardInterrupt that arrived inside an extension
    module's import makes CPython re-raise SIGINT at shutdown (exit -2) even though lvdyn
    handled it and cleaned up."""
    # typer's own copy of click's exceptions, reached through the one it exports
    bases: dict[str, Any] = {c.__name__: c for c in typer.BadParameter.__mro__}
    usage_error, click_exception = bases["UsageError"], bases["ClickException"]
    try:
        try:
            rv = app(standalone_mode=False)
        except usage_error as exc:
            if type(exc).__name__ == "NoArgsIsHelpError":   # bare 'lvdyn': the help
                exc.show()
                raise SystemExit(exc.exit_code) from None
            err.print(usage_line(exc), markup=False)
            raise SystemExit(2) from None
        except click_exception as exc:
            err.print(f"error: {' '.join(exc.format_message().split())}", markup=False)
            raise SystemExit(exc.exit_code) from None
        except typer.Abort:
            err.print("interrupted: no output written", markup=False)
            raise SystemExit(130) from None
        raise SystemExit(rv if isinstance(rv, int) else 0)
    except SystemExit as exc:
        if exc.code == 130:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        raise
