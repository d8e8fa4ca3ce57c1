"""The ``formation-env`` command. Subcommands import their (heavier) modules lazily, so
``formation-env --help`` and ``import formation_env`` stay fast."""

from __future__ import annotations

import sys

_COMMANDS = {
    "reproduce": ("baselines.reproduce", "the paper's three simulations: Table I and Fig. 3"),
    "train": ("agents.train", "train a learned compensation layer (SB3 PPO/SAC)"),
    "evaluate": ("agents.benchmark:main_evaluate", "roll a saved policy or a baseline over scenarios"),
    "benchmark": ("agents.benchmark", "learned vs adaptive compensation on held-out scenarios"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: formation-env COMMAND [options]\n\ncommands:")
        for name, (_, doc) in _COMMANDS.items():
            print(f"  {name:<12} {doc}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in _COMMANDS:
        print(f"formation-env: unknown command {name!r}; known: {', '.join(_COMMANDS)}", file=sys.stderr)
        return 2
    import importlib

    module, _, func = _COMMANDS[name][0].partition(":")
    return int(getattr(importlib.import_module(module), func or "main")(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
