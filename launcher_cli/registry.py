"""The table of analyses: one row per ``lvdyn`` analysis command, the one place that lists
them.

The CLI registers one command per row (and its aliases), ``lvdyn validate`` runs each row's
check, the report has one section per row, the Makefile's rules (``scripts/analyses.py``)
and the batch script run one command per row, and the campaigns are the rows with a
campaign plan.  This module is data: it imports nothing from lvdyn, and the functions it
names are dotted paths (``"package.module:function"``) imported on first use
(:func:`resolve`), so that looking a command up imports no analysis.

One spelling per analysis: its command ``name`` is the stem of its results file
(``<name>.h5``), its HDF5 top group (``/<name>``) and its file type (``lvdyn/<name>``).
Results files of format 2 and older used other spellings (``filter_opt.h5`` holding
``/filter_opt``; ``hopf.h5``; ``/sdre_fos`` in ``sdre-fos-sim.h5``): ``legacy`` lists them,
and the one reader of results files translates them
(:func:`launcher_cli.model.results_files.open_results`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Analysis", "ANALYSES", "by_name", "resolve", "legacy_name", "command_names"]


@dataclass(frozen=True)
class Analysis:
    """One analysis: its command, config section, functions and results layout.

    Attributes
    ----------
    name : str
        The command (``lvdyn NAME``), also the results file stem, HDF5 top group and file
        type (:attr:`results_file`, :attr:`group`, :attr:`filetype`).
    section : str
        Its config section, ``analyses.<section>`` (the names users' configs use).
    title : str
        The report section's title.
    help : str
        The command's one-paragraph help.
    run : str
        Dotted path of ``run(loaded, progress, **options) -> AnalysisResult``.
    plot : str
        Dotted path of ``plot(payload, out_dir, fmt) -> list[Path]`` (the CLI's plots).
    report : str
        Dotted path of the report section builder ``read(h5py.File, Section)``.
    runs_when : tuple of str
        The key path in a top-level config file that makes ``make report`` and
        ``scripts/run_all.sh`` run this analysis on it (a vehicle gets its modes ...).
    check : str or None
        Dotted path of ``check(loaded)``, the checks made before computing (``lvdyn
        validate`` runs it when the config names the section); None: none beyond the schema.
    campaign : str or None
        Dotted path of the campaign plan ``plan(loaded, n, seed[, trajectory][, progress])``
        of ``--monte-carlo N``; None: no campaign.
    aliases : tuple of str
        Other command names (``hopf`` for ``hopf-locus``); the same command.
    trajectory : bool
        Takes ``--trajectory FILE`` (its flight points from a trajectory results file).
    requirements : str or None
        Dotted path of ``missed(result)``: the missed requirements, one line each (or their
        number).  The analysis has a requirement verdict: ``--fail-on-violation`` exits 3
        (:class:`launcher_cli.errors.RequirementMissed`) after writing its results when any
        is missed, and exits 0 otherwise.
    legacy : tuple of str
        Spellings of format 2 and older results files (file stem, top group or file type)
        read as ``name``.
    """

    name: str
    section: str
    title: str
    help: str
    run: str
    plot: str
    report: str
    runs_when: tuple[str, ...]
    check: str | None = None
    campaign: str | None = None
    aliases: tuple[str, ...] = ()
    trajectory: bool = False
    requirements: str | None = None
    legacy: tuple[str, ...] = ()

    @property
    def results_file(self) -> str:
        """The results file's name, ``<name>.h5``."""
        return f"{self.name}.h5"

    @property
    def group(self) -> str:
        """The HDF5 top group of its results, ``/<name>``."""
        return f"/{self.name}"

    @property
    def filetype(self) -> str:
        """The results file's ``filetype`` attribute, ``lvdyn/<name>``."""
        return f"lvdyn/{self.name}"

    @property
    def doc(self) -> str:
        """Its documentation page, ``docs/<name>.md``."""
        return f"docs/{self.name}.md"


_A = "launcher_cli.analyses."
_IO = "launcher_cli.io."
_REPORT = "launcher_cli.io.report_sections:"

#: Every analysis, in the report's order.
ANALYSES: tuple[Analysis, ...] = (
    Analysis(
        name="modes", section="modes", title="Bending modes",
        help="Free-free bending modes of the vehicle at flight-time slices.",
        run=_A + "modes:run", check=_A + "modes:check",
        plot=_IO + "modes_plots:plot_modes", report=_REPORT + "read_modes",
        runs_when=("vehicle",)),
    Analysis(
        name="trajectory", section="trajectory", title="Trajectory",
        help="6-DOF ascent to orbit and the flight conditions the other analyses use; with "
             "--monte-carlo N, N dispersed ascents (mission.dispersions).",
        run=_A + "trajectory:run", check=_A + "trajectory:check",
        campaign=_A + "campaign_cases:trajectory_plan",
        plot=_IO + "trajectory_plots:plot_trajectory", report=_REPORT + "read_trajectory",
        runs_when=("mission",)),
    Analysis(
        name="margins", section="margins", title="Stability margins",
        help="Stability margins of the pitch loop over flight time and dispersions; with "
             "--monte-carlo N, a campaign of N dispersed vehicles (margins_campaign.h5; the "
             "config's analyses.margins.monte_carlo instead adds cases to margins.h5).",
        run=_A + "margins:run", check=_A + "margins:check",
        campaign=_A + "margins:campaign_plan", requirements=_A + "margins:violations",
        plot=_IO + "margins_plots:plot_margins", report=_REPORT + "read_margins",
        runs_when=("analyses", "margins"), trajectory=True),
    Analysis(
        name="filter-opt", section="filter_opt", title="Bending-filter optimisation",
        help="Bending filters by constrained optimisation over every flight slice and "
             "dispersion.",
        run=_A + "filter_opt:run", check=_A + "filter_opt:check",
        requirements=_A + "filter_opt:infeasible",
        plot=_IO + "filter_opt_plots:plot_filter_opt", report=_REPORT + "read_filter_opt",
        runs_when=("analyses", "filter_opt"), trajectory=True, legacy=("filter_opt",)),
    Analysis(
        name="hopf-locus", section="hopf", title="Slosh stability (Hopf locus)",
        help="Slosh-vehicle stability: Hopf locus over the two tanks' fill, drain-out paths.",
        run=_A + "hopf:run", check=_A + "hopf:check", aliases=("hopf",),
        plot=_IO + "hopf_plots:plot_hopf", report=_REPORT + "read_hopf",
        runs_when=("analyses", "hopf"), legacy=("hopf",)),
    Analysis(
        name="sdre-fos-sim", section="sdre_fos", title="SDRE-FOS autopilot simulation",
        help="Nonlinear SDRE autopilot from output samples (FOS), on nominal and uncertain "
             "plants; with --monte-carlo N, N dispersed launcher plants "
             "(vehicle.dispersions).",
        run=_A + "sdre_fos:run", check=_A + "sdre_fos:check",
        campaign=_A + "sdre_fos:sdre_plan",
        plot=_IO + "sdre_plots:plot_sdre", report=_REPORT + "read_sdre",
        runs_when=("analyses", "sdre_fos"), trajectory=True, legacy=("sdre_fos",)),
)


def by_name(name: str) -> Analysis:
    """The analysis of a command name or alias (KeyError if none)."""
    for a in ANALYSES:
        if name == a.name or name in a.aliases:
            return a
    raise KeyError(name)


def command_names() -> list[str]:
    """Every command an analysis registers: names and aliases."""
    return [n for a in ANALYSES for n in (a.name, *a.aliases)]


def legacy_name(old: str) -> str | None:
    """The current name of a spelling of format 2 and older (``filter_opt`` ->
    ``filter-opt``); None when ``old`` is no such spelling."""
    for a in ANALYSES:
        if old in a.legacy:
            return a.name
    return None


def resolve(dotted: str) -> Callable[..., Any]:
    """The object a dotted path ``"package.module:attribute"`` names, imported now."""
    module, _, attr = dotted.partition(":")
    if not attr:
        raise ValueError(f"{dotted!r}: not a 'module:attribute' path")
    obj: Callable[..., Any] = getattr(importlib.import_module(module), attr)
    return obj
