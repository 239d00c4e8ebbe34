"""Monte Carlo campaigns: N dispersed samples of one analysis, serial or on Dask.

A :class:`CampaignPlan` says what one sample computes (``evaluate`` on a chunk of samples,
after ``prepare`` has turned the plan's picklable ``recipe`` into whatever the analysis
needs, once per process), which per-sample arrays come out (``quantities``), which scalars
the statistics summarise and which requirements they count.  Sample ``i``'s parameters come
from ``SeedSequence(seed, spawn_key=(i,))`` (:func:`~launcher_cli.model.dispersions.
dispersion_sample`) and are drawn by the driver, so no result depends on the number of
workers, the chunking or the order in which chunks complete.

:func:`execute` runs the missing samples in chunks: in-process when ``workers == 1`` (no
Dask), else on a ``dask.distributed`` cluster (a ``LocalCluster`` of ``workers`` processes,
or the scheduler at ``scheduler``), handing each finished chunk to a sink.  A sample that
raises is returned as its error message; it never stops the campaign.  :func:`statistics`
summarises the arrays.  :func:`run_campaign` is the whole run: it connects to the
scheduler, opens the campaign's store (a :class:`CampaignStore`: the incremental HDF5 file
of :mod:`launcher_cli.io.campaign_h5`, which only writes what it is handed), executes the
samples the store has not got, and hands it the statistics.
"""

from __future__ import annotations

import logging
import math
import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.statistics import (
    PERCENTILES,
    clopper_pearson_interval,
    percentiles,
    spearman,
    wilson_interval,
)

__all__ = ["Quantity", "CampaignPlan", "CampaignStore", "CampaignOutcome", "execute",
           "run_campaign", "statistics", "chunk_size", "run_chunk", "each_sample",
           "summary_lines", "WORST_SAMPLES", "CONFIDENCE", "MAX_CHUNK"]

F = NDArray[np.float64]
Outcome = dict[str, Any] | str          # a sample's arrays, or its error message
Sink = Callable[[list[int], list[Outcome]], None]
Progress = Callable[[int, int, str], None]

#: samples listed per quantity as the worst
WORST_SAMPLES = 5
#: confidence of the requirement probabilities' intervals
CONFIDENCE = 0.95
#: most samples in one task (the resume granularity, and the load balance)
MAX_CHUNK = 32


@dataclass(frozen=True)
class Quantity:
    """A per-sample result: ``shape`` per sample, its axes' coordinate names (keys of
    :attr:`CampaignPlan.coordinates`), SI ``units``."""

    units: str
    long_name: str
    shape: tuple[int, ...] = ()
    dims: tuple[str, ...] = ()


