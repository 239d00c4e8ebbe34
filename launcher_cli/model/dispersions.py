"""Dispersion sampling: seeded, correlated draws of ``vehicle.dispersions`` (and the
mission's), and the vertices of a dispersion box.  Shared by ``margins``, ``filter-opt``,
``sdre-fos-sim`` and every campaign.

Families (:func:`expand_members`): ``sensor_slope`` and ``effector_displacement`` stand for
one dispersion per sensor unit and mode (per mode), each drawn independently; a consumer
expands them with the flight points' member names
(:func:`launcher_cli.physics.pitch_loop.member_keys`, or
:func:`launcher_cli.model.flight_point.vehicle_dispersions` from the config) before drawing.

The case set (:func:`vertex_set`): with the field's ~15 dispersions (and per-unit slopes) the
2^N corners of the box are far too many.  :func:`vertex_set` gives every dispersion's
extremes one at a time (its scan points for a ``search`` dispersion) and all the corners of a
small named subset, so its size is ``sum_k n_k + 2^m`` (n_k = 2, or the scan points; m the
subset's size), linear in N.  What it guarantees: every dispersion at each end of its range
with the others nominal (the worst case of a margin that is monotone in each dispersion and
in which they do not interact, e.g. one unit's slope error against a blend that cancels a
mode), every combination of ends of the named subset, and the worst of a scanned
dispersion to within its scan step; it does not guarantee the worst corner of dispersions
that interact outside the subset, which the Monte Carlo verification covers."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config.schema import MEMBER_FAMILIES
from launcher_cli.physics.statistics import correlate, from_standard_normal

__all__ = ["correlation_matrix", "dispersion_sample", "vertex_half_width", "dispersion_draws",
           "sample_matrix", "FAMILIES", "expand_members", "scan_points", "vertex_set"]

#: Dispersion keys that stand for one dispersion per member (sensor unit and mode, or mode).
FAMILIES = MEMBER_FAMILIES

F = NDArray[np.float64]


def correlation_matrix(keys: list[str], correlations: Sequence[Any] = ()) -> F:
    """The correlation matrix (len(keys), len(keys)) of the standard normals behind the
    dispersions ``keys``, from ``{a, b, rho}`` entries (the schema checks it).

    Parameters
    ----------
    keys : list of str
        The dispersion keys, in the order of the matrix's rows.
    correlations : sequence of Correlation, default ()
        Entries with ``a``, ``b`` (keys of ``keys``) and their correlation ``rho`` [1].

    Returns
    -------
    ndarray
        The symmetric correlation matrix [1], ones on the diagonal.

    Raises
    ------
    KeyError
        When an entry names a key not in ``keys`` (the schema refuses such a config first).
    """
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
    truncated normal: :func:`launcher_cli.physics.statistics.from_standard_normal`).

    Parameters
    ----------
    dispersions : dict of str to Dispersion
        The dispersions by key (``kind``, ``sigma_fraction`` or ``range_fraction`` [1],
        ``truncation_sigmas`` [1]); a ``search`` dispersion is drawn as a uniform.
    seed : int
        The set's seed.
    index : int
        The draw's index in the set (0, 1, ...).
    correlations : sequence of Correlation, default ()
        Correlations [1] of the standard normals (:func:`correlation_matrix`).
    stream : int, optional
        An independent stream of the same draw; None: the main stream.

    Returns
    -------
    dict of str to float
        Each dispersion's draw ``d``, a fraction [1] of its parameter's nominal value.

    """
    keys = list(dispersions)
    key = (index,) if stream is None else (index, stream)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
    z = rng.standard_normal(len(keys))
    if correlations:
        z = correlate(z, correlation_matrix(keys, correlations))
    out = {}
    for k, zk in zip(keys, z, strict=True):
        d = dispersions[k]
        kind = "uniform" if d.kind == "search" else d.kind
        spread = float((d.range_fraction if kind == "uniform" else d.sigma_fraction) or 0.0)
        out[k] = float(from_standard_normal(zk, kind, spread, d.truncation_sigmas))
    return out


def vertex_half_width(d: Any, normal_vertex_sigmas: float) -> float:
    """The vertex of one dispersion (a fraction): a uniform's range; a normal's
    ``normal_vertex_sigmas`` sigma; a truncated normal's the same, but never beyond its
    truncation (its support ends there).

    Parameters
    ----------
    d : Dispersion
        The dispersion (``kind``, ``sigma_fraction`` or ``range_fraction`` [1],
        ``truncation_sigmas`` [1]).
    normal_vertex_sigmas : float
        Where a normal's vertex lies, in standard deviations [1].

    Returns
    -------
    float
        The half-width of the box in this dispersion, a fraction [1] (0 when its spread is
        not given).
    """
    if d.kind in ("uniform", "search"):
        return float(d.range_fraction or 0.0)
    k = float(normal_vertex_sigmas)
    if d.kind == "truncated_normal" and d.truncation_sigmas is not None:
        k = min(k, float(d.truncation_sigmas))
    return k * float(d.sigma_fraction or 0.0)


def dispersion_draws(dispersions: dict[str, Any], n: int, seed: int,
                     correlations: Sequence[Any] = ()) -> list[dict[str, float]]:
    """``n`` seeded draws (fractions) from ``vehicle.dispersions``
    (:func:`dispersion_sample` for 0..n-1; ``margins`` and ``sdre-fos-sim``).

    Parameters
    ----------
    dispersions : dict of str to Dispersion
        The dispersions by key.
    n : int
        Number of draws.
    seed : int
        The set's seed.
    correlations : sequence of Correlation, default ()
        Correlations [1] of the standard normals.

    Returns
    -------
    list of dict of str to float
        Draw 0..n-1, each dispersion a fraction [1].
    """
    return [dispersion_sample(dispersions, seed, i, correlations) for i in range(n)]


