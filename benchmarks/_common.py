"""Shared helpers of the benchmarks: best-of timing and the JSON record."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "results" / "bench"


def best_time(fn: Callable[[], Any], repeat: int = 5) -> tuple[float, Any]:
    """Smallest wall time of ``repeat`` calls [s] and the last result."""
    best, res = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


def write(name: str, record: dict[str, Any]) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    record = {"name": name, "machine": platform.machine(), "python": platform.python_version(),
              **record}
    path = OUT / f"{name}.json"
    path.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(json.dumps(record, indent=2, default=float))
    return path
