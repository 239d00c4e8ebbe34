"""``lvdyn margins``: stability margins of the pitch loop over flight time and dispersions.

Flight points come from the ascent (flown by ``trajectory``, or read from a trajectory
results file with ``--trajectory``) or from ``analyses.margins.flight_points``.  At each
point the vehicle is frozen (:mod:`launcher_cli.model.flight_point`), its linear loop
built (:mod:`launcher_cli.physics.pitch_loop`) and its margins evaluated
(:mod:`launcher_cli.physics.margins`) for the nominal vehicle, the vertex corners of
``vehicle.dispersions`` and optional Monte Carlo cases.
"""

from launcher_cli.analyses.margins.campaign import campaign_plan
from launcher_cli.analyses.margins.run import benchmark_loops, check, run, violations
from launcher_cli.analyses.stability import (
    MARGIN_NAMES,
    MarginsResult,
    compute_margins,
    delay_requirement,
    delay_requirement_of,
    design_cases,
    evaluate,
    nominal_loop,
    passes,
    requirement_table,
    vehicle_length,
    worst_cases,
    write_margins,
)
from launcher_cli.model.conditions import conditions_for

__all__ = ["check", "run", "violations", "campaign_plan", "benchmark_loops", "passes",
           "vehicle_length", "MarginsResult", "nominal_loop", "conditions_for", "design_cases",
           "evaluate", "compute_margins", "MARGIN_NAMES", "requirement_table", "worst_cases",
           "write_margins", "delay_requirement", "delay_requirement_of"]
