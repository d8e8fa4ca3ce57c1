"""numba's error model: the env step kernel divides the IEEE way (``jit(ieee_division=True)``,
numba's "numpy" model), every other kernel the Python way (a zero divisor raises), and the
model changes no finite result.

The step kernel is too large to compile twice in a test (~2 min); its bits under both
models were compared with ``scripts/env_fingerprint.py`` (see ``formation_env._jit.jit``).
Here: the batch kernels of the helpers the step inlines and that divide (the forward and
inverse maps, J^-1, eq. 2's ``/ a_i``), compiled with the "numpy" model, give the shipped
"python" model's bits on random formations.
"""

from __future__ import annotations

import importlib

import numba
import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

from formation_env import _jit


def _kernel_modules():
    """Each layer's ``kernels`` module, from the project's own list of kernel sources."""
    for path in _jit.KERNEL_SOURCES:
        if path.name == "kernels.py":
            yield importlib.import_module(f"formation_env.{path.parent.name}.kernels")


def test_only_the_step_kernel_divides_the_ieee_way() -> None:
    models = {}
    for module in _kernel_modules():
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__ \
                    and value.targetoptions.get("inline") != "always":  # (inlined: the caller's model)
                models[f"{module.__name__}.{value.py_func.__name__}"] = value.targetoptions.get("error_model")
    assert len(models) > 30  # every layer's kernels were found, not an empty loop
    assert models.pop("formation_env.envs.kernels.env_step") == "numpy"
    assert set(models.values()) == {"python"}, {k: v for k, v in models.items() if v != "python"}


def _formations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Robot positions (n, 6) of non-degenerate triangles about 1 m wide."""
    base = np.array([0.0, 0.0, 1.0, 0.0, 0.4, 0.9])
    return base + rng.uniform(-0.3, 0.3, (n, 6)) + rng.uniform(-5, 5, (n, 1)).repeat(6, axis=1)


def _ieee(kernel):
    """The batch kernel compiled as the step is (its inlined helpers with IEEE division)."""
    return numba.njit(error_model="numpy")(kernel.py_func)


@pytest.mark.parametrize("inverse_map", [False, True])
def test_maps_same_bits_under_both_models(inverse_map: bool) -> None:
    from formation_env.geometry import kernels as G

    rng = np.random.default_rng(3)
    x = _formations(rng, 500)
    if inverse_map:  # q rows from the forward map
        q = np.empty_like(x)
        G.map_batch(False, x, q)
        x = q
    shipped, ieee = np.empty_like(x), np.empty_like(x)
    G.map_batch(inverse_map, x, shipped)
    _ieee(G.map_batch)(inverse_map, x, ieee)
    assert np.all(np.isfinite(shipped))
    np.testing.assert_array_equal(shipped.view(np.uint64), ieee.view(np.uint64))


def test_jacobian_and_velocities_same_bits_under_both_models() -> None:
    from formation_env.control import kernels as C
    from formation_env.geometry import kernels as G

    rng = np.random.default_rng(4)
    x = _formations(rng, 400)
    q = np.empty_like(x)
    G.map_batch(False, x, q)
    jac, jac_ieee = np.empty((400, 6, 6)), np.empty((400, 6, 6))
    G.inverse_jacobian_batch(q, jac)
    _ieee(G.inverse_jacobian_batch)(q, jac_ieee)
    np.testing.assert_array_equal(jac.view(np.uint64), jac_ieee.view(np.uint64))

    q_dot_ref, psi = rng.normal(0, 0.3, (400, 6)), rng.uniform(-np.pi, np.pi, (400, 3))
    a = rng.uniform(0.05, 0.3, (400, 3))
    out, out_ieee = np.empty((400, 3, 2)), np.empty((400, 3, 2))
    C.velocities_batch(q, q_dot_ref, psi, a, out)
    _ieee(C.velocities_batch)(q, q_dot_ref, psi, a, out_ieee)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out.view(np.uint64), out_ieee.view(np.uint64))


def test_a_zero_divisor_still_raises_in_the_numpy_api() -> None:
    """The numpy APIs' kernels keep Python's model: a zero offset a_i is not a silent inf."""
    from formation_env.control import kernels as C

    xd = np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 1.0]])
    out = np.empty((1, 3, 2))
    with pytest.raises(ZeroDivisionError):
        C.point_velocities_batch(xd, np.zeros((1, 3)), np.zeros((1, 3)), out)  # a_i = 0
    _ieee(C.point_velocities_batch)(xd, np.zeros((1, 3)), np.zeros((1, 3)), out)
    assert np.all(np.isinf(out[0, :, 1]))  # what the step's model would give
