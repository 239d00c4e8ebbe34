"""Thin Typer commands: parse, call one analysis function, write results, report.

Exit codes: 0 success, 1 analysis failed (numerical), 2 bad usage or bad config, 130
interrupted (Ctrl-C), 143 terminated (SIGTERM).  No traceback is shown unless ``--debug``
(or ``LVDYN_DEBUG=1``) is given; a run's outputs (results file and plots) are written into a
private temporary directory inside the output directory and renamed into place together at
the end, so a failed or interrupted run leaves nothing behind.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from launcher_cli import __version__
from launcher_cli.errors import ConfigError, LvdynError, disk_error
from launcher_cli.io.staging import (
    OutputStage,
    check_output_dir,
    check_output_file,
    remove_stale_temporaries,
)

_EXIT_CODES = ("Exit codes: 0 success; 1 the analysis failed numerically; 2 bad usage, bad "
               "config or bad output directory; 130 interrupted (Ctrl-C); 143 terminated. "
               "Add --debug before the subcommand for a traceback.")

app = typer.Typer(name="lvdyn", no_args_is_help=True, add_completion=False,
                  pretty_exceptions_show_locals=False,
                  help="Design analyses for the flight dynamics and autopilot of small launch "
                       "vehicles. Each subcommand reads one YAML config and writes one HDF5 "
                       "results file and its plots.\n\n" + _EXIT_CODES)
# soft_wrap: never wrap long lines (piped output must read back, e.g. validate > r.yaml)
err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)
_DEBUG = {"on": os.environ.get("LVDYN_DEBUG", "") not in ("", "0")}
# where the running command writes: named by a disk error whose exception has no path
_WRITING: dict[str, Path | None] = {"to": None}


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
        _DEBUG["on"] = True


def _fail(exc: LvdynError) -> typer.Exit:
    kind = "config error" if exc.exit_code == 2 else "analysis failed"
    for line in str(exc).splitlines():
        err.print(f"[bold red]{kind}:[/] {_esc(line)}", markup=True)
    return typer.Exit(exc.exit_code)


def _warn_unread(loaded: Any) -> None:
    from launcher_cli.config.usage import unread_warnings

    for line in unread_warnings(loaded.locations, loaded.config):
        err.print(f"warning: {line}", markup=False, soft_wrap=True)


def _esc(text: str) -> str:
    from rich.markup import escape

    return escape(text)


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the output stage is cleaned up."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def _show_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A Python warning as one line, without the source path and line of the library that
    raised it (those are for --debug)."""
    text = " ".join(str(message).split())
    err.print(f"warning: {text} ({category.__name__})", markup=False)


@contextmanager
def _guard() -> Iterator[None]:
    """Map every failure to one message and an exit code; a traceback only with --debug.
    Python warnings (numpy's RuntimeWarning, ...) are one line each, once per message."""
    import warnings

    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:          # not the main thread (embedded use): leave SIGTERM alone
        previous = None
    shown = warnings.showwarning
    if not _DEBUG["on"]:
        warnings.showwarning = _show_warning
    try:
        yield
    except typer.Exit:
        raise
    except LvdynError as exc:
        if _DEBUG["on"]:
            raise
        raise _fail(exc) from None
    except KeyboardInterrupt:
        err.print("interrupted: no output written")
        raise typer.Exit(130) from None
    except _Terminated:
        err.print("terminated: no output written")
        raise typer.Exit(143) from None
    except MemoryError:
        if _DEBUG["on"]:
            raise
        err.print("[bold red]analysis failed:[/] out of memory (reduce the problem size: "
                  "finer meshes, grids and more cases need more memory)", markup=True)
        raise typer.Exit(1) from None
    except OSError as exc:
        if _DEBUG["on"]:
            raise
        disk = disk_error(exc)
        if disk is None:
            raise _internal(exc) from None
        why, path = disk
        where = _public_path(path) if path else None
        where = where or (str(_WRITING["to"]) if _WRITING["to"] is not None else "the output")
        err.print(f"[bold red]analysis failed:[/] {_esc(where)}: cannot write ({why})",
                  markup=True)
        raise typer.Exit(1) from None
    except Exception as exc:
        if _DEBUG["on"]:
            raise
        raise _internal(exc) from None
    finally:
        warnings.showwarning = shown
        _WRITING["to"] = None
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


