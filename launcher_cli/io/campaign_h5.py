"""Campaign results: one HDF5 file written incrementally, chunk by chunk, and resumable.

While it runs the campaign lives in ``OUT/<subcommand>_campaign.partial.h5``, with the root
attribute ``complete = 0``; every sample's parameters and spawn key are written at creation,
every finished chunk's results, status and error messages at once (then the file is
flushed).  When every sample has been computed the statistics are added, ``complete`` set
to 1 and the file renamed to ``OUT/<subcommand>_campaign.h5`` (atomic), so a file under the
final name is always a finished campaign and a reader never mistakes a partial one for it.
``--resume`` reopens the partial file, checks that it is the same campaign (config, seed,
number of samples, parameters) and computes only the samples whose status is 0.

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
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli import __version__
from launcher_cli.errors import ConfigError
from launcher_cli.io.h5 import FORMAT_VERSION
from launcher_cli.model.campaign import CampaignPlan, Outcome

__all__ = ["CampaignFile", "campaign_store", "campaign_paths"]

G = "/campaign"


def campaign_paths(out_dir: Path, subcommand: str) -> tuple[Path, Path]:
    """(final, partial) file paths of a campaign."""
    return (out_dir / f"{subcommand}_campaign.h5",
            out_dir / f"{subcommand}_campaign.partial.h5")


def _strings(data: Any) -> tuple[Any, Any]:
    return np.array(list(data), dtype=object), h5py.string_dtype()


class CampaignFile:
    """The partial file of one campaign: created fresh, or reopened for ``--resume``."""

    def __init__(self, path: Path, plan: CampaignPlan, config_yaml: str, command: str,
                 resume: bool, final: Path | None = None) -> None:
        self.path = path
        self.final = final if final is not None else campaign_paths(path.parent,
                                                                    plan.subcommand)[0]
        self.plan = plan
        if resume:
            self.f = self._reopen(config_yaml)
        else:
            self.f = self._create(config_yaml, command)
        self.status = np.asarray(self.f[f"{G}/status"][()])

    def _create(self, config_yaml: str, command: str) -> h5py.File:
        p = self.plan
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(self.path, "w")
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
        f.flush()
        return f

    def _reopen(self, config_yaml: str) -> h5py.File:
        p = self.plan
        if not self.path.exists():
            raise ConfigError(f"{self.path}: --resume: no partial campaign to resume here "
                              "(run without --resume to start one)")
        try:
            f = h5py.File(self.path, "r+")
        except OSError as exc:
            raise ConfigError(f"{self.path}: --resume: the partial file cannot be opened "
                              f"({exc}); it may have been cut mid-write: delete it and start "
                              "again") from None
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
                              "run without --resume to start again")
        f.attrs["resumed"] = int(f.attrs.get("resumed", 0)) + 1
        return f

    def todo(self) -> list[int]:
        return [int(i) for i in np.flatnonzero(self.status == 0)]

    def counts(self) -> tuple[int, int]:
        return int((self.status != 0).sum()), int((self.status == 2).sum())

    def write_chunk(self, indices: list[int], outs: list[Outcome]) -> None:
        """One finished chunk: its results, status and messages, then a flush."""
        order = np.argsort(indices)
        idx = np.asarray(indices, dtype=np.int64)[order]
        outs = [outs[int(k)] for k in order]
        g = self.f[G]
        status = np.array([2 if isinstance(o, str) else 1 for o in outs], dtype=np.int8)
        for qname, qq in self.plan.quantities.items():
            block = np.full((len(idx),) + qq.shape, np.nan)
            for r, o in enumerate(outs):
                if not isinstance(o, str):
                    block[r] = np.asarray(o[qname], dtype=float).reshape(qq.shape)
            g[f"results/{qname}"][idx] = block
        g["error"][idx] = np.array([o if isinstance(o, str) else "" for o in outs],
                                   dtype=object)
        g["status"][idx] = status
        self.status[idx] = status
        self.f.flush()

    def arrays(self) -> dict[str, np.ndarray]:
        return {q: np.asarray(self.f[f"{G}/results/{q}"][()]) for q in self.plan.quantities}

    def sample_status(self) -> np.ndarray:
        return self.status

    def errors(self) -> list[tuple[int, str]]:
        err = self.f[f"{G}/error"][()]
        return [(int(i), (err[i].decode() if isinstance(err[i], bytes) else str(err[i])))
                for i in np.flatnonzero(self.status == 2)]

    def finish(self, stats: dict[str, tuple[Any, str, str]]) -> Path:
        """Write the statistics, mark the file complete and rename it into place."""
        g = self.f[G]
        if "statistics" in g:
            del g["statistics"]
        s = g.create_group("statistics")
        for name, (data, units, ln) in stats.items():
            if isinstance(data, list):
                arr, dt = _strings(data)
                d = s.create_dataset(name, data=arr, dtype=dt)
            else:
                d = s.create_dataset(name, data=np.asarray(data))
            d.attrs["units"] = units
            d.attrs["long_name"] = ln
        self.f.attrs["complete"] = 1
        self.f.close()
        os.replace(self.path, self.final)
        return self.final

    def close(self) -> None:
        if self.f.id.valid:
            self.f.close()


def campaign_store(out_dir: Path, plan: CampaignPlan, config_yaml: str, command: str,
                   resume: bool = False) -> Callable[[], CampaignFile]:
    """The opener of a campaign's file in ``out_dir`` for
    :func:`launcher_cli.model.campaign.run_campaign`: the partial file, created (refused
    where an unfinished campaign is already there) or reopened for ``resume``."""
    final, partial = campaign_paths(out_dir, plan.subcommand)

    def open_file() -> CampaignFile:
        if not resume and partial.exists():
            raise ConfigError(f"{partial}: an unfinished campaign is here: continue it with "
                              "--resume, or delete the file to start again")
        return CampaignFile(partial, plan, config_yaml, command, resume, final)

    return open_file
