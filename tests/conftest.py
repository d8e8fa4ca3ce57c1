"""Compile every kernel before the first test: on a cold cache (a fresh CI machine) the
first compile prints one notice on stderr (formation_env._jit), which would otherwise land in
whichever test happened to compile first, e.g. one that asserts a one-line error.

SB3's logger: a model that learns without a log folder makes one per call in the system's
temp directory (``SB3-<date>``, ``stable_baselines3.common.logger.configure``); the tests
point ``$SB3_LOGDIR`` into pytest's own temp directory instead, so a run leaves none."""

import os

import pytest
from hypothesis import settings

# No per-example deadline for any property test: speed targets live in benchmarks/, and on a
# shared host one example of test_sin_cos took 275 ms against hypothesis's default 200 ms
# (a stall, not a slow function: its rerun took 0.01 ms) and failed the suite.
settings.register_profile("formation_env", deadline=None)
settings.load_profile("formation_env")


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_pytest_tmp(tmp_path_factory: pytest.TempPathFactory) -> None:
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    from agents.warmup import compile_all

    compile_all()
