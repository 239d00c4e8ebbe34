"""Campaign results: one HDF5 file written incrementally, chunk by chunk, and resumable.

While it runs the campaign lives in ``OUT/<subcommand>_campaign.partial.h5`` (root
attribute ``complete = 0``: every sample's parameters and spawn key, written once at
creation and never modified after) and its chunk directory
``OUT/<subcommand>_campaign.partial.chunks/``: every finished chunk's results, status and
error messages go to a file of their own there, written under a temporary name, flushed to
disk and renamed into place (atomic), so a write that fails (a full disk, a quota, a kill)
leaves every chunk written before it intact and the campaign resumable.  When every sample
has been computed the final file is written beside it under a temporary name (header,
results, statistics, ``complete = 1``) and renamed to ``OUT/<subcommand>_campaign.h5``;
then the partial file and its chunks are removed.  A file under the final name is always a
finished campaign.  ``--resume`` reopens the partial file, checks that it is the same
campaign (config, seed, number of samples, parameters), reads the chunks (a chunk file cut
by a kill is not there: it never got its name) and computes only the samples not in them.

Layout (``/campaign``): ``sample`` (n) index = spawn key, ``parameter_names``,
``parameters`` (n, n_p) [1], ``status`` (n: 0 not run, 1 ok, 2 failed), ``error`` (n),
``results/<quantity>`` (n, ...) with units, coordinates (``time``, ...), and
``statistics/...`` (percentiles, requirement probabilities with intervals, worst samples,
rank correlations).  Root attributes as :mod:`launcher_cli.io.h5` plus ``complete``; the
``/campaign`` group's ``seed`` and ``n_samples``.

This module only writes what it is handed: :func:`launcher_cli.model.campaign.run_campaign`
schedules the samples and computes the statistics; :func:`campaign_store` gives it the
file to keep them in.
"""

from __future__ import annotations

import datetime as _dt
import errno
import os
import shutil
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli import __version__
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.io.h5 import FORMAT_VERSION
from launcher_cli.model.campaign import CampaignPlan, Outcome

__all__ = ["CampaignFile", "campaign_store", "campaign_paths"]

G = "/campaign"


def campaign_paths(out_dir: Path, subcommand: str) -> tuple[Path, Path]:
    """(final, partial) file paths of a campaign."""
    return (out_dir / f"{subcommand}_campaign.h5",
            out_dir / f"{subcommand}_campaign.partial.h5")


def chunk_dir(partial: Path) -> Path:
    """The directory of a partial campaign's finished chunks."""
    return partial.with_suffix(".chunks")


#: write failures that are the disk's, not lvdyn's: one line naming the path, exit 1
DISK_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG}


def _write_failed(path: Path, exc: OSError, what: str) -> AnalysisError:
    why = os.strerror(exc.errno) if exc.errno else str(exc)
    return AnalysisError(f"{path}: cannot write {what} ({why}); the samples finished "
                         "before are kept: free the space and continue with --resume")


def _strings(data: Any) -> tuple[Any, Any]:
    return np.array(list(data), dtype=object), h5py.string_dtype()


#: the file in a campaign's chunk directory naming the process that writes it
OWNER = "OWNER"


def running_owner(chunks: Path) -> int | None:
    """The process id of a live run that writes the campaign of ``chunks`` (this machine),
    or None (none recorded, or that process is gone)."""
    try:
        host, pid_text = (chunks / OWNER).read_text().split()
        pid = int(pid_text)
    except (OSError, ValueError):
        return None
    if host != os.uname().nodename or pid == os.getpid():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:         # alive, another user's
        return pid
    return pid


def _start_over(partial: Path) -> str:
    return (f"delete {partial} and {chunk_dir(partial)} to start again")


