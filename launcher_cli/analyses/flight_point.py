"""The former home of the flight-point model, kept as an alias so that code written against
it (the example of docs/margins.md) still runs: everything here is now in
:mod:`launcher_cli.model` (``flight_point``, ``vehicle``, ``dispersions``, ``conditions``).
New code imports from there."""

from launcher_cli.model.conditions import conditions_at, trajectory_history
from launcher_cli.model.dispersions import (
    correlation_matrix,
    dispersion_draws,
    dispersion_sample,
    vertex_half_width,
)
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import (
    autopilot_at,
    grid_fins,
    lateral_jets,
    pendulum_override,
    phase_at,
    tank_geometry,
    thrust_of,
)

__all__ = ["Conditions", "conditions_at", "grid_fins", "lateral_jets", "tank_geometry",
           "pendulum_override", "thrust_of", "phase_at", "flight_points", "autopilot_at",
           "dispersion_sample", "dispersion_draws", "correlation_matrix", "vertex_half_width",
           "trajectory_history"]
