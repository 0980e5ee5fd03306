"""The plant: vehicle parameters, state layout, numba kernels, the Plant API.

numba's on-disk cache checks only the source file of each cached function, not the files of
the functions it calls: an edited ``_kernels.rhs`` would run stale inside a cached
``_integrator.advance``. The cache therefore lives in a directory named by a hash of all the
jitted sources, so any edit of either file compiles everything afresh.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_JITTED_SOURCES = ("_kernels.py", "_integrator.py", "state.py", "params.py", "coupled.py")


def kernel_cache_dir() -> str:
    """Where numba keeps the compiled kernels of these sources (``hstv-hil doctor``)."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b"".join((here / f).read_bytes() for f in _JITTED_SOURCES))
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "hstv-hil"
    )
    return os.path.join(base, f"kernels-{digest.hexdigest()[:16]}")


numba.config.CACHE_DIR = kernel_cache_dir()  # type: ignore[attr-defined]  # read at each @njit