def _claim(chunks: Path) -> None:
    """Record this process as the campaign's writer (and drop the temporaries of the
    writers before it, which are gone)."""
    for t in chunks.glob(".*.tmp"):
        t.unlink(missing_ok=True)
    tmp = chunks / f".{OWNER}.{os.getpid()}"
    tmp.write_text(f"{os.uname().nodename} {os.getpid()}\n")
    os.replace(tmp, chunks / OWNER)


class CampaignFile:
    """The partial file of one campaign: created fresh, or reopened for ``--resume``."""

    def __init__(self, path: Path, plan: CampaignPlan, config_yaml: str, command: str,
                 resume: bool, final: Path | None = None) -> None:
        self.path = path
        self.final = final if final is not None else campaign_paths(path.parent,
                                                                    plan.subcommand)[0]
        self.plan = plan
        self.chunks = chunk_dir(path)
        self.session = uuid.uuid4().hex
        n = plan.n
        self.status = np.zeros(n, dtype=np.int8)
        self.error = np.array([""] * n, dtype=object)
        self.results = {q: np.full((n,) + qq.shape, np.nan) for q, qq in plan.quantities.items()}
        self.sessions: set[str] = set()
        if resume:
            self._reopen(config_yaml)
            self._read_chunks()
        else:
            self._create(config_yaml, command)
        self.sessions.add(self.session)

    def _create(self, config_yaml: str, command: str) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(self.chunks, ignore_errors=True)     # chunks of a deleted partial file
        try:
            # the writer is named before the partial file exists: a run that finds the
            # partial file (or only the chunk directory) finds its live writer too
            self.chunks.mkdir()
            _claim(self.chunks)
            with h5py.File(self.path, "w") as f:
                self._header(f, config_yaml, command)
        except OSError as exc:
            self.path.unlink(missing_ok=True)
            shutil.rmtree(self.chunks, ignore_errors=True)
            if exc.errno in DISK_ERRORS:
                raise _write_failed(self.path, exc, "the campaign file") from None
            raise

    def _header(self, f: h5py.File, config_yaml: str, command: str) -> None:
        p = self.plan
        f.attrs["filetype"] = f"lvdyn/{p.subcommand}_campaign"
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["tool_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        f.attrs["command"] = command
        f.attrs["complete"] = 0
        f.create_dataset("/provenance/config_yaml", data=config_yaml, dtype=h5py.string_dtype())
        f["/provenance/config_yaml"].attrs["long_name"] = "resolved config (YAML)"
        g = f.create_group(G)
        g.attrs["seed"] = p.seed
        g.attrs["n_samples"] = p.n
        g.attrs["sampling"] = ("sample i: numpy SeedSequence(seed, spawn_key=(i,)) (vehicle) "
                               "and spawn_key=(i, 1) (mission); one standard normal per "
                               "dispersion, correlated by the Cholesky factor, then mapped "
                               "to its distribution")

        def put(name: str, data: Any, units: str, long_name: str, **kw: Any) -> h5py.Dataset:
            d = g.create_dataset(name, data=data, **kw)
            d.attrs["units"] = units
            d.attrs["long_name"] = long_name
            return d

        n = p.n
        sample = put("sample", np.arange(n, dtype=np.int64), "1",
                     "sample index = its spawn key under the campaign seed")
        sample.make_scale("sample")
        names, sdt = _strings(p.parameter_names or [""])
        put("parameter_names", names, "1", "dispersed parameter", dtype=sdt)
        put("parameters", p.parameters.reshape(n, len(p.parameter_names)), "1",
            "dispersion fraction per sample and parameter")
        put("status", np.zeros(n, dtype=np.int8), "1", "0 not run, 1 ok, 2 failed")
        put("error", np.array([""] * n, dtype=object), "1", "error message of a failed sample",
            dtype=h5py.string_dtype())
        for cname, (data, units, ln) in p.coordinates.items():
            if isinstance(data, list):
                arr, dt = _strings(data)
                put(cname, arr, units, ln, dtype=dt)
            else:
                put(cname, np.asarray(data), units, ln)
        for qname, qq in p.quantities.items():
            put(f"results/{qname}", np.full((n,) + qq.shape, np.nan), qq.units, qq.long_name,
                chunks=(max(1, min(n, 64)),) + qq.shape if n else None)

    def _reopen(self, config_yaml: str) -> None:
        p = self.plan
        # a live writer first: it may be creating the partial file (its chunk directory
        # comes first) or finishing (the partial file removed before its chunks)
        live = running_owner(self.chunks)
        if live is not None:
            raise ConfigError(f"{self.path}: --resume: process {live} is still running this "
                              "campaign; wait for it to finish, or stop it (Ctrl-C or "
                              "SIGTERM keep its samples) and resume then")
        if not self.path.exists() and self.final.exists():     # e.g. a writer just done
            raise ConfigError(f"{self.path}: --resume: no partial campaign to resume here: "
                              f"the campaign in {self.final} is finished (run without "
                              "--resume to compute it again)")
        if not self.path.exists():
            raise ConfigError(f"{self.path}: --resume: no partial campaign to resume here "
                              "(run without --resume to start one)")
        try:
            f = h5py.File(self.path, "r")
        except OSError as exc:
            raise ConfigError(f"{self.path}: --resume: the partial file cannot be opened "
                              f"({exc}); it may have been cut mid-write: "
                              f"{_start_over(self.path)}") from None
        try:
            stored = f["/provenance/config_yaml"][()]
            stored = stored.decode() if isinstance(stored, bytes) else str(stored)
            why = None
            if stored != config_yaml:
                why = "the config differs"
            elif int(f[G].attrs["seed"]) != p.seed:
                why = f"seed {int(f[G].attrs['seed'])} there, {p.seed} now"
            elif int(f[G].attrs["n_samples"]) != p.n:
                why = f"{int(f[G].attrs['n_samples'])} samples there, {p.n} now"
            elif not np.array_equal(f[f"{G}/parameters"][()],
                                    p.parameters.reshape(p.n, len(p.parameter_names))):
                why = "the sampled parameters differ (another lvdyn version?)"
            elif set(f[f"{G}/results"]) != set(p.quantities):
                why = "the result quantities differ"
        except (KeyError, OSError) as exc:
            f.close()
            raise ConfigError(f"{self.path}: --resume: not a readable partial campaign "
                              f"({exc})") from None
        if why:
            f.close()
            raise ConfigError(f"{self.path}: --resume: this is a different campaign ({why}); "
                              f"resume it with the config, seed and N it was started with, or "
                              f"{_start_over(self.path)}")
        f.close()

    def _read_chunks(self) -> None:
        """The finished chunks of earlier sessions (files under their final names only)."""
        if not self.chunks.is_dir():
            raise ConfigError(f"{self.chunks}: --resume: the partial campaign's chunk "
                              f"directory is missing; {_start_over(self.path)}")
        _claim(self.chunks)
        for c in sorted(self.chunks.glob("chunk-*.npz")):
            with np.load(c, allow_pickle=False) as z:
                idx = z["index"]
                self.status[idx] = z["status"]
                self.error[idx] = z["error"].astype(object)
                for q in self.plan.quantities:
                    self.results[q][idx] = z[f"q_{q}"]
                self.sessions.add(str(z["session"]))

    def todo(self) -> list[int]:
        return [int(i) for i in np.flatnonzero(self.status == 0)]

    def counts(self) -> tuple[int, int]:
        return int((self.status != 0).sum()), int((self.status == 2).sum())

    def write_chunk(self, indices: list[int], outs: list[Outcome]) -> None:
        """One finished chunk, in a file of its own: written under a temporary name,
        flushed to disk, then renamed into place; a failed write leaves no chunk file and
        the ones before it intact."""
        order = np.argsort(indices)
        idx = np.asarray(indices, dtype=np.int64)[order]
        outs = [outs[int(k)] for k in order]
        status = np.array([2 if isinstance(o, str) else 1 for o in outs], dtype=np.int8)
        blocks: dict[str, Any] = {}
        for qname, qq in self.plan.quantities.items():
            block = np.full((len(idx),) + qq.shape, np.nan)
            for r, o in enumerate(outs):
                if not isinstance(o, str):
                    block[r] = np.asarray(o[qname], dtype=float).reshape(qq.shape)
            blocks[f"q_{qname}"] = block
        error = np.array([o if isinstance(o, str) else "" for o in outs], dtype=str)
        final = self.chunks / f"chunk-{int(idx[0]):09d}-{len(idx):05d}.npz"
        tmp = self.chunks / f".{final.name}.{self.session}.tmp"
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, index=idx, status=status, error=error,
                         session=np.array(self.session), **blocks)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError) and exc.errno in DISK_ERRORS:
                raise _write_failed(final, exc, "a finished chunk") from None
            raise
        self.status[idx] = status
        self.error[idx] = error.astype(object)
        for qname in self.plan.quantities:
            self.results[qname][idx] = blocks[f"q_{qname}"]

    def arrays(self) -> dict[str, np.ndarray]:
        return self.results

    def sample_status(self) -> np.ndarray:
        return self.status

    def errors(self) -> list[tuple[int, str]]:
        return [(int(i), str(self.error[i])) for i in np.flatnonzero(self.status == 2)]

    def finish(self, stats: dict[str, tuple[Any, str, str]]) -> Path:
        """The final file: the header copied, the results, status, messages and statistics
        filled in, ``complete = 1``, written under a temporary name and renamed into place;
        then the partial file and its chunks are removed.  A failed write leaves the
        partial campaign as it was (a resume then only writes the final file)."""
        tmp = self.final.with_name(f".{self.final.name}.{self.session}.tmp")
        try:
            shutil.copyfile(self.path, tmp)
            with h5py.File(tmp, "r+") as f:
                g = f[G]
                for q in self.plan.quantities:
                    g[f"results/{q}"][...] = self.results[q]
                g["status"][...] = self.status
                g["error"][...] = self.error
                s = g.create_group("statistics")
                for name, (data, units, ln) in stats.items():
                    if isinstance(data, list):
                        arr, dt = _strings(data)
                        d = s.create_dataset(name, data=arr, dtype=dt)
                    else:
                        d = s.create_dataset(name, data=np.asarray(data))
                    d.attrs["units"] = units
                    d.attrs["long_name"] = ln
                if len(self.sessions) > 1:             # sessions after the first
                    f.attrs["resumed"] = len(self.sessions) - 1
                f.attrs["complete"] = 1
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, self.final)
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError) and exc.errno in DISK_ERRORS:
                raise _write_failed(self.final, exc, "the finished campaign") from None
            raise
        self.path.unlink(missing_ok=True)
        shutil.rmtree(self.chunks, ignore_errors=True)
        return self.final

    def close(self) -> None:
        """Nothing stays open between chunks."""


def campaign_store(out_dir: Path, plan: CampaignPlan, config_yaml: str, command: str,
                   resume: bool = False) -> Callable[[], CampaignFile]:
    """The opener of a campaign's file in ``out_dir`` for
    :func:`launcher_cli.model.campaign.run_campaign`: the partial file, created (refused
    where an unfinished campaign is already there) or reopened for ``resume``."""
    final, partial = campaign_paths(out_dir, plan.subcommand)

    def open_file() -> CampaignFile:
        if not resume:
            # a live writer holds the chunk directory from before its partial file exists
            live = running_owner(chunk_dir(partial))
            if live is not None:
                raise ConfigError(f"{partial}: process {live} is running a campaign into this "
                                  "directory; give this one another --out, or wait for it")
        if not resume and partial.exists():
            raise ConfigError(f"{partial}: an unfinished campaign is here: continue it with "
                              f"--resume, or {_start_over(partial)}")
        return CampaignFile(partial, plan, config_yaml, command, resume, final)

    return open_file
