"""Thin Typer commands: parse, call one analysis function, write results, report.

Exit codes: 0 success, 1 analysis failed (numerical), 2 bad usage or bad config.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from launcher_cli import __version__
from launcher_cli.errors import LvdynError

app = typer.Typer(name="lvdyn", no_args_is_help=True, add_completion=False,
                  help="Design analyses for the flight dynamics and autopilot of small launch "
                       "vehicles. Each subcommand reads one YAML config and writes one HDF5 "
                       "results file and its plots.")
err = Console(stderr=True, highlight=False)
out = Console(highlight=False)


class PlotFormat(str, Enum):
    png = "png"
    pdf = "pdf"
    svg = "svg"


ConfigArg = Annotated[Path, typer.Argument(help="YAML config file", show_default=False)]
OutOpt = Annotated[Path | None, typer.Option("--out", help="output directory "
                                             "[default: results/<config stem>]")]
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
          = False) -> None:
    """lvdyn: launch-vehicle dynamics and autopilot design analyses."""


def _fail(exc: LvdynError) -> typer.Exit:
    kind = "config error" if exc.exit_code == 2 else "analysis failed"
    for line in str(exc).splitlines():
        err.print(f"[bold red]{kind}:[/] {line}", markup=True, soft_wrap=True)
    return typer.Exit(exc.exit_code)


def _warn_unread(loaded: Any) -> None:
    from launcher_cli.config.usage import unread_warnings

    for line in unread_warnings(loaded.locations):
        err.print(f"warning: {line}", markup=False, soft_wrap=True)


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


def _run(sub: str, config: Path, out_dir: Path | None, sets: list[str] | None,
         no_plots: bool, fmt: PlotFormat, quiet: bool,
         runner: Callable[..., Any], plotter: Callable[..., list[Path]] | None) -> Any:
    from launcher_cli.config import load_config
    from launcher_cli.io.h5 import write_results

    try:
        loaded = load_config(config, sets or [])
        _warn_unread(loaded)
        target = out_dir or Path("results") / loaded.stem
        with _progress(quiet) as step:
            result = runner(loaded, progress=step)
        command = "lvdyn " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        h5 = write_results(result, target, loaded.resolved_yaml(), command)
        plots = [] if no_plots or plotter is None else plotter(result.payload, target,
                                                                 fmt.value)
    except LvdynError as exc:
        raise _fail(exc) from None
    if not quiet:
        for line in result.summary:
            out.print(line, markup=False, soft_wrap=True)
        out.print(f"wrote {h5}")
        for p in plots:
            out.print(f"wrote {p}")
    return result


@app.command()
def validate(config: ConfigArg, sets: SetOpt = None) -> None:
    """Check a config and print it resolved, with every default filled in."""
    from launcher_cli.config import load_config

    try:
        loaded = load_config(config, sets or [])
    except LvdynError as exc:
        raise _fail(exc) from None
    _warn_unread(loaded)
    out.print(loaded.resolved_yaml(), markup=False, end="")


@app.command()
def show(results: Annotated[Path, typer.Argument(help="an lvdyn .h5 results file")]) -> None:
    """Print what a results file holds: groups, datasets, shapes, units, provenance."""
    from launcher_cli.io.h5 import describe

    try:
        out.print(describe(results), markup=False)
    except LvdynError as exc:
        raise _fail(exc) from None


def _analysis_command(sub: str, module: str, plots: str, plotter: str):
    """A Typer command for an analysis: ``launcher_cli.analyses.<module>.run`` and
    ``launcher_cli.io.<plots>.<plotter>`` (imported on call, to keep start-up light)."""

    def command(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
                no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
                quiet: QuietOpt = False) -> None:
        import importlib

        run = importlib.import_module(f"launcher_cli.analyses.{module}").run
        plot = getattr(importlib.import_module(f"launcher_cli.io.{plots}"), plotter)
        _run(sub, config, out_dir, sets, no_plots, plot_format, quiet, run, plot)

    return command


# (command name, results name, analysis module, plot module, plot function, help)
_ANALYSES = [
    ("modes", "modes", "modes", "modes_plots", "plot_modes",
     "Free-free bending modes of the vehicle at flight-time slices."),
    ("hopf-locus", "hopf", "hopf", "hopf_plots", "plot_hopf",
     "Slosh-vehicle stability: Hopf locus over the two tanks' fill, drain-out paths."),
    ("hopf", "hopf", "hopf", "hopf_plots", "plot_hopf", "Alias of hopf-locus."),
    ("trajectory", "trajectory", "trajectory", "trajectory_plots", "plot_trajectory",
     "6-DOF ascent to orbit and the flight conditions the other analyses use."),
]
for _name, _sub, _module, _plots, _plotter, _help in _ANALYSES:
    app.command(_name, help=_help)(_analysis_command(_sub, _module, _plots, _plotter))


@app.command("sdre-fos-sim")
def sdre_fos_sim(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
                 trajectory: Annotated[Path | None, typer.Option(
                     "--trajectory", help="the launcher plant's flight point from this "
                     "trajectory results file (same vehicle and mission)")] = None,
                 no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
                 quiet: QuietOpt = False) -> None:
    """Nonlinear SDRE autopilot from output samples (FOS), on nominal and uncertain plants."""
    from launcher_cli.analyses import sdre_fos as s
    from launcher_cli.io.sdre_plots import plot_sdre

    def runner(loaded: Any, progress: Any = None) -> Any:
        return s.run(loaded, progress, trajectory=trajectory)

    _run("sdre-fos-sim", config, out_dir, sets, no_plots, plot_format, quiet, runner, plot_sdre)


@app.command("margins")
def margins(config: ConfigArg, out_dir: OutOpt = None, sets: SetOpt = None,
            trajectory: Annotated[Path | None, typer.Option(
                "--trajectory", help="take the flight points from this trajectory results "
                "file (it must come from the same vehicle and mission)")] = None,
            monte_carlo: Annotated[int | None, typer.Option(
                "--monte-carlo", help="dispersed Monte Carlo cases (analyses.margins."
                "monte_carlo)", min=0)] = None,
            seed: Annotated[int | None, typer.Option(
                "--seed", help="seed of the Monte Carlo cases")] = None,
            fail_on_violation: Annotated[bool, typer.Option(
                "--fail-on-violation", help="exit 3 when any requirement is missed")] = False,
            no_plots: NoPlotsOpt = False, plot_format: FmtOpt = PlotFormat.png,
            quiet: QuietOpt = False) -> None:
    """Stability margins of the pitch loop over flight time and dispersions.

    Exit codes: 0 done, 1 numerical failure, 2 bad input, 3 a requirement is missed (with
    --fail-on-violation).
    """
    from launcher_cli.analyses import margins as m
    from launcher_cli.io.margins_plots import plot_margins

    extra = list(sets or [])
    if monte_carlo is not None:
        extra.append(f"analyses.margins.monte_carlo={monte_carlo}")
    if seed is not None:
        extra.append(f"analyses.margins.seed={seed}")

    def runner(loaded: Any, progress: Any = None) -> Any:
        return m.run(loaded, progress, trajectory=trajectory)

    result = _run("margins", config, out_dir, extra, no_plots, plot_format, quiet, runner,
                  plot_margins)
    if fail_on_violation and m.violations(result):
        err.print(f"requirements missed in {m.violations(result)} slice-case(s) "
                  "(--fail-on-violation)", markup=False)
        raise typer.Exit(3)


def main() -> None:
    app()
