"""lvdyn: flight-dynamics and autopilot design analyses for small launch vehicles."""

__version__ = "0.1.0"
