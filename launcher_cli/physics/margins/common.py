"""Shared types and constants of the margin engine: the report of one loop and its crossings,
the error raised when a stability count cannot be settled, and the grid constants."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

T_OFFSETS = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0,
                      24.0, 32.0, 48.0, 64.0, 100.0, 150.0])
T_ADAPT = np.concatenate([-T_OFFSETS[:0:-1], T_OFFSETS])           # offsets in units of sigma
T_BATCH = np.array([-24.0, -8.0, -4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 24.0])
N_BASE_BATCH = 96                                     # log-spaced base points per loop
LOW_SPAN = 10.0                                       # range starts at min |pole| / 10
DRIFT_FACTOR = 0.3                                           # drift: below 0.3 x the crossover
_MODAL_COND = 1e5                                      # cond(V) below which modal sums serve
_MODAL_POINTS = 256                                    # ... calls of at most this many points
RIGID_CODE, DRIFT_CODE = -1, -2                           # source codes of the arrays


class MarginsError(ArithmeticError):
    """The closed-loop pole count and the Nyquist count disagree (or cannot be settled)."""


@dataclass(frozen=True)
class Crossing:
    """One gain (``|L| = 1``) or phase (``L`` real negative) crossing; see the module doc."""

    kind: str
    omega: float
    gain_db: float
    phase_deg: float
    margin: float
    delay_margin: float
    source: str


@dataclass(frozen=True)
class MarginReport:
    """Every crossing and the classified margins of one loop; see the module docstring.

    Units: gain margins dB (aero: reduction, rigid: increase), phases deg, delays s,
    frequencies rad/s.  ``pade_order`` is the Pade order whose closed-loop count was used
    (0 without delay).
    """

    crossings: list[Crossing]
    aero_gain_margin: float
    rigid_gain_margin: float
    phase_margin: float
    delay_margin: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    crossover_omega: float
    stable: bool
    n_unstable_closed_loop: int
    n_unstable_open_loop: int
    nyquist_encirclements: int
    mode_peak_gain_db: dict[str, float]
    mode_phase_margin_deg: dict[str, float]
    reasons: dict[str, str]
    pade_order: int = 0
    closed_loop_poles: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    rigid_delay_margin: float = math.nan


def threaded(core: Callable[[slice], tuple[np.ndarray, ...]], n: int, workers: int | None,
             per_worker: int) -> tuple[np.ndarray, ...]:
    """``core`` over the loops ``0..n`` split into contiguous slices, one per thread (at most
    ``workers``, default the machine's cores, and at least ``per_worker`` loops each: the
    batched engines' kernels and LAPACK calls release the GIL), each output concatenated
    in loop order (the result does not depend on the number of threads)."""
    n_workers = max(1, min(int(workers or os.cpu_count() or 1), n // per_worker or 1))
    if n_workers == 1:
        parts = [core(slice(0, n))]
    else:
        edges = np.linspace(0, n, n_workers + 1).astype(int)
        with ThreadPoolExecutor(n_workers) as pool:
            parts = list(pool.map(core, [slice(int(i), int(j)) for i, j in
                                         zip(edges[:-1], edges[1:], strict=True)]))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))
