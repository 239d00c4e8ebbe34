"""What every analysis shares: the result container handed to the io layer."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from launcher_cli.config.schema import Config, Vehicle
from launcher_cli.errors import ConfigError

__all__ = ["Dataset", "AnalysisResult", "require_vehicle"]


@dataclass
class Dataset:
    """A numeric array with its UDUNITS ``units`` and a ``long_name`` for plot labels."""

    data: Any
    units: str
    long_name: str


@dataclass
class AnalysisResult:
    """Datasets keyed by HDF5 path (e.g. ``/modes/frequency``), plus summary lines."""

    subcommand: str
    datasets: dict[str, Dataset] = field(default_factory=dict)
    attributes: dict[str, dict[str, Any]] = field(default_factory=dict)
    summary: list[str] = field(default_factory=list)
    payload: Any = None          # the analysis' own result object, for plots and callers
    files: dict[str, str] = field(default_factory=dict)  # text files written beside the .h5

    def add(self, path: str, data: Any, units: str, long_name: str) -> None:
        self.datasets[path] = Dataset(np.asarray(data) if not isinstance(data, (list, str))
                                      else data, units, long_name)


def require_vehicle(cfg: Config, path: Path, subcommand: str) -> Vehicle:
    """The config's vehicle, or a ConfigError naming the missing key."""
    if cfg.vehicle is None:
        raise ConfigError(f"{path}: vehicle: 'lvdyn {subcommand}' needs a vehicle "
                          "(a 'vehicle:' key naming a vehicle file or holding one inline)")
    return cfg.vehicle