@dataclass
class CampaignPlan:
    subcommand: str                      # results name: <subcommand>_campaign.h5
    n: int
    seed: int
    parameter_names: list[str]
    parameters: F                        # (n, n_parameters) dispersion fractions [1]
    quantities: dict[str, Quantity]
    #: scalar quantities summarised, with the direction that is worse (+1 larger, -1
    #: smaller, 0 larger magnitude)
    summary: dict[str, int]
    #: (name, 0/1 scalar quantity, limit text): probability of meeting each
    requirements: list[tuple[str, str, str]]
    recipe: Any                          # picklable; ``prepare(recipe)`` once per process
    prepare: Callable[[Any], Any]        # module-level functions (pickled by reference)
    evaluate: Callable[[Any, list[dict[str, float]]], list[Outcome]]
    coordinates: dict[str, tuple[Any, str, str]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def values(self, i: int) -> dict[str, float]:
        return {k: float(x) for k, x in zip(self.parameter_names, self.parameters[i],
                                            strict=True)}


def each_sample(fn: Callable[[Any, dict[str, float]], dict[str, Any]], ctx: Any,
                samples: list[dict[str, float]]) -> list[Outcome]:
    """``fn(ctx, values)`` for every sample; an exception becomes that sample's message."""
    out: list[Outcome] = []
    for vals in samples:
        try:
            out.append(fn(ctx, vals))
        except Exception as exc:              # recorded, not fatal (the campaign goes on)
            out.append(_message(exc))
    return out


def _message(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"


_PREPARED: dict[str, Any] = {}


def run_chunk(prepare: Callable[[Any], Any], evaluate: Callable[..., list[Outcome]],
              token: str, recipe: Any, indices: list[int], samples: list[dict[str, float]]
              ) -> tuple[list[int], list[Outcome]]:
    """One task: the prepared context (made once per process and campaign ``token``), then
    every sample of the chunk.  A failing preparation fails each sample of the chunk."""
    ctx = _PREPARED.get(token)
    if ctx is None:
        try:
            ctx = prepare(recipe)
        except Exception as exc:
            return indices, [f"preparing the analysis: {_message(exc)}"] * len(indices)
        _PREPARED.clear()                     # one campaign's context per process
        _PREPARED[token] = ctx
    return indices, evaluate(ctx, samples)


def chunk_size(n_todo: int, workers: int, requested: int | None = None) -> int:
    """Samples per task: as asked, else about four tasks per worker (load balance against a
    slow chunk) and at most :data:`MAX_CHUNK` (a resume loses at most one chunk per
    worker)."""
    if requested:
        return max(1, int(requested))
    return int(min(MAX_CHUNK, max(1, math.ceil(n_todo / (4 * max(1, workers))))))


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def connect(scheduler: str, timeout_s: float = 10.0) -> Any:
    """A ``dask.distributed.Client`` on the scheduler at ``scheduler``; an address that is
    malformed or does not answer within ``timeout_s`` is bad input naming ``--scheduler``
    (exit 2), raised before anything is written."""
    from dask.distributed import Client

    from launcher_cli.errors import ConfigError

    try:
        return Client(scheduler, timeout=timeout_s)
    except (OSError, ValueError, TimeoutError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(f"--scheduler '{scheduler}': cannot connect ({msg})") from None


def cluster_workers(client: Any) -> int:
    """The number of workers the client's scheduler has now (at least 1)."""
    try:
        return max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:           # an old or unusual client: fall back to this machine
        return default_workers()


def _ignore_sigint() -> Any:
    """Ignore SIGINT in this process (its previous handler), where that can be done: from
    the main thread only (else None and nothing changed)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, signal.SIG_IGN)


def _restore_sigint(previous: Any) -> None:
    import signal

    if previous is not None:
        signal.signal(signal.SIGINT, previous)


def execute(plan: CampaignPlan, todo: Sequence[int], sink: Sink, workers: int | None = None,
            scheduler: str | None = None, chunk: int | None = None,
            progress: Progress | None = None, client: Any = None,
            already: tuple[int, int] = (0, 0)) -> tuple[int, int]:
    """Run the samples ``todo`` in chunks and hand each finished chunk to ``sink``.

    ``workers == 1`` without ``scheduler`` or ``client``: serially in this process.  Else on
    Dask: ``client`` if given, the scheduler at ``scheduler``, or a ``LocalCluster`` of
    ``workers`` single-threaded processes (default: one per core).  ``already``: (done,
    failed) before this call (a resume).  Returns (done, failed) after it."""
    todo = sorted(int(i) for i in todo)
    if scheduler is not None and client is None:
        client = connect(scheduler)
        own_client = True
    else:
        own_client = False
    # a remote cluster's size, not this machine's, sizes the chunks
    n_workers = workers or (cluster_workers(client) if client is not None else
                            default_workers())
    size = chunk_size(len(todo), n_workers, chunk)
    chunks = [todo[k:k + size] for k in range(0, len(todo), size)]
    token = uuid.uuid4().hex
    done, failed = already

    def report(indices: list[int], outs: list[Outcome]) -> None:
        nonlocal done, failed
        sink(indices, outs)
        done += len(indices)
        failed += sum(isinstance(o, str) for o in outs)
        if progress:
            progress(done, plan.n, f"{plan.subcommand} campaign: {done}/{plan.n} samples, "
                     f"{failed} failed")

    if progress:
        progress(done, plan.n, f"{plan.subcommand} campaign: {done}/{plan.n} samples")
    if not chunks:
        return done, failed
    if client is None and scheduler is None and n_workers == 1:
        for idx in chunks:
            try:
                res = run_chunk(plan.prepare, plan.evaluate, token, plan.recipe, idx,
                                [plan.values(i) for i in idx])
            except Exception as exc:          # escaped the per-sample guard: the chunk fails
                res = (idx, [f"task failed: {_message(exc)}"] * len(idx))
            report(*res)
        return done, failed
    from dask.distributed import Client, LocalCluster, as_completed

    own: list[Any] = [client] if own_client else []
    try:
        if client is None:
            # the worker processes start with SIGINT ignored (inherited across exec; Python
            # then installs no KeyboardInterrupt handler): a Ctrl-C at the terminal reaches
            # the whole process group, and this process alone answers it (it closes the
            # cluster), instead of every worker printing its traceback.  The workers log at
            # CRITICAL only: a task's failure reaches this process as the future's exception
            # (kept per sample), while what a worker logs at ERROR is transport (a heartbeat
            # to a scheduler that an interrupted run has already closed, printed as a
            # traceback from another process, which no logger here can quieten)
            previous = _ignore_sigint()
            try:
                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                       processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0",
                                       silence_logs=logging.CRITICAL)
            finally:
                _restore_sigint(previous)
            own.append(cluster)
            client = Client(cluster)
            own.insert(0, client)
        recipe = client.scatter(plan.recipe, broadcast=True)
        futures = {client.submit(run_chunk, plan.prepare, plan.evaluate, token, recipe, idx,
                                 [plan.values(i) for i in idx], pure=False): idx
                   for idx in chunks}
        try:
            for fut in as_completed(list(futures)):
                try:
                    res = fut.result()
                except Exception as exc:      # the task raised, or its worker died
                    idx = futures[fut]
                    res = (idx, [f"task failed: {_message(exc)}"] * len(idx))
                report(*res)
        finally:
            client.cancel(list(futures))
    except BaseException:
        # interrupted (Ctrl-C, SIGTERM) or failed: the cluster is torn down mid-work, and
        # its heartbeats and pending messages would log their tracebacks while it closes
        logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
        raise
    finally:
        for obj in own:
            obj.close()
    return done, failed


class CampaignStore(Protocol):
    """Where a campaign's samples are kept while it runs (:func:`run_campaign` drives it)."""

    def todo(self) -> list[int]:
        """The samples not computed yet."""

    def counts(self) -> tuple[int, int]:
        """(done, failed) so far."""

    def write_chunk(self, indices: list[int], outs: list[Outcome]) -> None:
        """Keep one finished chunk."""

    def arrays(self) -> dict[str, F]:
        """Every quantity's per-sample array (NaN where not computed)."""

    def sample_status(self) -> NDArray[np.int8]:
        """Per sample: 0 not run, 1 ok, 2 failed."""

    def errors(self) -> list[tuple[int, str]]:
        """(sample, message) of every failed sample."""

    def finish(self, stats: dict[str, tuple[Any, str, str]]) -> Path:
        """Add the statistics and put the finished campaign in its place; its path."""

    def close(self) -> None:
        """Release the store (a finished or interrupted run)."""


@dataclass
class CampaignOutcome:
    """A finished campaign: its plan, where it was written, its statistics and failures."""

    plan: CampaignPlan
    path: Path
    stats: dict[str, tuple[Any, str, str]]
    errors: list[tuple[int, str]]

    @property
    def n_failed(self) -> int:
        return len(self.errors)


def run_campaign(plan: CampaignPlan, open_store: Callable[[], CampaignStore],
                 workers: int | None = None, scheduler: str | None = None,
                 chunk: int | None = None, progress: Progress | None = None,
                 client: Any = None) -> CampaignOutcome:
    """Run (or resume) a campaign: connect (a bad scheduler address fails before any store
    is opened, so nothing is written), open the store, compute the samples it lacks chunk
    by chunk (:func:`execute`), then hand it the statistics."""
    own = None
    if scheduler is not None and client is None:
        client = own = connect(scheduler)
    try:
        store = open_store()
    except BaseException:
        if own is not None:
            own.close()
        raise
    try:
        execute(plan, store.todo(), store.write_chunk, workers, None, chunk, progress, client,
                already=store.counts())
        stats = statistics(plan, store.arrays(), store.sample_status())
        errors = store.errors()
        path = store.finish(stats)
    finally:
        store.close()
        if own is not None:
            own.close()
    return CampaignOutcome(plan, path, stats, errors)


# ----------------------------------------------------------------------------- statistics

def statistics(plan: CampaignPlan, arrays: dict[str, F], status: NDArray[np.int8]
               ) -> dict[str, tuple[Any, str, str]]:
    """The summary of a finished campaign, as datasets (path under the statistics group ->
    (data, units, long name)): per summary quantity the percentiles, mean, standard
    deviation and the worst samples with their parameters, the Spearman rank correlation
    with every parameter; per requirement the probability of meeting it with its Wilson and
    Clopper-Pearson intervals.  Only the samples that succeeded count."""
    ok = status == 1
    n_ok = int(ok.sum())
    names = list(plan.summary)
    out: dict[str, tuple[Any, str, str]] = {}
    out["percentile"] = (np.array(PERCENTILES), "percent", "percentile")
    out["quantity_names"] = (names, "1", "summarised quantity")
    out["quantity_units"] = ([plan.quantities[q].units for q in names], "1",
                             "units of each summarised quantity (UDUNITS)")
    out["parameter_names"] = (plan.parameter_names or [""], "1", "dispersed parameter")
    p = np.array([percentiles(arrays[q][ok]) for q in names]).reshape(len(names),
                                                                       len(PERCENTILES))
    out["percentiles"] = (p, "1", "percentiles of each quantity (units: the quantity's)")
    for key, fn in (("mean", np.mean), ("std", np.std)):
        vals = []
        for q in names:
            x = arrays[q][ok]
            x = x[np.isfinite(x)]
            vals.append(float(fn(x)) if len(x) else np.nan)
        out[key] = (np.array(vals), "1", f"{key} of each quantity over the finite samples")
    out["n_finite"] = (np.array([int(np.isfinite(arrays[q][ok]).sum()) for q in names]),
                       "1", "samples with a finite value")
    rho = np.full((len(names), max(1, len(plan.parameter_names))), np.nan)
    for a, q in enumerate(names):
        for b in range(len(plan.parameter_names)):
            rho[a, b] = spearman(plan.parameters[ok, b], arrays[q][ok])
    out["rank_correlation"] = (rho, "1", "Spearman rank correlation (quantity, parameter)")
    k = min(WORST_SAMPLES, n_ok)
    worst = np.full((len(names), WORST_SAMPLES), -1, dtype=np.int64)
    for a, q in enumerate(names):
        sign = plan.summary[q]
        x = np.where(ok, arrays[q], np.nan)
        x = np.abs(x) if sign == 0 else x * sign
        good = np.flatnonzero(np.isfinite(x))
        order = good[np.argsort(-x[good], kind="stable")][:k]
        worst[a, :len(order)] = order
    out["worst_samples"] = (worst, "1", "indices of the worst samples per quantity (-1: none)")
    if plan.parameter_names:
        wp = np.where(worst[..., None] >= 0, plan.parameters[np.maximum(worst, 0)], np.nan)
        out["worst_parameters"] = (wp, "1", "their dispersion fractions (quantity, rank, "
                                   "parameter)")
    if plan.requirements:
        rows = []
        for _, q, _ in plan.requirements:
            x = arrays[q][ok]
            n_met = int(np.sum(x > 0.5))
            w = wilson_interval(n_met, n_ok, CONFIDENCE)
            c = clopper_pearson_interval(n_met, n_ok, CONFIDENCE)
            rows.append((n_met, n_met / n_ok if n_ok else np.nan, *w, *c))
        r = np.array(rows, dtype=float)
        out["requirement_names"] = ([x[0] for x in plan.requirements], "1", "requirement")
        out["requirement_limits"] = ([x[2] for x in plan.requirements], "1", "limit")
        out["n_met"] = (r[:, 0].astype(np.int64), "1", "samples meeting the requirement")
        out["probability"] = (r[:, 1], "1", "fraction of the samples meeting it")
        out["wilson_interval"] = (r[:, 2:4], "1", f"Wilson score interval ({CONFIDENCE:.0%})")
        out["clopper_pearson_interval"] = (r[:, 4:6], "1",
                                           f"Clopper-Pearson interval ({CONFIDENCE:.0%})")
    out["n_ok"] = (n_ok, "1", "samples that succeeded")
    out["n_failed"] = (int((status == 2).sum()), "1", "samples that failed")
    return out


def summary_lines(plan: CampaignPlan, stats: dict[str, tuple[Any, str, str]]) -> list[str]:
    """The campaign summary printed after a run."""
    names = stats["quantity_names"][0]
    p = stats["percentiles"][0]
    i5, i50, i95 = (PERCENTILES.index(x) for x in (5.0, 50.0, 95.0))
    lines = [f"{plan.subcommand} campaign: {plan.n} samples (seed {plan.seed}), "
             f"{stats['n_ok'][0]} succeeded, {stats['n_failed'][0]} failed"]
    rho = stats["rank_correlation"][0]
    for a, q in enumerate(names):
        top = ""
        if plan.parameter_names and np.isfinite(rho[a]).any():
            b = int(np.nanargmax(np.abs(rho[a])))
            top = f"; most influential {plan.parameter_names[b]} (rho {rho[a, b]:+.2f})"
        worst = stats["worst_samples"][0][a]
        if worst[0] >= 0:
            vals = ", ".join(f"{k} {x:+.3g}" for k, x in plan.values(int(worst[0])).items())
            top += f"; worst sample {int(worst[0])}" + (f" ({vals})" if vals else "")
        lines.append(f"  {q} [{plan.quantities[q].units}]: 5 % {p[a, i5]:.4g}, median "
                     f"{p[a, i50]:.4g}, 95 % {p[a, i95]:.4g}{top}")
    if "probability" in stats:
        for j, name in enumerate(stats["requirement_names"][0]):
            pr = stats["probability"][0][j]
            lo, hi = stats["clopper_pearson_interval"][0][j]
            lines.append(f"  P({name}) = {pr:.4f} (95 % Clopper-Pearson {lo:.4f} to "
                         f"{hi:.4f}; {stats['n_met'][0][j]} of {stats['n_ok'][0]})")
    return lines + plan.notes
