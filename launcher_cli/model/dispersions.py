"""Dispersion sampling: seeded, correlated draws of ``vehicle.dispersions`` (and the
mission's), and the vertices of a dispersion box.  Shared by ``margins``, ``filter-opt``,
``sdre-fos-sim`` and every campaign."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.statistics import correlate, from_standard_normal

__all__ = ["correlation_matrix", "dispersion_sample", "vertex_half_width", "dispersion_draws",
           "sample_matrix"]

F = NDArray[np.float64]


def correlation_matrix(keys: list[str], correlations: Sequence[Any] = ()) -> F:
    """The correlation matrix (len(keys), len(keys)) of the standard normals behind the
    dispersions ``keys``, from ``{a, b, rho}`` entries (the schema checks it)."""
    m = np.eye(len(keys))
    idx = {k: i for i, k in enumerate(keys)}
    for c in correlations:
        m[idx[c.a], idx[c.b]] = m[idx[c.b], idx[c.a]] = float(c.rho)
    return m


def dispersion_sample(dispersions: dict[str, Any], seed: int, index: int,
                      correlations: Sequence[Any] = (), stream: int | None = None
                      ) -> dict[str, float]:
    """Draw ``index`` (fractions) of a seeded set: one generator from
    ``SeedSequence(seed, spawn_key=(index,))`` (identical to ``SeedSequence(seed).spawn(n)
    [index]``, so a draw depends neither on how many there are nor on who draws it; with
    ``stream`` s, ``spawn_key=(index, s)``: an independent stream of the same sample, e.g.
    the mission's dispersions beside the vehicle's), one
    standard normal per dispersion in the config's order, correlated through the Cholesky
    factor of ``correlations``, then each mapped to its own distribution (normal, uniform,
    truncated normal: :func:`launcher_cli.physics.statistics.from_standard_normal`)."""
    keys = list(dispersions)
    key = (index,) if stream is None else (index, stream)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
    z = rng.standard_normal(len(keys))
    if correlations:
        z = correlate(z, correlation_matrix(keys, correlations))
    out = {}
    for k, zk in zip(keys, z, strict=True):
        d = dispersions[k]
        spread = float((d.range_fraction if d.kind == "uniform" else d.sigma_fraction) or 0.0)
        out[k] = float(from_standard_normal(zk, d.kind, spread, d.truncation_sigmas))
    return out


def vertex_half_width(d: Any, normal_vertex_sigmas: float) -> float:
    """The vertex of one dispersion (a fraction): a uniform's range; a normal's
    ``normal_vertex_sigmas`` sigma; a truncated normal's the same, but never beyond its
    truncation (its support ends there)."""
    if d.kind == "uniform":
        return float(d.range_fraction or 0.0)
    k = float(normal_vertex_sigmas)
    if d.kind == "truncated_normal" and d.truncation_sigmas is not None:
        k = min(k, float(d.truncation_sigmas))
    return k * float(d.sigma_fraction or 0.0)


def dispersion_draws(dispersions: dict[str, Any], n: int, seed: int,
                     correlations: Sequence[Any] = ()) -> list[dict[str, float]]:
    """``n`` seeded draws (fractions) from ``vehicle.dispersions``
    (:func:`dispersion_sample` for 0..n-1; ``margins`` and ``sdre-fos-sim``)."""
    return [dispersion_sample(dispersions, seed, i, correlations) for i in range(n)]


def sample_matrix(dispersions: dict[str, Any], correlations: Any, n: int, seed: int,
                  stream: int | None) -> tuple[list[str], np.ndarray]:
    """The dispersion names and the (n, len(names)) matrix of samples 0..n-1
    (:func:`dispersion_sample` with ``stream``), for a campaign plan."""
    names = list(dispersions)
    rows = [dispersion_sample(dispersions, seed, i, correlations, stream) for i in range(n)]
    return names, np.array([[r[k] for k in names] for r in rows]).reshape(n, len(names))
