"""Atomic, strict output files: a result file is either the old one or the complete new one.

Every writer goes to a temporary file in the destination's directory (same file system,
so ``os.replace`` is atomic) and renames it over the destination only once it is
complete; an error or Ctrl-C part-way removes the temporary file and leaves the
destination untouched. JSON is strict (no NaN/Infinity, which ``json.loads`` of other
languages rejects): non-finite values must be made ``None`` on purpose first.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write_json", "atomic_write_text", "finite_or_none", "strict_json"]


def _create_temp(path: Path) -> Path:
    """A new empty file ``.NAME.tmpXXXXXXXX.SUFFIX`` beside ``path``. The suffix is kept
    because writers infer the format from it (matplotlib) or append one (SB3 adds .zip)."""
    for _ in range(100):
        tmp = path.with_name(f".{path.stem}.tmp{secrets.token_hex(4)}{path.suffix}")
        try:
            # mode 0o666 through the umask, like an ordinary new file (mkstemp gives 0o600)
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"no free temporary name beside {path}")


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s new content to; on a clean exit it
    replaces ``path`` (flushed to disk first), on any exception (KeyboardInterrupt too) it
    is deleted and ``path`` keeps its old content.

    A symlink is followed (its target gets the new content, the link stays); an existing
    non-regular file (a device, a FIFO: ``/dev/full``, ``/dev/stdout``) is refused with an
    OSError rather than replaced by a regular file."""
    path = Path(os.path.realpath(path))
    if path.exists() and not path.is_file():
        raise IsADirectoryError(f"{path} is a directory") if path.is_dir() else \
            OSError(f"{path} is not a regular file; refusing to replace it")
    tmp = _create_temp(path)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)  # the data is on disk before the name points at it
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)


def _to_builtin(obj: Any) -> Any:
    """json.dumps fallback for numpy scalars and arrays."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def strict_json(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text (ValueError on NaN or infinity), newline-terminated."""
    return json.dumps(obj, indent=indent, allow_nan=False, default=_to_builtin) + "\n"


def atomic_write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> None:
    """Write ``obj`` as strict JSON to ``path`` atomically (serialised before any file is
    touched, so a non-finite value fails without a trace on disk)."""
    atomic_write_text(path, strict_json(obj, indent))


def finite_or_none(x: float | None) -> float | None:
    """``x`` as a float, or None if it is None, NaN or infinite (JSON null)."""
    return None if x is None or not math.isfinite(x) else float(x)
