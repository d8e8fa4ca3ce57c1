"""The dependency rules of DESIGN.md, read off the source (every import, module-level and
inside functions): agents -> baselines -> formation_env, never back; no import cycles;
compiled kernels import only kernels and the constants they share with their numpy side."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("formation_env", "baselines", "agents")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports anywhere in its file (``from pkg import sub``
    counts as importing ``pkg.sub`` when that is a module, else ``pkg``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # import a.b.c of a module: that module
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def test_the_graph_sees_the_imports_it_must():
    """The parser is not blind: known edges of each kind are found."""
    assert "formation_env.envs.kernels" in GRAPH["formation_env.envs.core"]  # lazy, in a method
    assert "formation_env.compensation.kernels" in GRAPH["formation_env.envs.kernels"]
    assert "formation_env.control.multilayer" in GRAPH["baselines.reproduce"]
    assert len(MODULES) > 50


@pytest.mark.parametrize("lower, upper", [("formation_env", "baselines"), ("formation_env", "agents"),
                                          ("baselines", "agents")])
def test_no_layer_imports_a_layer_above_it(lower, upper):
    bad = sorted(f"{m} -> {t}" for m, ts in GRAPH.items() if m.split(".")[0] == lower
                 for t in ts if t.split(".")[0] == upper)
    assert not bad, f"{lower} must not import {upper}: {bad}"


def _cycle() -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                return path[path.index(t):] + [t]
            if t not in state:
                found = visit(t)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(GRAPH):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_cycles():
    cycle = _cycle()
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    GRAPH["formation_env.errors"].add("formation_env.validation")  # validation imports errors
    try:
        assert _cycle() is not None
    finally:
        GRAPH["formation_env.errors"].discard("formation_env.validation")


def _is_kernel_side(m: str) -> bool:
    return m == "formation_env._jit" or m.endswith((".kernels", ".constants"))


def test_kernels_import_only_kernels_and_shared_constants():
    kernels = [m for m in GRAPH if m.endswith(".kernels")]
    assert len(kernels) >= 7  # robot, geometry, planning, control, compensation, sim, envs
    bad = sorted(f"{m} -> {t}" for m in kernels for t in GRAPH[m] if not _is_kernel_side(t))
    assert not bad, f"a kernel imports the numpy side: {bad}"


def test_shared_constants_import_nothing_of_the_project():
    bad = sorted(f"{m} -> {sorted(GRAPH[m])}" for m in GRAPH if m.endswith(".constants") and GRAPH[m])
    assert not bad


def test_every_kernel_source_is_hashed_into_the_cache_key():
    from formation_env import _jit

    hashed = {Path(p).resolve() for p in _jit.KERNEL_SOURCES}
    sources = {MODULES[m].resolve() for m in GRAPH if _is_kernel_side(m) and m.startswith("formation_env")}
    assert sources == hashed


def test_importing_formation_env_stays_light():
    code = ("import sys, formation_env, formation_env.envs, formation_env.geometry, formation_env.planning;"
            "print(sorted(m for m in ('numba', 'torch', 'stable_baselines3', 'pettingzoo', 'matplotlib',"
            " 'baselines', 'agents') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("old, new", [("formation_env.sb3", "formation_env.envs.sb3"),
                                      ("formation_env.robots", "formation_env.robot.params"),
                                      ("baselines.compensation", "formation_env.compensation.compensators")])
def test_old_module_paths_still_import_the_same_module(old, new):
    code = (f"import warnings, importlib; warnings.simplefilter('error', DeprecationWarning)\n"
            f"import formation_env, baselines\n"
            f"try:\n    importlib.import_module({old!r})\nexcept DeprecationWarning as w:\n    print(w)\n"
            f"warnings.simplefilter('ignore')\n"
            f"print(importlib.import_module({old!r}) is importlib.import_module({new!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    warning, same = out.stdout.strip().splitlines()
    assert warning.startswith(f"{old} moved to {new}")
    assert same == "True"
