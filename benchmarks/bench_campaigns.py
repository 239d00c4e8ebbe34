"""Monte Carlo campaign throughput: serial in-process against a Dask LocalCluster.

A margins campaign of the shipped launcher (three flight slices from a table, continuous
and sampled loops, the vehicle's four dispersions) is run twice on the same plan: serially
(``--workers 1``, no Dask) and on a LocalCluster of one single-threaded worker process per
core.  Both after a warm-up (numba compilation, imports) on the same process/cluster;
the cluster's start-up is timed separately.  The serial run is timed under the machine's
default BLAS threads and under one thread, and the faster is the alternative (at its best).
``ratio`` = that serial time / cluster time.

Two figures, since the serial run is not single-threaded (its LAPACK calls run on the
machine's BLAS threads; OpenBLAS threads spin while they wait, so its CPU time says little
of the work they do):

- ``ratio`` (target 1): the cluster against the serial run at its best.  Where the serial
  run already keeps every core busy, no cluster of the same cores can be much faster; it
  must not be slower.
- ``efficiency`` (target 0.8): the serial run held to one BLAS thread, over the core count
  times the cluster's time: how much of the cores the campaign machinery (scheduling,
  chunking, writing) leaves to the computation, independent of BLAS threading.

Both are reachable only on idle cores: the load average is recorded to tell contention
from overhead.

``agreement`` = largest relative difference between the two files' result arrays; it
must be within the margin engine's accuracy (1e-9 relative, 1e-12 absolute: the
agreement of its two engines, tests/unit/test_campaigns.py), not 0, since the workers are other
processes with another BLAS thread count; statuses must be equal."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0, 100.0], velocity_m_s: "
         "[300.0, 938.0, 1600.0], dynamic_pressure_Pa: [30000.0, 45000.0, 20000.0], "
         "mach: [0.9, 2.9, 5.0]}")
#: samples: each process prepares the campaign's context once (the nominal loops, about 1 s),
#: work no cluster can share; at 24 samples that fixed part held the efficiency at 0.74-0.79
#: on idle cores (measured 2026-12-20), at 64 it is 0.86 (a real campaign has thousands)
N = int(os.environ.get("BENCH_CAMPAIGN_N", "64"))
#: the margin engine's accuracy (tests/unit/test_campaigns.py)
RTOL, ATOL = 1e-9, 1e-12


def main() -> None:
    from dask.distributed import Client, LocalCluster

    from launcher_cli.analyses.margins import campaign_plan
    from launcher_cli.config import load_config
    from launcher_cli.io.campaign_h5 import campaign_store
    from launcher_cli.model.campaign import run_campaign

    def run_campaign_file(plan, out_dir, config_yaml, command, **kw):  # type: ignore[no-untyped-def]
        return run_campaign(plan, campaign_store(out_dir, plan, config_yaml, command), **kw)

    loaded = load_config(ROOT / "configs" / "launcher.yaml",
                         [TABLE, "analyses.margins.times_s=null"])
    yaml = loaded.resolved_yaml()
    plan = campaign_plan(loaded, N, 1)
    warm = campaign_plan(loaded, 4, 2)
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_campaign_file(warm, out / "warm_serial", yaml, "bench", workers=1)
        load = os.getloadavg()[0]
        t, c = time.perf_counter(), time.process_time()
        a = run_campaign_file(plan, out / "serial", yaml, "bench", workers=1)
        t_serial = time.perf_counter() - t
        cpu_serial = time.process_time() - c
        with threadpool_limits(1):
            t, c = time.perf_counter(), time.process_time()
            run_campaign_file(plan, out / "serial1", yaml, "bench", workers=1)
            t_serial1 = time.perf_counter() - t
            cpu_serial1 = time.process_time() - c
        # the alternative at its best: the faster of the two BLAS thread settings
        if t_serial1 < t_serial:
            t_best, cpu_best, best_threads = t_serial1, cpu_serial1, 1
        else:
            t_best, cpu_best, best_threads = t_serial, cpu_serial, None
        t = time.perf_counter()
        cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0")
        client = Client(cluster)
        t_start = time.perf_counter() - t
        try:
            run_campaign_file(warm, out / "warm_dask", yaml, "bench", client=client, chunk=1)
            t = time.perf_counter()
            b = run_campaign_file(plan, out / "dask", yaml, "bench", client=client)
            t_dask = time.perf_counter() - t
        finally:
            client.close()
            cluster.close()
        efficiency = t_serial1 / (cores * t_dask)
        diff = 0.0
        with h5py.File(a.path, "r") as fa, h5py.File(b.path, "r") as fb:
            for q in fa["/campaign/results"]:
                x, y = fa[f"/campaign/results/{q}"][()], fb[f"/campaign/results/{q}"][()]
                if not np.array_equal(np.isnan(x), np.isnan(y)):
                    diff = float("inf")
                    continue
                ok = ~np.isnan(x) & ~np.isinf(x)
                if not np.array_equal(x[~ok], y[~ok], equal_nan=True):
                    diff = float("inf")
                if ok.any():
                    scale = np.maximum(np.abs(x[ok]), ATOL / RTOL)
                    diff = max(diff, float(np.max(np.abs(x[ok] - y[ok]) / scale)))
            same_status = bool(np.array_equal(fa["/campaign/status"][()],
                                              fb["/campaign/status"][()]))
    write("campaigns", {
        "what": f"margins campaign, {N} samples x 3 slices (continuous + sampled loop), "
                "serial vs Dask LocalCluster",
        "cores": cores,
        "samples": N,
        "serial_s": t_serial,
        "cluster_s": t_dask,
        "cluster_start_s": t_start,
        "serial_cpu_s": cpu_serial,
        "load_average_1min_at_start": load,
        "load_average_1min_at_end": os.getloadavg()[0],
        "serial_samples_per_s": N / t_serial,
        "cluster_samples_per_s": N / t_dask,
        "serial_single_thread_s": t_serial1,
        "serial_cpu_per_wall": cpu_best / t_best,
        "serial_best_s": t_best,
        "serial_best_blas_threads": best_threads or "default",
        "ratio": t_best / t_dask,
        "ratio_with_start": t_best / (t_dask + t_start),
        "ratio_single_thread_serial": t_serial1 / t_dask,
        "target": 1.0,
        "efficiency": efficiency,
        "efficiency_target": 0.8,
        "agreement": diff,
        "agreement_limit": RTOL,
        "same_status": same_status,
        "failed_samples": a.n_failed,
        "met": bool(t_best / t_dask >= 1.0 and efficiency >= 0.8 and diff <= RTOL
                    and same_status),
    })


if __name__ == "__main__":
    main()
