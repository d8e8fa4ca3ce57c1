"""A native Stable-Baselines3 VecEnv: every robot of every formation is one slot.

``make_vec_env(num_envs, **kwargs)`` gives 3 * num_envs slots (parameter sharing: one policy
acts for each robot on its own observation); slot 3 k + i is robot i of formation k. It
follows SB3's DummyVecEnv conventions: auto-reset on done, ``terminal_observation`` and
``TimeLimit.truncated`` in the infos of the finished slots, ``reset_infos``, and seeding via
``VecEnv.seed(s)`` (which ``PPO(..., seed=s)`` calls): formation k then gets seed s + k.
This module imports SB3; the rest of formation_env does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from formation_env.core import OBS_CLIP, FormationCore, make_core
from formation_env.errors import ConfigError, InputError
from formation_env.rng import seed_key

__all__ = ["FormationVecEnv", "make_vec_env"]


class FormationVecEnv(VecEnv):
    """3 * num_formations slots over one batched :class:`FormationCore`.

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
        d = self.core.obs_dim
        super().__init__(3 * self.core.n, spaces.Box(-OBS_CLIP, OBS_CLIP, (d,), np.float32),
                         spaces.Box(-1.0, 1.0, (2,), np.float32))
        self._actions = np.zeros((self.core.n, 3, 2))
        self._obs = np.zeros((self.num_envs, d), np.float32)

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
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"actions must be numeric with shape ({self.num_envs}, 2), "
                             f"got {type(actions).__name__}") from None
        if a.shape != (self.num_envs, 2):
            raise InputError(f"actions must have shape ({self.num_envs}, 2) (one [u, w] per robot "
                             f"slot), got {a.shape}")
        self._actions = a.reshape(self.core.n, 3, 2)  # NaN/inf are rejected by core.step

    def step_wait(self):
        core = self.core
        core.advance(self._actions)
        obs = core._obs
        term, trunc = core._flags[:, 0], core._flags[:, 1]
        done = term | trunc
        rewards = core._reward.astype(np.float32).reshape(-1)
        dones = np.repeat(done, 3)
        # Slots that did not finish share one empty dict (a fresh one per step): 3 N fresh
        # dicts cost ~0.45 ms at N = 4096, a sixth of a step. SB3 only reads those infos
        # (its wrappers copy an info before adding to it); copy one before writing into it.
        infos: list[dict[str, Any]] = [{}] * self.num_envs
        if done.any():
            idx = np.flatnonzero(done)
            final = list(obs[idx].reshape(3 * idx.size, -1))  # one copy, a row view per slot
            metrics = core.episode_metrics(idx)
            names = list(metrics)
            columns = [v.tolist() for v in metrics.values()]
            episodes = [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]
            limit = (trunc[idx] & ~term[idx]).tolist()
            for j, k in enumerate(idx.tolist()):
                for i in range(3):
                    infos[3 * k + i] = {"terminal_observation": final[3 * j + i],
                                        "TimeLimit.truncated": limit[j], "episode_metrics": episodes[j]}
            core.restart(indices=idx)  # reset_infos stay the empty dicts of reset()
        self._obs = obs.reshape(self.num_envs, -1)  # the core's fresh array of this step
        return self._obs, rewards, dones, infos

    def close(self) -> None:
        pass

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
        return [False] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs


_CORE_SETTABLE = ("scenario", "max_cycles")
_VEC_SETTABLE = ("eval_seed", "render_mode")


def make_vec_env(num_envs: int, **kwargs: Any) -> FormationVecEnv:
    """A native SB3 VecEnv over ``num_envs`` formations (3 * num_envs robot slots)."""
    return FormationVecEnv(num_envs, **kwargs)
