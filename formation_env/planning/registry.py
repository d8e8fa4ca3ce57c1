"""Plans by name: :data:`PLANS`, the one registry of plan names, and :func:`make_plan`.

The deterministic factories ("paper", "circle", "lemniscate", "line") and the random plans
("random" and one "random_<family>" per family of
:data:`~formation_env.planning.constants.FAMILIES`).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.planning._args import _batch_size
from formation_env.planning.constants import FAMILIES
from formation_env.planning.families import circle_plan, lemniscate_plan, line_plan, paper_plan, random_plan
from formation_env.planning.plans import FormationPlan
from formation_env.registry import Registry
from formation_env.sim.rng import entropy_seed


def _check_kwargs(name: str, factory: Callable[..., FormationPlan], kwargs: dict[str, Any],
                  reserved: tuple[str, ...]) -> None:
    """ConfigError naming the keyword arguments ``factory`` does not accept."""
    accepted = set(inspect.signature(factory).parameters) - set(reserved)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ConfigError(f"plan {name!r} does not take {', '.join(unknown)}; it takes "
                          f"{', '.join(sorted(accepted))}")


def _deterministic(name: str, factory: Callable[..., FormationPlan]) -> Callable[..., Any]:
    def build(n: int, seeds: object, **kwargs: Any) -> FormationPlan:
        _check_kwargs(name, factory, kwargs, ("n",))
        if seeds is not None:
            count = np.asarray(seeds).size
            if n not in (1, count):
                raise ConfigError(f"n={n} disagrees with len(seeds)={count}")
            n = count
        return factory(n=n, **kwargs)
    return build


def _random(name: str, families: tuple[str, ...] | None) -> Callable[..., Any]:
    def build(n: int, seeds: object, **kwargs: Any) -> FormationPlan:
        reserved = ("seeds", "n") if families is None else ("seeds", "n", "families")
        _check_kwargs(name, random_plan, kwargs, reserved)
        if families is not None:
            kwargs["families"] = families
        if seeds is None:
            seeds = entropy_seed()
        scalar = np.asarray(seeds).ndim == 0
        return random_plan(seeds, n=n if scalar else None, **kwargs)
    return build


#: The deterministic plans: name -> factory.
_FACTORIES: dict[str, Callable[..., FormationPlan]] = {
    "paper": paper_plan,
    "circle": circle_plan,
    "lemniscate": lemniscate_plan,
    "line": line_plan,
}
#: Every plan name -> its builder ``(n, seeds, **kwargs) -> FormationPlan``: the one list of
#: plan names (scenarios, make_plan and PLAN_NAMES read it).
PLANS: Registry[Callable[..., FormationPlan]] = Registry("plan", [
    *((name, _deterministic(name, factory)) for name, factory in _FACTORIES.items()),
    ("random", _random("random", None)),
    *((f"random_{f}", _random(f"random_{f}", (f,))) for f in FAMILIES),
])
#: Names :func:`make_plan` knows.
PLAN_NAMES = PLANS.names


def make_plan(name: str, n: int = 1, seeds: object = None, **kwargs: Any) -> FormationPlan:
    """Build a plan by name: one of :data:`PLAN_NAMES`.

    Deterministic plans ("paper", "circle", "lemniscate", "line") take n formations (or
    len(seeds) if seeds is given) and the factory's keyword arguments. Random plans
    ("random", "random_<family>") take seeds (array, or a scalar with n), ``episode`` and
    :func:`random_plan`'s keywords; seeds=None draws a fresh seed from OS entropy.
    """
    return PLANS.resolve(name)(_batch_size(n), seeds, **kwargs)
