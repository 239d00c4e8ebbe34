"""The pitch loop's stability margins over flight points and dispersions, and the
requirement rule they are held to: the evaluation ``margins`` runs and ``filter-opt`` calls
for every candidate design (:func:`compute_margins`, :func:`evaluate`, :func:`passes`), and
how a result is written (:func:`write_margins`).  Shared by both analyses, so neither
imports the other."""

from launcher_cli.analyses.stability.evaluation import (
    CACHE_ENV,
    WORKERS_ENV,
    Evaluation,
    Job,
    MarginsResult,
    compute_margins,
    design_cases,
    discrete_report,
    evaluate,
    evaluate_all,
    mode_frequencies,
    nominal_loop,
    omega_range,
    vehicle_length,
)
from launcher_cli.analyses.stability.requirements import (
    MARGIN_NAMES,
    RIGID_BODY_NAMES,
    LoopMargins,
    Requirement,
    Requirements,
    delay_requirement,
    delay_requirement_of,
    loop_margins_of,
    passes,
    passes_values,
    requirement_table,
)
from launcher_cli.analyses.stability.results import (
    WorstCase,
    judged_values,
    plot_grid,
    worst_cases,
    write_margins,
)
from launcher_cli.model.conditions import conditions_for

__all__ = ["conditions_for", "Requirement", "Requirements", "LoopMargins", "loop_margins_of",
           "RIGID_BODY_NAMES",
           "WorstCase", "judged_values", "worst_cases", "MARGIN_NAMES", "Evaluation",
           "MarginsResult", "nominal_loop",
           "vehicle_length", "design_cases", "CACHE_ENV", "mode_frequencies", "omega_range",
           "evaluate", "WORKERS_ENV", "Job", "evaluate_all", "discrete_report",
           "requirement_table", "delay_requirement", "delay_requirement_of", "passes",
           "passes_values", "compute_margins", "write_margins", "plot_grid"]
