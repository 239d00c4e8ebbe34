"""Shared helpers of the benchmarks: best-of timing (also over BLAS thread counts) and the
JSON record, which says on what BLAS, with how many threads and under what load the ratio
was measured.

A ratio against a LAPACK-bound alternative measures the machine's BLAS as much as our code
(one build of OpenBLAS ran scipy's small-matrix loop 30 times slower than another, all in
its thread wake-ups), so every record carries ``environment``: the BLAS libraries loaded
(threadpoolctl: library, version, kernel architecture, threads), numba's thread count, the
OpenBLAS variables that force a kernel or a cache size (``OPENBLAS_CORETYPE``,
``OPENBLAS_L2_SIZE``) as they were when the benchmark started (``make bench`` unsets them:
``all_unset`` says whether that was so), the CPU and the load average.
:func:`best_time_threads` times a function under the machine's default BLAS threads and
under one thread, so each side of a comparison is taken at its best.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "results" / "bench"

#: OpenBLAS settings that override its own choice of kernel or cache blocking.
BLAS_ENV = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
#: As the benchmark process found them (this module is imported first).
ENV_AT_START = {k: os.environ.get(k) for k in BLAS_ENV}
#: As the user's shell had them before ``make bench`` unset them for the benchmark command
#: (the Makefile hands them on as LVDYN_BENCH_ENV_<name>; empty: they were not set).
ENV_OF_CALLER = {k: os.environ.get(f"LVDYN_BENCH_ENV_{k}") or None for k in BLAS_ENV}
LOAD_AT_START = os.getloadavg() if hasattr(os, "getloadavg") else None
#: Every record must say these (the README's benchmark table reads them).
REQUIRED = ("ratio", "target", "agreement", "met")

if any(v is not None for v in ENV_AT_START.values()):
    print("warning: " + ", ".join(f"{k}={v}" for k, v in ENV_AT_START.items() if v is not None)
          + " is set: the BLAS is not at the machine's own settings (make bench unsets it)",
          file=sys.stderr)


def best_time(fn: Callable[[], Any], repeat: int = 5) -> tuple[float, Any]:
    """Smallest wall time of ``repeat`` calls [s] and the last result."""
    best, res = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


def best_time_threads(fn: Callable[[], Any], repeat: int = 5,
                      threads: Sequence[int | None] = (None, 1)) -> tuple[dict[str, Any], Any]:
    """Best-of-``repeat`` wall time of ``fn`` under each BLAS thread limit of ``threads``
    (None: the machine's default); returns ``({"seconds": {label: s}, "best_s": s,
    "best_threads": label}, last result)``, labels ``"default (N)"`` and ``"1"``.

    Small-matrix LAPACK calls can be far slower with threads than without (a threaded
    OpenBLAS waking its threads for a 6 x 6 solve, worse on a loaded machine), and large
    ones faster: each side of a comparison is taken at its best, both settings recorded."""
    from threadpoolctl import threadpool_info, threadpool_limits

    seconds: dict[str, float] = {}
    res = None
    for lim in threads:
        with threadpool_limits(limits=lim):
            n = max((int(d.get("num_threads") or 0) for d in threadpool_info()), default=0)
            label = f"default ({n})" if lim is None else str(lim)
            seconds[label], res = best_time(fn, repeat)
    best = min(seconds, key=seconds.__getitem__)
    return {"seconds": seconds, "best_s": seconds[best], "best_threads": best}, res


def environment() -> dict[str, Any]:
    """The machine and BLAS a timing was taken on (see the module docstring)."""
    env: dict[str, Any] = {
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else None,
        "load_average_at_start": list(LOAD_AT_START) if LOAD_AT_START else None,
        "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "numpy": np.__version__,
        "blas_env_at_start": dict(ENV_AT_START),
        "blas_env_all_unset": all(v is None for v in ENV_AT_START.values()),
        "blas_env_of_caller": dict(ENV_OF_CALLER),
        "blas_env_unset_by_make_bench": any(v is not None for v in ENV_OF_CALLER.values()),
    }
    try:
        import scipy

        env["scipy"] = scipy.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        from threadpoolctl import threadpool_info

        env["blas"] = [{key: d.get(key) for key in (
            "user_api", "internal_api", "prefix", "version", "architecture", "num_threads",
            "threading_layer")} | {"library": Path(str(d.get("filepath", ""))).name}
            for d in threadpool_info()]
    except ImportError:
        env["blas"] = "threadpoolctl is not installed (pip install -e '.[test]')"
    try:
        import numba

        env["numba"] = {"version": numba.__version__, "num_threads": numba.get_num_threads(),
                        "config_num_threads": numba.config.NUMBA_NUM_THREADS,
                        "threading_layer_setting": numba.config.THREADING_LAYER}
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    return env


def write(name: str, record: dict[str, Any]) -> Path:
    missing = [k for k in REQUIRED if k not in record]
    if missing:
        raise ValueError(f"benchmark record {name!r} lacks {missing}")
    OUT.mkdir(parents=True, exist_ok=True)
    record = {"name": name, "machine": platform.machine(), "python": platform.python_version(),
              **record, "environment": environment()}
    path = OUT / f"{name}.json"
    path.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(json.dumps(record, indent=2, default=float))
    return path


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
