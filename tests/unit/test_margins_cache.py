"""The margins cache (``$LVDYN_MARGINS_CACHE``: what ``make report`` shares between margins
and filter-opt): an entry is the report the call would return, found again only for the same
arguments and code, and the cache stays bounded.

Test: reference, tolerance, why

- test_a_cached_report_is_the_computed_one: the uncached call's report; exact (the pickled
  object round-trips bit for bit), and the second call must not compute at all.
- test_other_arguments_or_a_damaged_entry_are_computed_again: the uncached call; exact.
- test_prune_keeps_the_newest_entries: the entries' write times set here; exact counts.
"""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from launcher_cli.analyses.stability import evaluation as E
from launcher_cli.physics.margins import loop_margins


def _loop(k: float = 1.0) -> tuple[tuple[np.ndarray, ...], float]:
    """A stable second-order loop k / (s^2 + s + 1) in state space, with a 10 ms delay."""
    a = np.array([[0.0, 1.0], [-1.0, -1.0]])
    b = np.array([[0.0], [k]])
    c = np.array([[1.0, 0.0]])
    d = np.zeros((1, 1))
    return (a, b, c, d), 0.01


def _bits(rep: object) -> bytes:
    """A report's bytes as the cache stores them, after one round trip (an object read back
    from a pickle pickles alike)."""
    return pickle.dumps(pickle.loads(pickle.dumps(rep, protocol=4)), protocol=4)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(E.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(E, "_CODE", b"test-code")
    monkeypatch.setattr(E, "_PRUNED", False)
    return tmp_path


def test_a_cached_report_is_the_computed_one(cache):
    abcd, delay = _loop()
    ref = loop_margins(abcd, delay)
    first = E._memo(loop_margins, abcd, delay)
    assert len(list(cache.glob("*/*.pkl"))) == 1

    def must_not_run(*args, **kw):
        raise AssertionError("computed although cached")

    must_not_run.__module__, must_not_run.__qualname__ = (loop_margins.__module__,
                                                          loop_margins.__qualname__)
    again = E._memo(must_not_run, abcd, delay)
    # the same object, field for field and bit for bit (same process, same operations),
    # each compared through the cache's own serialisation
    assert _bits(again) == _bits(first) == _bits(ref)


def test_other_arguments_or_a_damaged_entry_are_computed_again(cache):
    abcd, delay = _loop()
    E._memo(loop_margins, abcd, delay)
    other, _ = _loop(2.0)
    rep = E._memo(loop_margins, other, delay)
    assert _bits(rep) == _bits(loop_margins(other, delay))
    assert len(list(cache.glob("*/*.pkl"))) == 2
    for p in cache.glob("*/*.pkl"):
        p.write_bytes(b"not a pickle")
    assert _bits(E._memo(loop_margins, abcd, delay)) == _bits(loop_margins(abcd, delay))


def test_prune_keeps_the_newest_entries(tmp_path):
    for i in range(10):
        p = tmp_path / f"{i:02d}" / f"{i:02d}entry.pkl"
        p.parent.mkdir()
        p.write_bytes(b"x")
        os.utime(p, (1000.0 + i, 1000.0 + i))
    stale = tmp_path / "00" / ".00entry.pkl.123.tmp"
    stale.write_bytes(b"x")
    os.utime(stale, (1000.0, 1000.0))
    assert E.prune_cache(tmp_path, keep=4) == 7            # 6 oldest entries + the temporary
    kept = sorted(p.name for p in tmp_path.glob("*/*"))
    assert kept == [f"{i:02d}entry.pkl" for i in range(6, 10)]