_TEMP_NAME = re.compile(r"^\.(.+)\.\d+-[0-9a-f]{8}\.tmp$")


def _public_path(path: str) -> str:
    """The final path of a file being written under a temporary name (``unique_temp_name``)
    inside a private stage: ``OUT/.modes.<pid>-<hex>.tmp/.modes.h5.<pid>-<hex>.tmp`` is
    ``OUT/modes.h5``."""
    parts = list(Path(path).parts)
    if not parts:
        return path
    m = _TEMP_NAME.match(parts[-1])
    if m:
        parts[-1] = m.group(1)
    kept = [p for p in parts[:-1] if not _TEMP_NAME.match(p)] + parts[-1:]
    return str(Path(*kept))


def _internal(exc: BaseException) -> typer.Exit:
    """An exception lvdyn did not expect: one line saying it is a bug."""
    msg = " ".join(str(exc).split()) or "(no message)"
    err.print(f"[bold red]internal error:[/] {type(exc).__name__}: {_esc(msg)} (this is "
              "a bug in lvdyn; run 'lvdyn --debug ...' for the traceback and report it)",
              markup=True)
    return typer.Exit(1)


def _check_outputs(target: Path, names: list[str], prefixes: list[str]) -> None:
    """Before any work: refuse the run's output files ``target/NAME`` and ``target/PREFIX*``
    that exist and are not regular files, or are symbolic links (``check_output_file``)."""
    paths = {target / n for n in names}
    if target.is_dir():
        for prefix in prefixes:
            paths.update(p for p in target.glob(f"{prefix}*")
                         if p.is_symlink() or not p.is_dir())
    for p in sorted(paths):
        check_output_file(p, "--out: output")


@contextmanager
def _progress(quiet: bool) -> Iterator[Callable[[int, int, str], None] | None]:
    if quiet or not sys.stdout.isatty():
        yield None
        return
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task("working", total=None)

        def step(done: int, total: int, what: str) -> None:
            bar.update(task, completed=done, total=total, description=what)

        yield step


def _run(sub: str, config: Path, out_dir: str | Path | None, sets: list[str] | None,
         no_plots: bool, fmt: PlotFormat, quiet: bool,
         runner: Callable[..., Any], plotter: Callable[..., list[Path]] | None) -> Any:
    """Check the output directory, load the config, run, then write the results file and
    the plots into a private stage and rename them into place together."""
    with _guard():
        from launcher_cli.config import load_config

        if out_dir is not None and not str(out_dir).strip():
            raise ConfigError("--out '': the output directory is empty (give a directory, "
                              "e.g. --out results/run1, or leave --out out for "
                              "results/<config stem>)")
        target = Path(out_dir) if out_dir is not None else Path("results") / Path(config).stem
        check_output_dir(target)
        _check_outputs(target, [f"{sub}.h5", "filters.yaml"], [f"{sub}_"])
        _WRITING["to"] = target
        loaded = load_config(config, sets or [])
        _warn_unread(loaded)
        with OutputStage(target, sub) as stage:
            with _progress(quiet) as step:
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


def _write_plain(text: str) -> None:
    """Plain text to stdout: no markup, no wrapping (it must read back when piped)."""
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    sys.stdout.flush()


