"""The numba cache of the flight kernels, dropped when a source they compile in changed.

The kernels of this package compile in code and constants of other modules (the integrator
the compiled right-hand side, the right-hand side the geodetic, atmosphere, gravity,
quaternion, interpolation and guidance kernels, all of them the constants of
:mod:`launcher_cli.physics.earth`), but numba's ``cache=True`` checks only the defining
file's time stamp: after an edit of one of those, a cached caller would run the old
physics.  A hash of those sources is kept beside the cache; when it changes, every cache
entry of this package is dropped before anything is loaded (the package's ``__init__``
calls :func:`drop_stale_cache` on import).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["CACHE_DEPENDENCIES", "STAMP", "drop_stale_cache"]

HERE = Path(__file__).resolve().parent
#: The sources the cached kernels compile in: this package's modules and physics/earth.py.
CACHE_DEPENDENCIES = (*sorted(p.name for p in HERE.glob("*.py")), "../earth.py")
#: The file beside the cache holding the hash of :data:`CACHE_DEPENDENCIES`.
STAMP = "flight.dependencies"


def drop_stale_cache(where: Path | None = None) -> bool:
    """Remove this package's numba cache files if the sources they compile in changed since
    they were written (True if removed).

    Parameters
    ----------
    where
        The cache directory (default ``__pycache__`` of this package; a NUMBA_CACHE_DIR
        elsewhere is not handled).  A read-only install is left alone.
    """
    cache = where if where is not None else HERE / "__pycache__"
    try:
        digest = hashlib.sha256(b"".join((HERE / n).read_bytes()
                                         for n in CACHE_DEPENDENCIES)).hexdigest()
        stamp = cache / STAMP
        if stamp.exists() and stamp.read_text() == digest:
            return False
        removed = False
        for f in cache.glob("*.nb[ic]"):
            f.unlink(missing_ok=True)
            removed = True
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
        return removed
    except OSError:
        return False
