"""The 6-DOF flight of the launcher: one set of kernels, two right-hand sides, one
integrator.

- :mod:`~launcher_cli.physics.flight.reference`: the readable right-hand side (numpy,
  tables as Python callables), the oracle of the compiled one;
- :mod:`~launcher_cli.physics.flight.compiled`: the same right-hand side compiled (numba)
  on pre-sampled tables, which ``lvdyn trajectory`` flies;
- :mod:`~launcher_cli.physics.flight.integrator`: scipy's DOP853 compiled around it, with
  dense output and event location;
- :mod:`~launcher_cli.physics.flight.guidance`: the guidance laws (numpy reference), the
  named layout of their parameter vector and their compiled reader;
- the kernels both right-hand sides call, each tested against an independent
  implementation: :mod:`~launcher_cli.physics.flight.geodetic` (the WGS-84 inverse),
  :mod:`~launcher_cli.physics.flight.atmosphere` (US76),
  :mod:`~launcher_cli.physics.flight.gravity` (J2),
  :mod:`~launcher_cli.physics.flight.quaternion`,
  :mod:`~launcher_cli.physics.flight.interpolation` (``np.interp`` bit for bit),
  :mod:`~launcher_cli.physics.flight.vector` (3-vector helpers);
- :mod:`~launcher_cli.physics.flight.cache`: the numba cache dropped when a source changed
  (run here, before any kernel is loaded).

Every Earth constant comes from :mod:`launcher_cli.physics.earth`.  The reference's names
are re-exported here (``from launcher_cli.physics.flight import FlightModel, rhs``).
"""

from launcher_cli.physics.flight.cache import drop_stale_cache

drop_stale_cache()

from launcher_cli.physics.flight.reference import (  # noqa: E402
    FlightModel,
    derived,
    fin_command,
    rhs,
)

__all__ = ["FlightModel", "derived", "fin_command", "rhs"]
