"""``formation-env warmup``: compile and cache every kernel once (after install, in CI,
before spawning SubprocVecEnv workers), so no later run waits ~50 s for it."""

from __future__ import annotations

import sys
import time

__all__ = ["compile_all", "main"]


def compile_all() -> float:
    """Compile formation_env's kernels and the baselines' numpy-API ones; the seconds it took."""
    from baselines.reproduce import run_paper
    from formation_env.envs.warmup import warmup

    start = time.perf_counter()
    warmup()
    run_paper()  # the baselines' numpy-API kernels (control layer, compensators)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    from formation_env.cli import command_parser

    command_parser("formation-env warmup", __doc__.split("\n")[0]).parse_args(
        sys.argv[1:] if argv is None else argv)
    from formation_env import _jit

    seconds = compile_all()
    where = _jit.cache_dir() or "memory only (nothing writable; see the warning)"
    print(f"kernels ready in {seconds:.1f} s; cache: {where}")
    return 0
