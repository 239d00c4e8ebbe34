"""lvdyn: flight-dynamics and autopilot design analyses for small launch vehicles.

Library entry points (imported on first use, so that the command line starts fast):
``launcher_cli.loop_margins(loop, delay=0.0, ...)``, the margin report of any SISO loop
(python-control ``StateSpace`` or ``TransferFunction``, negative feedback); see
:func:`launcher_cli.physics.margins.loop_margins`.
"""

from typing import Any

__version__ = "0.1.0"
__all__ = ["__version__", "loop_margins"]


def __getattr__(name: str) -> Any:
    if name == "loop_margins":
        from launcher_cli.physics.margins import loop_margins

        return loop_margins
    raise AttributeError(f"module 'launcher_cli' has no attribute {name!r}")
