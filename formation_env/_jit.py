"""numba set-up shared by the compiled kernels: ``jit`` and ``inline`` decorators.

Why not plain ``numba.njit(cache=True)``: numba checks a cached function against its own
file only, but our kernels inline functions from other files (the env step inlines
geometry, planning and the baseline's layers). Editing one of those files would leave the
env step running the old code from the cache. So the cache lives in a directory named
after a hash of every kernel source (and numba's version): any change, anywhere, compiles
afresh (~10 s once).

Where, decided once per process (at the first :func:`jit`), by creating the directory and
writing and removing a probe file in it:

1. ``$NUMBA_CACHE_DIR/numba-<hash>`` if that variable is set, else
   ``$XDG_CACHE_HOME/formation_env/numba-<hash>`` (``~/.cache`` without ``XDG_CACHE_HOME``);
2. if that cannot be written (read-only home, no home, unwritable ``NUMBA_CACHE_DIR``):
   ``<tempfile.gettempdir()>/formation_env-<uid>/numba-<hash>``, used only if that
   per-user directory is this user's and private to them (numba's cache files are
   pickles: a directory someone else can write would let them run code in our process);
3. if neither can be written: no cache, the kernels compile in memory in every process.

Cases 2 and 3 warn once per process (:class:`KernelCacheWarning`), naming the directory
that could not be written and the fix (point ``NUMBA_CACHE_DIR`` to a writable directory).

Only that directory is ever used. numba's own ``cache=True`` tries a list of places and
silently falls back from an unwritable ``NUMBA_CACHE_DIR`` to ``__pycache__`` beside the
sources or to a user-wide cache, both keyed on the function's own file only: stale code
after an edit of an inlined callee, or a crash when none is writable. So each kernel gets a
numba cache whose only locator is our directory, and a cache that later fails to load or
save (directory removed, disk full) compiles afresh instead of failing the call.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import stat
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path

import numba
from numba.core import caching, registry

_ROOT = Path(__file__).resolve().parent
#: Every file whose code or constants end up in a compiled kernel: each layer's
#: ``kernels.py`` and the ``constants.py`` it shares with its numpy side (kernels import
#: nothing else of the project but this module and each other; the architecture test checks).
KERNEL_SOURCES = (_ROOT / "_jit.py", *sorted(_ROOT.glob("*/kernels.py")),
                  *sorted(_ROOT.glob("*/constants.py")))


class KernelCacheWarning(UserWarning):
    """The compiled kernels cannot be cached where asked (issued at most once per process)."""


def preferred_base() -> str | None:
    """``$NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/formation_env`` or ``~/.cache/formation_env``.

    ``numba.config.CACHE_DIR`` stands in for an unset ``NUMBA_CACHE_DIR`` (numba also fills
    it from ``.numba_config.yaml``). None when there is no home directory (``~`` unexpanded).
    """
    explicit = os.environ.get("NUMBA_CACHE_DIR") or numba.config.CACHE_DIR
    if explicit:
        return explicit
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return os.path.join(xdg, "formation_env")
    home = os.path.expanduser("~")
    # An unexpanded "~" would be a directory named "~" in the working directory.
    return os.path.join(home, ".cache", "formation_env") if os.path.isabs(home) else None


def cache_dir_for(sources: Iterable[Path] | None = None, base: str | None = None) -> str:
    """``<base>/numba-<hash>``: the hash covers numba's version and every file of ``sources``.

    ``sources`` defaults to :data:`KERNEL_SOURCES` (read at call time, so tests can extend
    it), ``base`` to :func:`preferred_base` (OSError if there is none).
    """
    digest = hashlib.sha256(numba.__version__.encode())
    for path in KERNEL_SOURCES if sources is None else sources:
        digest.update(Path(path).read_bytes())
    if base is None:
        base = preferred_base()
        if base is None:
            raise OSError("no home directory and NUMBA_CACHE_DIR is not set")
    return os.path.join(base, f"numba-{digest.hexdigest()[:16]}")


def _probe(path: str) -> None:
    """Raise OSError unless ``path`` can be created and a file written and removed in it."""
    os.makedirs(path, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
        pass


def _temp_base() -> str:
    """``<tmp>/formation_env-<uid>`` (no uid on Windows, whose temp directory is per-user)."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    return os.path.join(tempfile.gettempdir(), "formation_env" if uid is None else f"formation_env-{uid}")


def _make_private(base: str) -> None:
    """Create ``base`` if need be; OSError unless it is a directory only this user can write."""
    os.makedirs(base, mode=0o700, exist_ok=True)
    if hasattr(os, "getuid"):
        st = os.lstat(base)  # lstat: a symlink planted by someone else is rejected too
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:
            raise PermissionError(f"not a directory only this user can write: {base}")


def _reason(err: OSError) -> str:
    return err.strerror or str(err)


def _decide() -> tuple[str | None, str | None]:
    """(cache directory or None for none, warning or None) -- see the module docstring."""
    base = preferred_base()
    if base is None:
        failed = "no home directory for the compiled-kernel cache"
    else:
        preferred = None
        try:
            preferred = cache_dir_for(base=base)
            _probe(preferred)
            return preferred, None
        except OSError as err:
            failed = f"cannot write the compiled-kernel cache {preferred or base} ({_reason(err)})"
    fallback = None
    try:
        fallback = cache_dir_for(base=_temp_base())  # gettempdir() raises if there is none
        _make_private(os.path.dirname(fallback))
        _probe(fallback)
    except OSError as err:
        return None, (f"{failed}, nor {fallback or 'a temporary directory'} ({_reason(err)}); compiling "
                      "the kernels in memory in every process. Set NUMBA_CACHE_DIR to a writable "
                      "directory to cache them.")
    return fallback, (f"{failed}; caching the compiled kernels in {fallback} instead. "
                      "Set NUMBA_CACHE_DIR to a writable directory to choose where.")


