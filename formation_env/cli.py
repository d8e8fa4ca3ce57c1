"""The ``formation-env`` command. Subcommands import their (heavier) modules lazily, so
``formation-env --help`` and ``import formation_env`` stay fast.

Errors are reported here, once for every subcommand, as one line on stderr:

* exit 2, a usage error: bad arguments or values, a missing or malformed config file, a
  corrupt policy, an unwritable output path (:class:`UsageError`, or a
  :class:`~formation_env.errors.ConfigError` from a configuration the user gave). The
  subcommands check all of these before computing anything, so such an error writes nothing.
* exit 1, a failure during the run (any other exception), with a hint to rerun with ``--debug``.
* exit 130, interrupted (Ctrl-C; SIGTERM during ``train`` too, which saves the model first).

``--debug`` (before or after the command) prints the traceback as well; ``--version``
prints ``formation-env VERSION``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from formation_env.errors import ConfigError, FormationEnvError

__all__ = ["UsageError", "at_least", "check_output_dir", "check_output_file", "command_parser", "main",
           "positive_number", "read_json_object"]

_COMMANDS = {
    "reproduce": ("baselines.reproduce", "the paper's three simulations: Table I and Fig. 3"),
    "train": ("agents.train", "train a learned compensation layer (SB3 PPO/SAC)"),
    "evaluate": ("agents.benchmark:main_evaluate", "roll a baseline or any SB3 policy zip over scenarios"),
    "benchmark": ("agents.benchmark", "learned (shipped, yours) vs adaptive compensation, unseen scenarios"),
    "warmup": ("agents.warmup", "compile and cache every kernel once (after install, before workers)"),
}

_HELP = """usage: formation-env [--debug] COMMAND [options]

commands:
{commands}

options:
  -h, --help   show this message; `formation-env COMMAND --help` for a command's options
  --version    print the version and exit
  --debug      on an error, print the traceback too (also accepted after COMMAND)

exit status: 0 success, 1 failure during the run, 2 usage error (nothing computed or
written), 130 interrupted"""


class UsageError(FormationEnvError, ValueError):
    """The user asked for something impossible: bad argument, config file, policy or path."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are UsageErrors: one line from :func:`main`, not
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


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _usage() -> str:
    return _HELP.format(commands="\n".join(f"  {n:<12} {doc}" for n, (_, doc) in _COMMANDS.items()))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``formation-env [--debug] COMMAND ...``; returns the exit status."""
    try:
        return _run(argv)
    except BrokenPipeError:  # `formation-env ... | head`: the reader left, nothing went wrong here
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 141  # 128 + SIGPIPE, what a shell reports for it


def _run(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = False
    while argv and argv[0].startswith("-"):
        opt = argv.pop(0)
        if opt in ("-h", "--help"):
            print(_usage())
            return 0
        if opt == "--version":
            from formation_env import __version__

            print(f"formation-env {__version__}")
            return 0
        if opt != "--debug":
            print(f"formation-env: unknown option {opt!r} (see formation-env --help)", file=sys.stderr)
            return 2
        debug = True
    if not argv:
        print("formation-env: no command given; known: " + ", ".join(_COMMANDS)
              + " (see formation-env --help)", file=sys.stderr)
        return 2
    name, rest = argv[0], argv[1:]
    if name not in _COMMANDS:
        print(f"formation-env: unknown command {name!r}; known: {', '.join(_COMMANDS)}", file=sys.stderr)
        return 2
    debug = debug or "--debug" in (rest[:rest.index("--")] if "--" in rest else rest)
    prog = f"formation-env {name}"
    import importlib

    module, _, func = _COMMANDS[name][0].partition(":")
    try:
        return int(getattr(importlib.import_module(module), func or "main")(rest) or 0)
    except SystemExit as exc:  # --help (0); a string code is a message
        if isinstance(exc.code, int) or exc.code is None:
            return exc.code or 0
        error, message, code = exc, _one_line(exc.code), 2
    except KeyboardInterrupt as exc:
        error, message, code = exc, "interrupted", 130
    except (UsageError, ConfigError) as exc:
        error, message, code = exc, _one_line(exc), 2
    except BrokenPipeError:
        raise  # main's: not a failure
    except Exception as exc:
        error, code = exc, 1
        message = (f"error: {type(exc).__name__}: {_one_line(exc)}"
                   + ("" if debug else " (rerun with --debug for the traceback)"))
    if debug:
        traceback.print_exception(error)
    print(f"{prog}: {message}", file=sys.stderr)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
