"""Compile every kernel before the first test: on a cold cache (a fresh CI machine) the
first compile prints one notice on stderr (formation_env._jit), which would otherwise land in
whichever test happened to compile first, e.g. one that asserts a one-line error."""

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    from agents.warmup import compile_all

    compile_all()