#: most samples of a campaign (as analyses.margins.monte_carlo): each is a full analysis
MAX_MONTE_CARLO = 100_000
#: a seed of numpy's SeedSequence and scipy's RandomState (config.schema.MAX_SEED)
MAX_SEED = 2**32 - 1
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
    "--workers", min=1, help="campaign: Dask LocalCluster processes; 1 runs serially in "
    r"this process \[default: the machine's cores]", show_default=False)]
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
    with _guard():
        from launcher_cli.config import load_config
        from launcher_cli.io.campaign_h5 import campaign_paths, campaign_store
        from launcher_cli.model.campaign import run_campaign

        if out_dir is not None and not str(out_dir).strip():
            raise ConfigError("--out '': the output directory is empty")
        target = Path(out_dir) if out_dir is not None else Path("results") / Path(config).stem
        check_output_dir(target)
        final, partial = campaign_paths(target, sub)
        _check_outputs(target, [final.name, partial.name], [f"{sub}_campaign_"])
        if target.is_dir():
            remove_stale_temporaries(target)      # stages of killed runs
        _WRITING["to"] = target
        loaded = load_config(config, sets or [])
        _warn_unread(loaded)
        command = "lvdyn " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        try:
            with _progress(quiet) as step:
                plan = planner(loaded, step)
                store = campaign_store(target, plan, loaded.resolved_yaml(), command, resume)
                outcome = run_campaign(plan, store, workers, scheduler, chunk, step)
        except (KeyboardInterrupt, _Terminated) as exc:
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
    with _guard():
        from launcher_cli.config import load_config

        loaded = load_config(config, sets or [])
        _preflight(loaded)
        _warn_unread(loaded)
        _write_plain(loaded.resolved_yaml())


def _preflight(loaded: Any) -> None:
    """The pre-computation checks (``check(loaded)``) of every analysis module whose config
    section (``analyses.<module>``) the config file names with something other than its
    defaults.  A section at its defaults is checked when its command runs: the resolved
    config (this command's output) writes every section out, and must validate again
    exactly as the config it came from."""
    import importlib

    seen = set()
    for module in [a[2] for a in _ANALYSES] + ["sdre_fos", "margins"]:
        if module in seen or ("analyses", module) not in loaded.locations:
            continue
        section = getattr(loaded.config.analyses, module, None)
        if section is None:
            continue
        try:
            if section == type(section)():      # at its defaults: not asked for
                continue
        except (TypeError, ValueError):        # a section without defaults: always named
            pass
        seen.add(module)
        check = getattr(importlib.import_module(f"launcher_cli.analyses.{module}"), "check",
                        None)
        if check is not None:
            check(loaded)


@app.command(epilog="Example: lvdyn show results/launcher/modes.h5\n\n" + _EXIT_CODES)
def show(results: Annotated[Path, typer.Argument(help="an lvdyn .h5 results file")]) -> None:
    """Print what a results file holds: groups, datasets, shapes, units, provenance."""
    with _guard():
        from launcher_cli.io.h5 import describe

        _write_plain(describe(results))


def _lazy(module: str, name: str) -> Callable[..., Any]:
    """``module.name``, imported on first call: a config or output-directory error is
    reported before the analysis and plotting libraries are even imported."""

    def call(*args: Any, **kw: Any) -> Any:
        import importlib

        return getattr(importlib.import_module(module), name)(*args, **kw)

    return call


