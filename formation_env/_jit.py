"""numba set-up shared by the compiled kernels: ``jit`` and ``inline`` decorators.

Why not plain ``numba.njit(cache=True)``: numba checks a cached function against the
timestamp of its own file only, but our kernels inline functions from other files (the
env step inlines geometry, planning and the baseline's layers). Editing one of those files
would leave the env step running the old code from the cache. So the cache lives in a
directory named after a hash of every kernel source (and numba's version): any change,
anywhere, compiles afresh (~10 s once). Location: ``$NUMBA_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME`` or ``~/.cache``, under ``formation_env/numba-<hash>``.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import numba

_ROOT = Path(__file__).resolve().parent
#: Every file whose code or constants end up in a compiled kernel.
KERNEL_SOURCES = (
    _ROOT / "_jit.py",
    _ROOT / "_kernels.py",
    _ROOT / "_geometry_kernel.py",
    _ROOT / "_planning_kernel.py",
    _ROOT / "_rng_kernel.py",
    _ROOT / "_step_kernel.py",
    _ROOT / "geometry.py",  # MIN_DISTANCE, MIN_SIN_BETA
    _ROOT / "planning.py",  # MIN_PATH_SPEED
    _ROOT / "rng.py",  # the stream numbers
    _ROOT.parent / "baselines" / "_kernels.py",
)


def _cache_dir() -> str:
    digest = hashlib.sha256(numba.__version__.encode())
    for path in KERNEL_SOURCES:
        digest.update(path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "formation_env")
    return os.path.join(base, f"numba-{digest.hexdigest()[:16]}")


CACHE_DIR = _cache_dir()


def jit(fn: Callable) -> Callable:
    """``numba.njit(cache=True)`` with the cache in :data:`CACHE_DIR`."""
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = CACHE_DIR  # read once, when the dispatcher sets up its cache
    try:
        return numba.njit(cache=True)(fn)
    finally:
        numba.config.CACHE_DIR = old


def inline(fn: Callable) -> Callable:
    """A compiled helper inlined into its callers (so never cached on its own)."""
    return numba.njit(inline="always")(fn)
