"""A native Stable-Baselines3 VecEnv: every robot of every formation is one slot.

``make_vec_env(num_envs, **kwargs)`` gives R * num_envs slots (parameter sharing: one policy
acts for each robot on its own observation; R = 3 unless ``num_robots``); slot R k + i is
robot i of formation k. It
follows SB3's DummyVecEnv conventions: auto-reset on done, ``terminal_observation`` and
``TimeLimit.truncated`` in the infos of the finished slots, ``reset_infos``, and seeding via
``VecEnv.seed(s)`` (which ``PPO(..., seed=s)`` calls): formation k then gets seed s + k.

Episode statistics: a finished slot's info also holds ``episode = {"r": return, "l":
length, "t": seconds since the VecEnv was made}``, as SB3's Monitor / VecMonitor write it
(r is that robot's own return, accumulated in float32 as VecMonitor does, so the numbers
are the same), and ``episode_metrics`` (the formation's IAE/ITAE/RMSE/effort). SB3 logs
``rollout/ep_rew_mean`` from it with no wrapper, and ``env_is_wrapped(Monitor)`` answers
True, so ``evaluate_policy`` / ``EvalCallback`` read those returns without warning. A
VecMonitor on top is therefore unnecessary: it still works (it recomputes the same r and l
and overwrites ``episode``), but SB3 warns that it overwrites the Monitor statistics.

Curriculum: all slots share one core, and its scenario can be switched while training;
every episode that starts afterwards (auto-resets included) is drawn from the new one;
episodes already running keep their path and robots (a scenario of another duration
changes ``max_cycles`` at once, as ``FormationCore.set_scenario`` does). Any of
``venv.set_attr("scenario", name)``, ``venv.env_method("set_scenario", name)`` or
``venv.set_options({"scenario": name})`` (validated at once: ConfigError) does it, also
through SB3 wrappers and from a callback (``self.training_env``).

This module imports SB3; the rest of formation_env does not.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from formation_env.envs.core import (
    OBS_CLIP,
    FormationCore,
    make_core,
    parse_reset_options,
    warn_unknown_options,
)
from formation_env.errors import ConfigError, InputError
from formation_env.sim.rng import seed_key
from formation_env.validation import action_array

__all__ = ["FormationVecEnv", "make_vec_env"]


class FormationVecEnv(VecEnv):
    """R * num_formations slots (R robots per formation) over one batched :class:`FormationCore`.

    Args:
        num_formations: formations simulated side by side.
        eval_seed: if set, every ``reset()`` re-seeds with it, so repeated evaluations (e.g.
            SB3's EvalCallback) see the same episodes and compare policies, not draws.
        **kwargs: FormationCore arguments (scenario, action_layer, max_cycles, ...).
    """

    render_mode = None  # no rendering from the VecEnv (render a parallel_env instead)

    def __init__(self, num_formations: int, eval_seed: int | None = None, **kwargs: Any) -> None:
        if eval_seed is not None:
            seed_key(eval_seed, "eval_seed")
        self.core: FormationCore = make_core(num_formations, "make_vec_env", **kwargs)
        self.eval_seed = eval_seed
        d, r = self.core.obs_dim, self.core.num_robots
        self._r = r
        super().__init__(r * self.core.n, spaces.Box(-OBS_CLIP, OBS_CLIP, (d,), np.float32),
                         spaces.Box(-1.0, 1.0, (2,), np.float32))
        self._actions = np.zeros((self.core.n, r, 2))
        self._obs = np.zeros((self.num_envs, d), np.float32)
        # each slot's running return, float32 like VecMonitor's (same sums, same order)
        self._returns = np.zeros(self.num_envs, np.float32)
        self._t_start = time.time()  # Monitor's "t" counts from the wrapper's creation

    @property
    def num_formations(self) -> int:
        return self.core.n

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's VecEnv.seed (used at the next reset): formation k gets seed + k. Any int
        >= 0 works; anything else is an InputError now, not at the reset."""
        if seed is not None:
            seed_key(seed)
        return super().seed(seed)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self.eval_seed is None else self.eval_seed
        options = self._options[0] or None
        self._obs = self.core.reset(seed=seed, options=options).reshape(self.num_envs, -1)
        self._returns[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        a = action_array(actions, (self.num_envs, 2), "actions", "(one [u, w] per robot slot)")
        self._actions = a.reshape(self.core.n, self._r, 2)  # NaN/inf are rejected by core.step

    def step_wait(self):
        core = self.core
        core.advance(self._actions)
        obs, out = core.obs, core.outputs
        term, trunc = out.terminated, out.truncated
        done = term | trunc
        rewards = out.reward.astype(np.float32).reshape(-1)
        self._returns += rewards  # one vector add; per-slot Python work only for finished slots
        r = self._r
        dones = np.repeat(done, r)
        # Slots that did not finish share one empty dict (a fresh one per step): R N fresh
        # dicts cost ~0.45 ms at N = 4096, a sixth of a step. SB3 only reads those infos
        # (its wrappers copy an info before adding to it); copy one before writing into it.
        infos: list[dict[str, Any]] = [{}] * self.num_envs
        constraints = core.constraints()
        if constraints is not None:  # safe-control-gym's keys, each robot slot its own constraint
            values = constraints[0].reshape(-1, 1)
            violation = np.repeat(constraints[1], r).astype(int).tolist()
            infos = [{"constraint_values": values[j], "constraint_violation": violation[j]}
                     for j in range(self.num_envs)]
        if done.any():
            idx = np.flatnonzero(done)
            final = list(obs[idx].reshape(r * idx.size, -1))  # one copy, a row view per slot
            metrics = core.episode_metrics(idx)
            episodes: list[dict[str, float]] = [{} for _ in range(idx.size)]
            for name, column in metrics.items():  # column by column: ~2x faster than dict(zip(...)) per row
                for episode, value in zip(episodes, column.tolist(), strict=True):
                    episode[name] = value
            limit = (trunc[idx] & ~term[idx]).tolist()
            per_robot = self._returns.reshape(-1, r)  # a view: (formation, robot)
            returns = per_robot[idx].tolist()  # the exact float32 sums, as Python floats
            per_robot[idx] = 0.0
            lengths = core.steps[idx].tolist()  # steps since the reset, before restart
            elapsed = round(time.time() - self._t_start, 6)
            for j, k in enumerate(idx.tolist()):
                for i in range(r):  # (without constraints the slot's info is the shared {}: no merge)
                    info = {"terminal_observation": final[r * j + i], "TimeLimit.truncated": limit[j],
                            "episode_metrics": episodes[j],
                            "episode": {"r": returns[j][i], "l": lengths[j], "t": elapsed}}
                    infos[r * k + i] = info if constraints is None else {**infos[r * k + i], **info}
            core.restart(indices=idx)  # reset_infos stay the empty dicts of reset()
        self._obs = obs.reshape(self.num_envs, -1)  # the core's fresh array of this step
        return self._obs, rewards, dones, infos

    def close(self) -> None:
        self.core.close()  # the step threads, if num_threads > 1

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """SB3's VecEnv.set_options, but ``{"scenario": name}`` is checked and applied now
        (ConfigError for an unknown name), so every later reset, auto-resets included,
        draws from it: the curriculum switch (SB3's own only reaches the next explicit
        ``reset()``, which auto-resets never call). Unknown keys warn and are ignored, as
        the core's reset does. A list (one dict per slot) must agree on the scenario: the
        slots share one core."""
        entries = [options] if options is None or isinstance(options, Mapping) else options
        try:
            entries = list(entries)
        except TypeError:
            raise InputError(f"options must be a dict, a list of dicts or None, "
                             f"got {type(options).__name__}") from None
        scenarios, unknown = [], set()
        for entry in entries:  # ConfigError for an unknown scenario now, not at a reset
            scenario, extra = parse_reset_options(entry)
            unknown |= extra
            if scenario is not None:
                scenarios.append(scenario)
        if any(sc != scenarios[0] for sc in scenarios[1:]):
            raise ConfigError(f"set_options: one scenario for all slots (they share one core), got "
                              f"{sorted({sc.name for sc in scenarios})}")
        warn_unknown_options(unknown, stacklevel=3)
        if scenarios:
            self.core.set_scenario(scenarios[0])
        super().set_options(None)  # nothing left for the next reset(): the core has it

    # ---- the attribute protocol: every slot shares one core -------------------------
    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        target = self if hasattr(self, attr_name) and attr_name != "core" else self.core
        return [getattr(target, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the VecEnv or its core (all slots share one core). The core's
        settable configuration is ``scenario`` and ``max_cycles`` (validated, effective at
        each formation's next reset / step); any other name is refused rather than set
        silently where the compiled step would never read it."""
        if attr_name in _CORE_SETTABLE:
            setattr(self.core, attr_name, value)
        elif attr_name in _VEC_SETTABLE:
            setattr(self, attr_name, value)
        else:
            raise ConfigError(f"set_attr: cannot set {attr_name!r}; settable: "
                              f"{', '.join(_CORE_SETTABLE + _VEC_SETTABLE)}")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        result = getattr(self.core, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """True only for SB3's Monitor: the slots report its episode statistics themselves
        (see the module docstring), which is what SB3 asks this for (evaluate_policy,
        VecMonitor); no other wrapper is applied."""
        from stable_baselines3.common.monitor import Monitor

        return [wrapper_class is Monitor] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs


_CORE_SETTABLE = ("scenario", "max_cycles")
_VEC_SETTABLE = ("eval_seed", "render_mode")


def make_vec_env(num_envs: int, **kwargs: Any) -> FormationVecEnv:
    """A native SB3 VecEnv over ``num_envs`` formations (R * num_envs robot slots, R = num_robots)."""
    return FormationVecEnv(num_envs, **kwargs)