_location: tuple[str | None] | None = None  # (cache directory or None), once decided
_warned = False


def _warn_once(message: str, stacklevel: int) -> None:
    """One warning about the cache per process, whatever goes wrong how often."""
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(f"formation_env: {message}", KernelCacheWarning, stacklevel=stacklevel + 1)


def cache_dir() -> str | None:
    """The directory the kernels are cached in for this process (None: compiled in memory)."""
    global _location
    if _location is None:
        directory, message = _decide()
        _location = (directory,)
        if message:
            _warn_once(message, stacklevel=3)  # the kernel module decorating, via jit()
    return _location[0]


# public from numba 0.60 on, underscored before
_UserLocator = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator


class _HashKeyedLocator(_UserLocator):
    """numba's ``NUMBA_CACHE_DIR`` locator, but always in :func:`cache_dir`."""

    def __init__(self, py_func: Callable, py_file: str) -> None:
        super().__init__(py_func, py_file)
        root = cache_dir()
        assert root is not None, "jit() attaches a cache only when there is a directory"
        self._cache_path = os.path.join(root, self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str) -> _HashKeyedLocator | None:
        # No per-function probe: the directory was probed once; a later failure to save
        # is handled by _HashKeyedCache.
        return cls(py_func, py_file) if os.path.isfile(py_file) else None


class _HashKeyedCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_HashKeyedLocator]  # not numba's list, which falls back to __pycache__

    def __init__(self, py_func: Callable) -> None:
        # NUMBA_CACHE_LOCATOR_CLASSES would replace our list (and bring the fallbacks back).
        override = getattr(numba.config, "CACHE_LOCATOR_CLASSES", "")
        numba.config.CACHE_LOCATOR_CLASSES = ""
        try:
            super().__init__(py_func)
        finally:
            numba.config.CACHE_LOCATOR_CLASSES = override
        if not isinstance(self.locator, _HashKeyedLocator):  # a numba upgrade changed the above
            raise RuntimeError(f"numba picked {type(self.locator).__name__} for {py_func.__qualname__}, "
                               "not formation_env's source-hash-keyed cache")


class _HashKeyedCache(caching.FunctionCache):
    """numba's per-function cache in our directory; I/O errors mean a miss, not a failure."""

    _impl_class = _HashKeyedCacheImpl

    def load_overload(self, sig: object, target_context: object) -> object | None:
        try:
            found = super().load_overload(sig, target_context)
        except OSError:
            found = None  # unreadable: compile afresh
        if found is None:
            _announce_compiling()
        return found

    def save_overload(self, sig: object, data: object) -> None:
        try:
            super().save_overload(sig, data)
        except OSError as err:  # e.g. the directory was removed or became read-only since
            _warn_once(f"cannot save a compiled kernel in {self.cache_path} ({_reason(err)}); it "
                       "compiles again in the next process. Set NUMBA_CACHE_DIR to a writable "
                       "directory.", stacklevel=1)  # here: numba's frames above mean nothing


_announced = False


def _announce_compiling() -> None:
    """One line on stderr at the first cache miss of a process: the silent ~50 s of a cold
    start looked like a hang (``formation-env warmup`` compiles everything ahead)."""
    global _announced
    if not _announced:
        _announced = True
        print(f"formation_env: compiling the kernels once for this machine and version (~1 min; cache "
              f"{cache_dir()})", file=sys.stderr, flush=True)


def jit(fn: Callable | None = None, *, nogil: bool = False, ieee_division: bool = False) -> Callable:
    """``numba.njit`` cached in :func:`cache_dir` (in memory if there is none); ``@jit`` or
    ``@jit(nogil=True)`` (releases the GIL while it runs, for callers on several threads).

    ``ieee_division=True``: numba's ``error_model="numpy"`` (x / 0 is inf or NaN) instead of
    Python's ZeroDivisionError, for a kernel whose every divisor is guarded or comes from
    validated configuration (the env step). Why there: each division's zero test has a
    raising exit, and numba's reference-count pruner cannot remove the incref/decref pair
    of an array row passed to an inlined helper across such an exit; the step kept ~14
    atomic refcount operations per formation, "numpy" leaves ~8 (benchmarks/refcounts.py) and the
    same bits (scripts/env_fingerprint.py; tests/test_kernels_error_model.py). The numpy
    APIs' batch kernels keep Python's model: a user's zero divisor there still raises."""
    if fn is None:
        return lambda f: jit(f, nogil=nogil, ieee_division=ieee_division)
    dispatcher = numba.njit(nogil=nogil, error_model="numpy" if ieee_division else "python")(fn)
    # Not a dispatcher under NUMBA_DISABLE_JIT; a function without a source file has no stamp.
    if isinstance(dispatcher, registry.CPUDispatcher) and os.path.isfile(inspect.getfile(fn)) \
            and cache_dir() is not None:
        dispatcher._cache = _HashKeyedCache(dispatcher.py_func)  # what enable_caching() does
    return dispatcher


def inline(fn: Callable) -> Callable:
    """A compiled helper inlined into its callers (so never cached on its own)."""
    return numba.njit(inline="always")(fn)