class _lazy_module:  # noqa: N801 - used like a module
    """A module imported on first attribute access (config errors come before the
    heavy imports)."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        import importlib

        return getattr(importlib.import_module(self._name), attr)


def _analysis_command(sub: str, module: str, plots: str, plotter: str,
                      infeasible: bool = False):
    """A Typer command for an analysis: ``launcher_cli.analyses.<module>.run`` and
    ``launcher_cli.io.<plots>.<plotter>`` (imported on call, to keep start-up light).
    ``infeasible``: the command takes ``--allow-infeasible`` and otherwise exits 1 (after
    writing its results) when the module's ``infeasible(result)`` lists missed requirements,
    and takes ``--trajectory FILE`` (the flight points from that trajectory results file, the
    module's ``run(..., trajectory=FILE)``) instead of flying the ascent again."""

    def command(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
                no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
                quiet: QuietOpt = False, allow_infeasible: bool = True,
                trajectory: Path | None = None) -> None:
        analysis = _lazy(f"launcher_cli.analyses.{module}", "run")

        def run(loaded: Any, progress: Any = None) -> Any:
            if trajectory is None:
                return analysis(loaded, progress)
            return analysis(loaded, progress, trajectory=trajectory)

        plot = _lazy(f"launcher_cli.io.{plots}", plotter)
        result = _run(sub, config, out_dir, sets, no_plots, plot_format, quiet, run, plot)
        misses = _lazy(f"launcher_cli.analyses.{module}", "infeasible")(result) \
            if infeasible else []
        if misses and not allow_infeasible:
            for line in misses:
                err.print(f"analysis failed: requirement missed: {line}", markup=False,
                          soft_wrap=True)
            err.print("(results written; --allow-infeasible exits 0)", markup=False)
            raise typer.Exit(1)

    if not infeasible:
        def plain(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
                  no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
                  quiet: QuietOpt = False) -> None:
            command(config, out_dir, sets, no_plots, plot_format, quiet)
        return plain

    def gated(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
              trajectory: Annotated[Path | None, typer.Option(
                  "--trajectory", help="take the flight points from this trajectory results "
                  "file (same vehicle and mission) instead of flying the ascent")] = None,
              allow_infeasible: Annotated[bool, typer.Option(
                  "--allow-infeasible", help="exit 0 even when the best design misses a "
                  "requirement")] = False,
              no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
              quiet: QuietOpt = False) -> None:
        command(config, out_dir, sets, no_plots, plot_format, quiet, allow_infeasible,
                trajectory)
    return gated


def _epilog(name: str, sub: str, module: str) -> str:
    """Help epilog of an analysis command: an example, its config section, its outputs,
    the exit codes."""
    return (f"Example: lvdyn {name} configs/launcher.yaml --out results/run1 --set "
            f"analyses.{module}.KEY=VALUE\n\n"
            f"Config section: analyses.{module} (see docs/"
            f"{ {'hopf': 'hopf-locus'}.get(name, name)}.md); check a "
            f"config with 'lvdyn validate CONFIG.yaml'.\n\n"
            f"Writes OUT/{sub}.h5 and plots OUT/{sub}_<what>.<format>, all or nothing.\n\n"
            + _EXIT_CODES)


# (command name, results name, analysis module, plot module, plot function, help)
_ANALYSES = [
    ("modes", "modes", "modes", "modes_plots", "plot_modes",
     "Free-free bending modes of the vehicle at flight-time slices."),
    ("hopf-locus", "hopf", "hopf", "hopf_plots", "plot_hopf",
     "Slosh-vehicle stability: Hopf locus over the two tanks' fill, drain-out paths."),
    ("hopf", "hopf", "hopf", "hopf_plots", "plot_hopf", "Alias of hopf-locus."),
    ("trajectory", "trajectory", "trajectory", "trajectory_plots", "plot_trajectory",
     "6-DOF ascent to orbit and the flight conditions the other analyses use."),
    ("filter-opt", "filter_opt", "filter_opt", "filter_opt_plots", "plot_filter_opt",
     "Bending filters by constrained optimisation over every flight slice and dispersion "
     "(exit 1 when the best design misses a requirement, unless --allow-infeasible).", True),
]
for _name, _sub, _module, _plots, _plotter, _help, *_gate in _ANALYSES:
    if _name != "trajectory":          # below: with the campaign options
        app.command(_name, help=_help, epilog=_epilog(_name, _sub, _module))(
            _analysis_command(_sub, _module, _plots, _plotter, *_gate))


@app.command("trajectory", epilog=_epilog("trajectory", "trajectory", "trajectory"))
def trajectory(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
               monte_carlo: McOpt = None,
               seed: Annotated[int, typer.Option("--seed", help="campaign seed")] = 0,
               workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
               resume: ResumeOpt = False, chunk: ChunkOpt = None,
               no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
               quiet: QuietOpt = False) -> None:
    """6-DOF ascent to orbit and the flight conditions the other analyses use; with
    --monte-carlo N, N dispersed ascents (mission.dispersions)."""
    if monte_carlo is None:
        _campaign_flags_need_monte_carlo(workers, scheduler, resume, chunk)
        _analysis_command("trajectory", "trajectory", "trajectory_plots", "plot_trajectory")(
            config, out_dir, sets, no_plots, plot_format, quiet)
        return
    cases = _lazy_module("launcher_cli.analyses.campaign_cases")
    _campaign("trajectory", config, out_dir, sets, no_plots, plot_format, quiet,
              lambda loaded, step: cases.trajectory_plan(loaded, monte_carlo, _seed(seed)),
              workers, scheduler, resume, chunk)


@app.command("sdre-fos-sim", epilog=_epilog("sdre-fos-sim", "sdre-fos-sim", "sdre_fos"))
def sdre_fos_sim(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
                 trajectory: Annotated[Path | None, typer.Option(
                     "--trajectory", help="the launcher plant's flight point from this "
                     "trajectory results file (same vehicle and mission)")] = None,
                 monte_carlo: McOpt = None,
                 seed: Annotated[int | None, typer.Option(
                     "--seed", help="seed (analyses.sdre_fos.seed; of the campaign with "
                     "--monte-carlo) [default: analyses.sdre_fos.seed]",
                     show_default=False)] = None,
                 workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
                 resume: ResumeOpt = False, chunk: ChunkOpt = None,
                 no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
                 quiet: QuietOpt = False) -> None:
    """Nonlinear SDRE autopilot from output samples (FOS), on nominal and uncertain plants;
    with --monte-carlo N, N dispersed launcher plants (vehicle.dispersions)."""
    if monte_carlo is not None:
        cases = _lazy_module("launcher_cli.analyses.sdre_fos")

        def plan(loaded: Any, step: Any) -> Any:
            st = loaded.config.analyses.sdre_fos
            s = seed if seed is not None else (st.seed if st is not None else 0)
            return cases.sdre_plan(loaded, monte_carlo, _seed(s), trajectory)

        _campaign("sdre_fos", config, out_dir, sets, no_plots, plot_format, quiet, plan,
                  workers, scheduler, resume, chunk)
        return
    _campaign_flags_need_monte_carlo(workers, scheduler, resume, chunk)
    if seed is not None:                  # the seed of the analysis' noise and dispersions
        sets = [*(sets or []), f"analyses.sdre_fos.seed={seed}"]
    run = _lazy("launcher_cli.analyses.sdre_fos", "run")

    def runner(loaded: Any, progress: Any = None) -> Any:
        return run(loaded, progress, trajectory=trajectory)

    _run("sdre-fos-sim", config, out_dir, sets, no_plots, plot_format, quiet, runner,
         _lazy("launcher_cli.io.sdre_plots", "plot_sdre"))


@app.command("margins", epilog="Example: lvdyn margins configs/launcher.yaml --trajectory "
             "results/launcher/trajectory.h5 --fail-on-violation\n\nConfig: "
             "analyses.margins (docs/margins.md).\n\n" + _EXIT_CODES
             + " 3 a requirement is missed (with --fail-on-violation).")
def margins(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
            trajectory: Annotated[Path | None, typer.Option(
                "--trajectory", help="take the flight points from this trajectory results "
                "file (it must come from the same vehicle and mission)")] = None,
            monte_carlo: McOpt = None,
            seed: Annotated[int | None, typer.Option(
                "--seed", help="campaign seed [default: analyses.margins.seed]",
                show_default=False)] = None,
            workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
            resume: ResumeOpt = False, chunk: ChunkOpt = None,
            fail_on_violation: Annotated[bool, typer.Option(
                "--fail-on-violation", help="exit 3 when any requirement is missed")] = False,
            no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
            quiet: QuietOpt = False) -> None:
    """Stability margins of the pitch loop over flight time and dispersions; with
    --monte-carlo N, a campaign of N dispersed vehicles (margins_campaign.h5; the config's
    analyses.margins.monte_carlo instead adds cases to margins.h5).

    Exit codes: 0 done, 1 numerical failure (or a failed campaign sample), 2 bad input, 3 a
    requirement is missed (with --fail-on-violation).
    """
    m = _lazy_module("launcher_cli.analyses.margins")
    extra = list(sets or [])
    if monte_carlo is not None:
        def plan(loaded: Any, step: Any) -> Any:
            s = seed if seed is not None else loaded.config.analyses.margins.seed
            return m.campaign_plan(loaded, monte_carlo, _seed(s), trajectory, step)

        outcome = _campaign("margins", config, out_dir, extra, no_plots, plot_format, quiet,
                            plan, workers, scheduler, resume, chunk)
        missed = [name for name, n_met in zip(outcome.stats["requirement_names"][0],
                                              outcome.stats["n_met"][0], strict=True)
                  if n_met < outcome.stats["n_ok"][0]]
        if fail_on_violation and missed:
            err.print(f"requirements missed by some samples: {', '.join(missed)} "
                      "(--fail-on-violation)", markup=False)
            raise typer.Exit(3)
        return
    _campaign_flags_need_monte_carlo(workers, scheduler, resume, chunk)
    if seed is not None:
        extra.append(f"analyses.margins.seed={seed}")

    def runner(loaded: Any, progress: Any = None) -> Any:
        return m.run(loaded, progress, trajectory=trajectory)

    result = _run("margins", config, out_dir, extra, no_plots, plot_format, quiet, runner,
                  _lazy("launcher_cli.io.margins_plots", "plot_margins"))
    if fail_on_violation and m.violations(result):
        err.print(f"requirements missed in {m.violations(result)} slice-case(s) "
                  "(--fail-on-violation)", markup=False)
        raise typer.Exit(3)


@app.command()
def report(results: Annotated[Path, typer.Argument(help="results directory", show_default=False)],
           out_file: Annotated[Path | None, typer.Option(
               "--out", help="HTML file [default: RESULTS/report/index.html]")] = None,
           summary: Annotated[Path | None, typer.Option(
               "--summary", help="also write the key numbers and verdicts as JSON")] = None,
           ) -> None:
    """One self-contained HTML page from the results files under a directory (nothing is
    recomputed): verdicts first, then a section per analysis."""
    with _guard():
        from launcher_cli.io.report import write_report

        page_path = out_file if out_file is not None else results / "report" / "index.html"
        check_output_file(page_path, "--out")
        if summary is not None:
            check_output_file(summary, "--summary")
        _WRITING["to"] = page_path
        page, summ = write_report(results, out_file, summary)
    for line in summ.get("failures", []):
        err.print(f"report: {line}", markup=False)
    out.print(f"{summ['n_passed']} requirement(s) met, {summ['n_failed']} not met; "
              f"not run: {', '.join(summ['not_run']) or 'none'}")
    out.print(f"wrote {page}" + (f" and {summary}" if summary else ""))


@app.command()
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
    with _guard():
        from launcher_cli.io.compare import compare_runs, render_comparison

        cmp = compare_runs(a, b, rtol, atol)
    render_comparison(cmp, out, as_json)
    raise typer.Exit(4 if cmp.changed else 0)


def main() -> None:
    """Console entry point.  After a Ctrl-C, exit with 130 at once: a KeyboardInterrupt that
    arrived inside an extension module's import makes CPython re-raise SIGINT at shutdown
    (exit -2) even though lvdyn handled it and cleaned up."""
    try:
        app()
    except SystemExit as exc:
        if exc.code == 130:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        raise
