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

import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from formation_env.cli import UsageError
from formation_env.errors import ConfigError

__all__ = ["main"]

_COMMANDS = {
    "reproduce": ("baselines.reproduce", "the paper's three simulations: Table I and Fig. 3"),
    "train": ("agents.train", "train a learned compensation layer (SB3 PPO/SAC)"),
    "evaluate": ("agents.benchmark:main_evaluate", "roll a baseline or any SB3 policy zip over scenarios"),
    "benchmark": ("agents.benchmark", "learned (shipped, yours) vs adaptive compensation, unseen scenarios"),
    "sweep": ("agents.sweep", "Ray Tune over seeds x hyperparameters, one table (the ray extra)"),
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
