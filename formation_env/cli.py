"""Command-line helpers every ``formation-env`` subcommand shares: :class:`UsageError`,
the subcommand parser, argparse types and the checks of output paths and JSON files.

The ``formation-env`` command itself (dispatch, exit codes) is :mod:`agents.cli`: it runs
the subcommands of :mod:`baselines` and :mod:`agents`, which this package never imports.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from formation_env.errors import FormationEnvError

__all__ = ["MAX_COUNT", "UsageError", "at_least", "check_output_dir", "check_output_file", "command_parser",
           "positive_number", "read_json_object"]




class UsageError(FormationEnvError, ValueError):
    """The user asked for something impossible: bad argument, config file, policy or path."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are UsageErrors: one line from :func:`agents.cli.main`, not
    argparse's usage block."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def command_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The parser of a subcommand: defaults shown in --help, and ``--debug``."""
    p = _Parser(prog=prog, description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--debug", action="store_true", help="on an error, print the traceback too")
    return p


#: Upper bound of counts given on the command line (seeds, formations): beyond it the arrays
#: alone outgrow this 24 GiB machine; a usage error, not a MemoryError mid-run.
MAX_COUNT = 1_000_000


def at_least(low: int, below: int | None = None) -> Callable[[str], int]:
    """argparse ``type``: an int >= ``low`` (and < ``below``)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        if below is not None and value >= below:
            raise argparse.ArgumentTypeError(f"must be < {below}, got {value}")
        return value

    return parse


def positive_number(text: str) -> float:
    """argparse ``type``: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _dir_problem(path: Path) -> str | None:
    """Why files cannot be written in directory ``path`` (created if need be), or None."""
    if path.exists() and not path.is_dir():
        return f"{path} is not a directory"
    existing = path.absolute()
    while not existing.exists():  # the directory that mkdir(parents=True) would write in
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a directory"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable"
    return None


def check_output_dir(path: Path, flag: str) -> None:
    """Raise UsageError unless ``path`` is, or can be created as, a writable directory."""
    problem = _dir_problem(path)
    if problem:
        raise UsageError(f"{flag} {path}: cannot write there, {problem}")


def check_output_file(path: Path, flag: str) -> None:
    """Raise UsageError unless a file can be written at ``path`` (its directory created)."""
    real = Path(os.path.realpath(path))  # a symlink's target is what gets written
    if real.is_dir():
        problem = f"{path} is a directory"
    elif real.exists() and not real.is_file():
        problem = f"{path} is not a regular file (a device or pipe)"
    else:
        problem = _dir_problem(real.parent)
    if problem:
        raise UsageError(f"{flag} {path}: cannot write there, {problem}")


def read_json_object(path: Path, what: str) -> dict:
    """The JSON object in the file ``path``, or UsageError naming ``what``, the file and the
    problem (missing, unreadable, invalid or non-standard JSON, duplicate keys, not an object)."""

    def reject_constant(name: str) -> None:
        raise ValueError(f"{name} is not JSON")

    def unique_keys(pairs: list[tuple[str, object]]) -> dict:
        keys = [k for k, _ in pairs]
        if len(set(keys)) < len(keys):
            raise ValueError(f"duplicate key(s) {sorted({k for k in keys if keys.count(k) > 1})}")
        return dict(pairs)

    if not path.is_file():
        raise UsageError(f"{what} {path}: {'is a directory' if path.is_dir() else 'no such file'}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=reject_constant,
                          object_pairs_hook=unique_keys)
    except OSError as exc:
        raise UsageError(f"{what} {path}: cannot read it: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise UsageError(f"{what} {path}: not UTF-8 text ({exc.reason})") from exc
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno} column {exc.colno}"
        raise UsageError(f"{what} {path}: invalid JSON: {exc.msg} at {where}") from exc
    except ValueError as exc:
        raise UsageError(f"{what} {path}: invalid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise UsageError(f"{what} {path}: must hold a JSON object, got {type(data).__name__}")
    return data
