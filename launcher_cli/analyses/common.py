"""What every analysis shares: the result container handed to the io layer."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from launcher_cli.model.vehicle import require_vehicle

__all__ = ["Dataset", "AnalysisResult", "require_vehicle"]


@dataclass
class Dataset:
    """A numeric array with its UDUNITS ``units`` and a ``long_name`` for plot labels.

    ``dims``: per axis, the HDF5 path of a 1-D dataset of the same result to attach as that
    axis' dimension scale (e.g. ``"/modes/time"``), or None for an unlabelled axis."""

    data: Any
    units: str
    long_name: str
    dims: tuple[str | None, ...] | None = None


@dataclass
class AnalysisResult:
    """Datasets keyed by HDF5 path (e.g. ``/modes/frequency``), plus summary lines."""

    subcommand: str
    datasets: dict[str, Dataset] = field(default_factory=dict)
    attributes: dict[str, dict[str, Any]] = field(default_factory=dict)
    summary: list[str] = field(default_factory=list)
    payload: Any = None          # the analysis' own result object, for plots and callers
    files: dict[str, str] = field(default_factory=dict)  # text files written beside the .h5

    def add(self, path: str, data: Any, units: str, long_name: str,
            dims: tuple[str | None, ...] | None = None) -> None:
        """Add a dataset.  ``dims`` names, per axis, the 1-D dataset of this result that is
        that axis' coordinate (an HDF5 dimension scale, so xarray/h5netcdf open the group as
        labelled arrays); None for an unlabelled axis (label all axes of a dataset or none:
        h5netcdf refuses a mix).  Without ``dims``, a 1-D dataset of the length of the 1-D
        ``time`` dataset of its own group is put on that time."""
        arr = np.asarray(data) if not isinstance(data, (list, str)) else data
        if dims is not None:
            ndim = np.ndim(arr) if not isinstance(arr, (list, str)) else (
                0 if isinstance(arr, str) else 1)
            if len(dims) != ndim:
                raise ValueError(f"{path}: {len(dims)} dims for a {ndim}-D dataset")
            dims = tuple(dims)
        self.datasets[path] = Dataset(arr, units, long_name, dims)
