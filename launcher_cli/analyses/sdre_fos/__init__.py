"""``lvdyn sdre-fos-sim``: nonlinear SDRE autopilot from output samples (fast output sampling).

Plants: the paper's example (our reading: the Mracek-Cloutier pitch-plane benchmark), the
launcher's rigid pitch plane with drift at a flight point of the ascent (the shared
flight-point model of :mod:`launcher_cli.model.flight_point`), or a user plant given by
expressions.  Tracking: regulation about the trim point of the command (the paper's law),
optionally with integral action; Mach and the flight-path angle of the benchmark are
scheduling states (their reference is their current estimate, so only alpha and q errors
drive the control; with integral action they leave the Riccati model).

The package: :mod:`.problem` (the plant, the controller and every check, built from the
config before any simulation), :mod:`.run` (the cases flown and their results),
:mod:`.campaign` (``--monte-carlo``).
"""

from __future__ import annotations

from launcher_cli.analyses.sdre_fos.campaign import sdre_plan
from launcher_cli.analyses.sdre_fos.problem import (
    RIGID_DISPERSIONS,
    Problem,
    SdreCase,
    SdreResult,
    build_problem,
    case_metrics,
    check,
    dispersed_truth,
    dispersion_values,
)
from launcher_cli.analyses.sdre_fos.run import compute_sdre, run

__all__ = ["sdre_plan", "SdreCase", "SdreResult", "Problem", "build_problem", "case_metrics",
           "check", "compute_sdre", "run", "dispersed_truth", "dispersion_values",
           "RIGID_DISPERSIONS"]
