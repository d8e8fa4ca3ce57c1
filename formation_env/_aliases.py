"""Old module paths of the flat layout (0.1), kept importing for a while.

``import formation_env.sb3`` gives the module ``formation_env.envs.sb3`` itself (the same
object, so monkeypatching and pickles by the old path keep working) with a
DeprecationWarning naming the new path. One table; :func:`install` adds a finder for it
to ``sys.meta_path`` (after the regular finders: an existing file always wins).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from collections.abc import Mapping
from types import ModuleType

#: old path -> new path, for the package formation_env
MOVED: Mapping[str, str] = {
    "formation_env.robots": "formation_env.robot.params",
    "formation_env.dynamics": "formation_env.robot.dynamics",
    "formation_env.simulator": "formation_env.sim.simulator",
    "formation_env.rng": "formation_env.sim.rng",
    "formation_env.core": "formation_env.envs.core",
    "formation_env.scenarios": "formation_env.envs.scenarios",
    "formation_env.parallel": "formation_env.envs.parallel",
    "formation_env.gym_env": "formation_env.envs.gym_env",
    "formation_env.sb3": "formation_env.envs.sb3",
    "formation_env.render": "formation_env.envs.render",
    "formation_env.warmup": "formation_env.envs.warmup",
}


class _Loader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{self.old} moved to {self.new}; the old path will be removed in 0.3",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing: the module is the new one, already executed."""


class _Finder(importlib.abc.MetaPathFinder):
    def __init__(self, table: Mapping[str, str]) -> None:
        self.table = dict(table)

    def find_spec(self, fullname: str, path: object = None, target: object = None):
        new = self.table.get(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, _Loader(fullname, new))


def install(table: Mapping[str, str]) -> None:
    """Serve the old paths of ``table`` (once per table: importing twice adds no finder)."""
    for finder in sys.meta_path:
        if isinstance(finder, _Finder) and finder.table == dict(table):
            return
    sys.meta_path.append(_Finder(table))