def sample_matrix(dispersions: dict[str, Any], correlations: Any, n: int, seed: int,
                  stream: int | None) -> tuple[list[str], np.ndarray]:
    """The dispersion names and the (n, len(names)) matrix of samples 0..n-1
    (:func:`dispersion_sample` with ``stream``), for a campaign plan.

    Parameters
    ----------
    dispersions : dict of str to Dispersion
        The dispersions by key.
    correlations : sequence of Correlation
        Correlations [1] of the standard normals (empty: independent).
    n : int
        Number of samples.
    seed : int
        The set's seed.
    stream : int or None
        The stream of :func:`dispersion_sample` (None: the main stream).

    Returns
    -------
    names : list of str
        The dispersion keys, in the order of ``dispersions``.
    samples : ndarray
        Sample ``i``'s fraction [1] of dispersion ``names[j]`` at ``[i, j]``, shape
        (n, len(names)).
    """
    names = list(dispersions)
    rows = [dispersion_sample(dispersions, seed, i, correlations, stream) for i in range(n)]
    return names, np.array([[r[k] for k in names] for r in rows]).reshape(n, len(names))


def expand_members(dispersions: dict[str, Any], members: dict[str, list[str]]
                   ) -> dict[str, Any]:
    """``dispersions`` with each family (:data:`FAMILIES`) replaced, in place, by one
    dispersion per member of ``members[family]`` (e.g. ``sensor_slope[imu.blend,bending_1]``)
    with the family's distribution; a member given in ``dispersions`` itself keeps its own.
    A family without members is dropped; a member key without its family stays as given.

    Parameters
    ----------
    dispersions : dict of str to Dispersion
        The dispersions by key, families (:data:`FAMILIES`) among them.
    members : dict of str to list of str
        The member keys of each family (e.g.
        :func:`launcher_cli.model.flight_point.dispersion_members`).

    Returns
    -------
    dict of str to Dispersion
        The dispersions with the families expanded, in the order of ``dispersions``.
    """
    out: dict[str, Any] = {}
    for k, d in dispersions.items():
        if k in FAMILIES:
            for m in members.get(k, []):
                out[m] = dispersions.get(m, d)
        elif k not in out:
            out[k] = d
    return out


def scan_points(d: Any, normal_vertex_sigmas: float = 3.0) -> F:
    """The values (fractions) a verdict judges of one dispersion: a ``search`` dispersion's
    ``search_points`` values evenly over ``[-range, +range]`` (ends included; an odd count
    includes 0); any other kind's two vertices ``-h, +h`` (:func:`vertex_half_width`).

    Parameters
    ----------
    d : Dispersion
        The dispersion.
    normal_vertex_sigmas : float, default 3.0
        Where a normal's vertex lies, in standard deviations [1].

    Returns
    -------
    ndarray
        The values, fractions [1], in increasing order.
    """
    if d.kind == "search":
        r = float(d.range_fraction or 0.0)
        return np.linspace(-r, r, int(d.search_points))
    h = vertex_half_width(d, normal_vertex_sigmas)
    return np.array([-h, h])


def vertex_set(dispersions: dict[str, Any], normal_vertex_sigmas: float = 3.0,
               corners: Sequence[str] = (), max_corner_keys: int = 10
               ) -> list[tuple[str, dict[str, float]]]:
    """A bounded case set of a dispersion box (module docstring): each dispersion's
    :func:`scan_points` one at a time (``"<key>=<value>"``), then every corner of the
    dispersions named in ``corners`` (``"corner+-+"``, signs in the order given).  The
    nominal case is not included; cases equal to an earlier one are dropped (a zero-width
    dispersion).  ``corners`` must name dispersions of ``dispersions``, at most
    ``max_corner_keys`` of them (2^m cases).

    Parameters
    ----------
    dispersions : dict of str to Dispersion
        The dispersions by key (families already expanded).
    normal_vertex_sigmas : float, default 3.0
        Where a normal's vertex lies, in standard deviations [1].
    corners : sequence of str, default ()
        The keys whose corners are all taken, in the order of the names' signs.
    max_corner_keys : int, default 10
        Largest number of keys ``corners`` may name.

    Returns
    -------
    list of (str, dict of str to float)
        Each case's name and the fraction [1] of each dispersion it moves (the others
        nominal, 0).

    Raises
    ------
    ValueError
        When ``corners`` names a key that is not in ``dispersions`` or more than
        ``max_corner_keys`` keys.
    """
    bad = [k for k in corners if k not in dispersions]
    if bad:
        raise ValueError(f"corner dispersions {', '.join(bad)} are not dispersions here")
    if len(corners) > max_corner_keys:
        raise ValueError(f"{len(corners)} corner dispersions: at most {max_corner_keys} "
                         f"({2 ** max_corner_keys} corners)")
    cases: list[tuple[str, dict[str, float]]] = []
    seen: set[tuple[tuple[str, float], ...]] = {()}
    def add(name: str, vals: dict[str, float]) -> None:
        key = tuple(sorted((k, v) for k, v in vals.items() if v != 0.0))
        if key not in seen:
            seen.add(key)
            cases.append((name, vals))
    for k, d in dispersions.items():
        for x in scan_points(d, normal_vertex_sigmas):
            add(f"{k}={float(x):+.4g}", {k: float(x)})
    half = {k: vertex_half_width(dispersions[k], normal_vertex_sigmas) for k in corners}
    for signs in itertools.product((-1.0, 1.0), repeat=len(corners)):
        if not corners:
            break
        tag = "".join("+" if s > 0 else "-" for s in signs)
        add(f"corner{tag}", {k: s * half[k] for k, s in zip(corners, signs, strict=True)})
    return cases
